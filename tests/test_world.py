import numpy as np
import torch

from gpg_core.dynamics import Dynamics
from gpg_core.scenario import closest_pair
from gpg_core.world import RandomScenarioSpec, World


def rollout(seed: int, global_seed: int, kind: str = "single_integrator") -> torch.Tensor:
    torch.manual_seed(global_seed)
    world = World(Dynamics(kind=kind))
    world.reset(seed=seed, batch=4, num_robots=6)
    frames = [world.positions]
    for step in range(5):
        command = torch.sin(world.positions * (step + 1))  # a deterministic function of the state
        world.step(command)
        frames.append(world.positions)
    return torch.stack(frames)


def test_shapes():
    world = World(Dynamics(kind="double_integrator"))
    world.reset(seed=1, batch=3, num_robots=7, random_spec=RandomScenarioSpec(num_obstacles=2))
    assert world.positions.shape == (3, 7, 2)
    assert world.velocities.shape == (3, 7, 2)
    assert world.goals.shape == (3, 7, 2)
    assert world.obstacles.shape == (3, 2, 3)
    assert world.positions.dtype == torch.float64


def test_same_seed_same_rollout_whatever_the_global_seed():
    for kind in ("single_integrator", "double_integrator"):
        assert torch.equal(rollout(seed=5, global_seed=0, kind=kind), rollout(seed=5, global_seed=123, kind=kind))
    assert not torch.equal(rollout(seed=5, global_seed=0), rollout(seed=6, global_seed=0))


def test_random_scenarios_keep_starts_and_goals_apart():
    world = World(Dynamics())
    world.reset(seed=3, batch=32, num_robots=10)
    for b in range(32):
        assert closest_pair(world.positions[b].numpy())[2] >= 0.4 - 1e-9
        assert closest_pair(world.goals[b].numpy())[2] >= 0.4 - 1e-9


def test_repeats_play_each_scenario_several_times():
    world = World(Dynamics())
    world.reset(seed=3, batch=8, num_robots=4, repeats=4)
    assert torch.equal(world.goals[0], world.goals[3])
    assert not torch.equal(world.goals[0], world.goals[4])


def test_speed_and_acceleration_limits():
    dynamics = Dynamics(kind="double_integrator", dt=0.1, v_max=1.0, a_max=2.0)
    world = World(dynamics)
    world.reset(seed=0, batch=1, num_robots=3)
    for _ in range(20):
        before = world.velocities
        world.step(torch.full((1, 3, 2), 100.0, dtype=torch.float64))
        accel = (world.velocities - before).norm(dim=-1) / dynamics.dt
        assert float(accel.max()) <= dynamics.a_max + 1e-9
        assert float(world.velocities.norm(dim=-1).max()) <= dynamics.v_max + 1e-9
    assert np.isclose(float(world.velocities.norm(dim=-1).max()), 1.0)
