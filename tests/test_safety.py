"""The shield never lets a pair closer than 2 radii, nor a robot into an obstacle."""
import numpy as np

from gpg_core.braking import closest_points, stopping_distance
from gpg_core.dynamics import Dynamics, clip_norm, integrate
from gpg_core.metrics import min_separation
from gpg_core.safety import SafetySpec, shield


def adversarial_commands(rng, positions, v_max):
    """Every robot drives at full speed at its nearest neighbour, or at the swarm centre, or randomly."""
    batch, robots, _ = positions.shape
    centre = positions.mean(axis=1, keepdims=True)
    towards_centre = centre - positions
    distance = np.linalg.norm(positions[:, :, None] - positions[:, None], axis=-1) + np.eye(robots) * 1e9
    nearest = positions[np.arange(batch)[:, None], distance.argmin(-1)]
    towards_nearest = nearest - positions
    noise = rng.normal(size=positions.shape)
    pick = rng.integers(0, 3, (batch, robots, 1))
    command = np.where(pick == 0, towards_centre, np.where(pick == 1, towards_nearest, noise))
    return command / np.maximum(np.linalg.norm(command, axis=-1, keepdims=True), 1e-9) * v_max * 3


def random_block(rng, low_spacing: float) -> np.ndarray:
    """[1, N, 2] a random count of robots on a tight square grid, no pair closer than 0.2 m."""
    robots = int(rng.integers(2, 40))
    side = int(np.ceil(np.sqrt(robots)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:robots]
    positions = (grid * rng.uniform(low_spacing, 0.6) + rng.uniform(0, 0.02, (robots, 2)))[None].astype(np.float64)
    closest = min_separation(positions[0])
    return positions * (0.2 / closest) if closest < 0.2 else positions


def test_pairs_never_closer_than_two_radii_on_adversarial_random_cases():
    rng = np.random.default_rng(0)
    dynamics = Dynamics(kind="single_integrator", dt=0.1, v_max=1.0)
    spec = SafetySpec(robot_radius=0.1)
    worst = np.inf
    for _trial in range(30):
        positions = random_block(rng, low_spacing=0.2)
        velocities = np.zeros_like(positions)
        for _ in range(40):
            command = shield(spec, dynamics, positions, adversarial_commands(rng, positions, dynamics.v_max))
            positions, velocities = integrate(dynamics, positions, velocities, command)
            worst = min(worst, min_separation(positions[0]))
    assert worst >= 2 * spec.robot_radius


def test_robots_never_enter_obstacles():
    rng = np.random.default_rng(1)
    dynamics = Dynamics(kind="single_integrator", dt=0.1, v_max=1.0)
    spec = SafetySpec(robot_radius=0.1)
    obstacles = np.array([[[0.0, 0.0, 0.5], [1.5, 0.0, 0.3]]])
    angle = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    positions = np.stack([np.cos(angle), np.sin(angle)], -1)[None] * 2.5
    velocities = np.zeros_like(positions)
    for _ in range(80):
        desired = (obstacles[:, :1, :2] - positions) * 10 + rng.normal(size=positions.shape)
        command = shield(spec, dynamics, positions, desired, obstacles)
        positions, velocities = integrate(dynamics, positions, velocities, command)
        gap = np.linalg.norm(positions[0][:, None] - obstacles[0][None, :, :2], axis=-1) - obstacles[0][:, 2] - 0.1
        assert gap.min() >= 0
        assert min_separation(positions[0]) >= 0.2


def test_free_commands_pass_unchanged():
    dynamics = Dynamics()
    positions = np.array([[[0.0, 0.0], [5.0, 0.0]]])
    desired = np.array([[[0.3, 0.4], [-0.5, 0.0]]])
    assert np.allclose(shield(SafetySpec(), dynamics, positions, desired), desired)


def test_point_mass_pairs_stay_apart_from_rest_under_adversarial_accelerations():
    rng = np.random.default_rng(0)
    dynamics = Dynamics(kind="double_integrator", dt=0.1, v_max=1.0, a_max=2.0)
    spec = SafetySpec(robot_radius=0.1)
    worst = np.inf
    for _trial in range(20):
        positions = random_block(rng, low_spacing=0.25)
        velocities = np.zeros_like(positions)
        for _ in range(50):
            desired = adversarial_commands(rng, positions, dynamics.a_max)
            command = shield(spec, dynamics, positions, desired, None, velocities)
            assert np.linalg.norm(command, axis=-1).max() <= dynamics.a_max + 1e-9  # limits hold
            positions, velocities = integrate(dynamics, positions, velocities, command)
            worst = min(worst, min_separation(positions[0]))
    assert worst >= 2 * spec.robot_radius


def test_head_on_robots_pass_each_other_instead_of_freezing():
    dynamics = Dynamics()
    positions = np.array([[[0.0, 0.0], [3.0, 0.0]]])
    goals = positions[:, ::-1].copy()
    velocities = np.zeros_like(positions)
    for _ in range(100):
        desired = goals - positions
        command = shield(SafetySpec(), dynamics, positions, desired * 5)
        positions, velocities = integrate(dynamics, positions, velocities, command)
        assert min_separation(positions[0]) >= 0.2
    assert np.linalg.norm(positions - goals, axis=-1).max() < 0.05
    frozen = np.array([[[0.0, 0.0], [3.0, 0.0]]])
    for _ in range(100):
        command = shield(SafetySpec(detour_angle=0.0), dynamics, frozen, (goals - frozen) * 5)
        frozen, _ = integrate(dynamics, frozen, np.zeros_like(frozen), command)
    assert np.linalg.norm(frozen - goals, axis=-1).max() > 1.0  # without the detour they deadlock


def crossing_flows(rng, robots_per_flow: int = 12):
    """[1, 3 n, 2] starts and goals of three columns crossing at the origin: one heading right,
    one heading up, one heading left, lanes 0.22-0.4 m apart."""
    n = robots_per_flow
    lane = (np.arange(n) - (n - 1) / 2) * rng.uniform(0.22, 0.4)
    right = np.stack([-4 - rng.uniform(0, 0.5, n), lane], -1)
    up = np.stack([lane + rng.uniform(-0.05, 0.05, n), -4 - rng.uniform(0, 0.5, n)], -1)
    left = np.stack([4 + rng.uniform(0, 0.5, n), lane + 0.1], -1)
    starts = np.concatenate([right, up, left])[None]
    goals = np.concatenate([right * [-1, 1], up * [1, -1], left * [-1, 1]])[None]
    return starts, goals


def test_point_mass_crossing_flows_at_full_speed_stay_apart():
    """Three flows meet at up to v_max with noisy PD commands. The velocity half-planes alone let
    pairs to 0.166 m here (seed 14); the braking segments (gpg_core.braking) keep 2 r."""
    dynamics = Dynamics(kind="double_integrator", dt=0.1, v_max=1.0, a_max=2.0)
    spec = SafetySpec(robot_radius=0.1)
    worst = np.inf
    for seed in range(12, 18):
        rng = np.random.default_rng(seed)
        positions, goals = crossing_flows(rng)
        velocities = np.zeros_like(positions)
        for _ in range(120):
            desired = (goals - positions) * 3 - velocities + rng.normal(size=positions.shape)
            command = shield(spec, dynamics, positions, desired, None, velocities)
            assert np.linalg.norm(command, axis=-1).max() <= dynamics.a_max + 1e-9
            positions, velocities = integrate(dynamics, positions, velocities, command)
            worst = min(worst, min_separation(positions[0]))
    assert worst >= 2 * spec.robot_radius, worst


def test_braking_segments_closest_points_match_a_dense_search():
    rng = np.random.default_rng(4)
    a0, a1, b0, b1 = (rng.normal(size=(200, 2)) for _ in range(4))
    a1[:50] = a0[:50]  # points
    b1[25:75] = b0[25:75]
    b1[75:100] = b0[75:100] + (a1[75:100] - a0[75:100]) * 0.5  # parallel
    near_a, near_b = closest_points(a0, a1, b0, b1)
    exact = np.linalg.norm(near_a - near_b, axis=-1)
    share = np.linspace(0, 1, 301)[None, :, None]
    dense_a, dense_b = a0[:, None] + (a1 - a0)[:, None] * share, b0[:, None] + (b1 - b0)[:, None] * share
    dense = np.linalg.norm(dense_a[:, :, None] - dense_b[:, None], axis=-1).min(axis=(1, 2))
    assert np.all(exact <= dense + 1e-12)
    assert np.all(dense - exact < 0.03)  # the grid's resolution on segments of a few m


def test_stopping_distance_is_the_sum_of_braking_steps():
    dynamics = Dynamics(kind="double_integrator", dt=0.1, v_max=1.0, a_max=2.0)
    for speed in (0.0, 0.15, 0.2, 0.55, 1.0):
        p, v = np.zeros((1, 1, 2)), np.array([[[speed, 0.0]]])
        for _ in range(20):
            p, v = integrate(dynamics, p, v, -clip_norm(v / dynamics.dt, dynamics.a_max))
        travelled = p[0, 0, 0]
        assert abs(travelled - stopping_distance(speed, dynamics.a_max, dynamics.dt)) < 1e-12


def test_one_robots_shield_equals_the_batched_shield_bit_for_bit():
    """Each robot_agent shields its own command alone (rows = [i]: B = Q = 1, the float path of the projections);
    gpg-eval shields all robots at once (numpy over [B, N]). Both give the same bits, for both robot models,
    with obstacles, on adversarial commands in tight blocks (so many constraints are active)."""
    rng = np.random.default_rng(3)
    single = Dynamics(kind="single_integrator", dt=0.1, v_max=1.0)
    point_mass = Dynamics(kind="double_integrator", dt=0.1, v_max=1.0, a_max=2.0)
    spec = SafetySpec(robot_radius=0.1)
    checked = 0
    for trial in range(12):
        dynamics = single if trial % 2 else point_mass
        positions = random_block(rng, low_spacing=0.2)
        robots = positions.shape[1]
        obstacles = np.array([[[*positions[0].mean(0) + rng.uniform(-0.5, 0.5, 2), 0.15]]]) if trial % 3 else None
        velocities = rng.uniform(-0.3, 0.3, positions.shape) if dynamics is point_mass else None
        command = adversarial_commands(rng, positions, dynamics.v_max)
        batched = shield(spec, dynamics, positions, command, obstacles, velocities)
        for i in range(robots):
            alone = shield(spec, dynamics, positions, command[:, [i]], obstacles, velocities, rows=np.array([i]))
            assert np.array_equal(alone[0, 0], batched[0, i]), (trial, i, alone[0, 0], batched[0, i])
            checked += 1
    assert checked > 100


def test_a_command_held_for_several_steps_keeps_pairs_apart_when_the_filter_knows_how_long():
    """A loaded real-time agent steps every second or third period, so its command stays in force that long.
    Commands shielded for one step and held 3 steps let adversarial pairs touch; with hold_s = 3 dt the same
    commands, held 3 steps, keep every pair 2 radii apart."""
    rng = np.random.default_rng(5)
    dynamics = Dynamics(kind="single_integrator", dt=0.1, v_max=1.0)
    closest = {0.0: np.inf, 0.3: np.inf}
    for _trial in range(30):
        start = random_block(rng, low_spacing=0.3)
        command = adversarial_commands(rng, start, dynamics.v_max)
        for hold in closest:
            safe = shield(SafetySpec(robot_radius=0.1, hold_s=hold), dynamics, start, command)
            positions = start
            for _ in range(3):
                positions, _ = integrate(dynamics, positions, None, safe)
            closest[hold] = min(closest[hold], min_separation(positions[0]))
    assert closest[0.3] >= 0.2 - 1e-9, closest
    assert closest[0.0] < 0.2, closest  # (what the filter must know the hold for)
