"""Per-robot controllers exchanging vectors reproduce gpg-eval's centralised rollout."""
import dataclasses

import numpy as np

from gpg_core.evaluation import evaluate
from gpg_core.formations import formation_scenario
from gpg_core.policy_folder import load_policy
from gpg_core.robot_controller import RobotController


def pocket_scenario():
    """12 robots, a grid formation behind two nearly touching disks (a pocket) and a third disk."""
    scenario = formation_scenario("grid", 12, "F2")
    return dataclasses.replace(scenario, obstacles=np.array([[4.0, 0.4, 0.375], [4.0, -0.4, 0.375], [5.5, 1.5, 0.3]]))


def test_per_robot_controllers_reproduce_the_centralised_rollout():
    """Also where the assignment's plans, the braking segments, the goal detour and the final approach decide
    (plans are decided on exact ids and positions rounded to 1e-9 m; the rest move continuously, so rounding
    differences between the two forms do not grow)."""
    ring = formation_scenario("ring", 14, "F1").with_goals_shuffled(2)
    cases = [("single_integrator", formation_scenario("ring", 30, "F1").with_goals_shuffled(1)),
             ("single_integrator", dataclasses.replace(ring, goals=ring.goals[:11], name="ring-14-robots-11-goals")),
             ("double_integrator", formation_scenario("ring", 12, "F2").with_goals_shuffled(1)),
             ("single_integrator_obstacles", pocket_scenario())]
    for name, scenario in cases:
        policy = load_policy(f"policies/{name}")
        steps = 150
        reference = evaluate(policy, scenario, max_time=steps * policy.config.dynamics.dt, hold_time=1e9).positions
        run = evaluate(policy, scenario, max_time=steps * policy.config.dynamics.dt, hold_time=1e9, per_robot=True)
        distributed, goals_held = run.positions, list(run.goals_held)
        if policy.config.observation.goal_selection == "assigned":
            goal_count = len(scenario.goals)
            held = sorted(goals_held)
            assert held == [-1] * (scenario.num_robots - goal_count) + list(range(goal_count))  # spares hold none
            assert goals_held != list(range(goal_count)) + [-1] * (scenario.num_robots - goal_count)  # not the start convention
        assert distributed.shape == reference.shape == (steps + 1, scenario.num_robots, 2)
        assert np.abs(distributed - reference).max() < 1e-9, name


def _docking_with_late_commands(aim_from_in_flight: bool, late: float = 0.25, steps: int = 80) -> np.ndarray:
    """A robot 1 m from its goal whose every command leaves `late` s after the state it answers, on a base
    that steps at multiples of dt with the newest command (gpg_sim_node): distance to the goal after each step."""
    from gpg_core.docking import commands_in_flight

    policy = load_policy("policies/single_integrator")
    dt = policy.config.dynamics.dt
    goals = np.array([[0.0, 0.0]])
    robot = RobotController(policy, 0, approach_gain=0.5)
    state, sent, distance = np.array([1.0, 0.3]), [], []
    for k in range(steps):
        now = k * dt + late
        robot.begin_step(state[None], np.zeros(2), goals, held=0, step=k)
        while robot.exchanging:
            robot.absorb({})
        in_flight = commands_in_flight(sent, k, now, dt) if aim_from_in_flight else None
        sent.append((now, robot.finish_step(in_flight=in_flight)))
        acting = [velocity for at, velocity in sent if at < (k + 1) * dt - 1e-9]
        state = state + dt * (acting[-1] if acting else np.zeros(2))
        distance.append(float(np.linalg.norm(state)))
    return np.array(distance)


def test_final_approach_from_where_the_commands_in_flight_take_the_robot_settles_on_the_goal():
    """Commands acting about three steps after the position they answer (delayed links): aimed from
    the measured position the robot keeps crossing its goal (with the 0.25 m final approach still 3 cm off
    it 4-8 s on; with 0.15 m it circled 0.1 m off for good); aimed from where the commands already sent will
    take it, it settles within 2 s."""
    plain = _docking_with_late_commands(False)
    predicted = _docking_with_late_commands(True)
    assert plain[40:80].max() > 0.01
    assert predicted[20:].max() < 1e-3
