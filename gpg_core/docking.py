"""Final approach (beyond the paper): the last few centimetres to the target goal.

A learned policy's mean action need not vanish exactly on the goal: a policy can
settle 0.1-0.16 m off it, just outside a goal radius of 0.1 m, for good (the
single-integrator weights trained with a 0.15 m radius parked one robot of
uniform-100-s41 0.155 m off its goal: 0.99 covered). Within
`dock_radius` of its target (the first goal of its observation, shown free and,
within the saturation distance s, as its exact relative vector r = s x[0:2]),
a robot replaces the policy's action by a straight approach:

    single integrator: velocity gain r / dt (gain 1: arrives next step, within v_max),
    point mass:        next velocity r / DOCK_TIME, i.e. a = (r / DOCK_TIME - v) / dt,

both in units of the control limit like any action, and still through the
safety filter. Between dock_radius / 2 and dock_radius the two actions are
blended linearly, so the command has no jump where docking starts (a jump
would turn a rounding difference between two evaluations into a different run). The
target is the goal the robot holds (goal selection `assigned`) or its nearest goal
(`nearest`), so the approach never pulls a robot towards a goal that is not its
target; gpg-train's default radius is 0.25 m.

`gain` < 1 closes only that share of the gap per step. Acting on a position one
step old (asynchronous robots), the deadbeat approach x' = x - (x_prev - g) has
its poles on the unit circle (z^2 - z + 1 = 0) and circles the goal for good;
gain 1/2 (z^2 - z + 1/2 = 0, |z| = 0.71) settles. gpg-eval and lockstep runs use 1.

A robot on its final approach takes no deadlock-breaking detour in the safety
filter (gpg_core.safety): its approach is blocked only by a robot standing at
or beside its goal, and the sideways detour pushed it off the goal and back
every few steps. A robot stopped 0.12 m from a goal (gpg-eval --kill) let the
robot holding that goal reach 0.09 m of it, within the 0.1 m goal radius, and
the detour took it out again every 0.5 s for the rest of the run (110 robots /
100 goals, gaussian seed 3: covered at 1.35 x CAPT, then 6.5 x by the 2 s hold).
Except beside a disk: within dock_radius + detour_clearance of a disk's edge
the target may be the obstacle detour's waypoint (gpg_core.detour: at the
tangent distance sqrt(d^2 - R^2) <= dock_radius only if d - rho <= clearance +
dock_radius), not the goal, and the detour is what takes the robot round the
disk (without it, four obstacle formations ended at 0.98-0.99 covered, a robot
rocking beside a disk 1.5 m from its goal).

`in_flight` (m, asynchronous robots) is how far the robot's own commands already
sent will still move it before this one acts (its odometry is older than the
next step of its base): the approach aims from there, a Smith predictor. Without
it, a robot whose commands act two steps after the position they answer
(delayed links) comes in at full speed and crosses its goal back and forth (at
v_max for good with a 0.15 m radius; with 0.25 m still 3 cm off after 4-8 s).
"""
from __future__ import annotations

import math

import numpy as np

from gpg_core.dynamics import Dynamics
from gpg_core.observation import ObservationSpec

DOCK_TIME = 0.5  # s: the point mass closes the remaining gap by dt / DOCK_TIME per step


def _target(spec: ObservationSpec, observation: np.ndarray, in_flight=None) -> np.ndarray:
    """[..., 2] m: the target's relative vector (exact within the saturation distance), less `in_flight`."""
    target = observation[..., 0:2] * spec.feature_scale
    return target if in_flight is None else target - in_flight


def approach_share(spec: ObservationSpec, dock_radius: float, observation: np.ndarray, in_flight=None) -> np.ndarray:
    """[...] share in [0, 1] of the final approach in each robot's action: 1 within dock_radius / 2 of its
    target (m), 0 beyond dock_radius or with no free target; `in_flight` as in `dock`."""
    if dock_radius <= 0:
        return np.zeros(observation.shape[:-1])
    target = _target(spec, observation, in_flight)
    radius = min(dock_radius, spec.feature_scale)
    share = np.clip(2 * (radius - np.linalg.norm(target, axis=-1)) / radius, 0.0, 1.0)
    return np.where(observation[..., 2] > 0, share, 0.0)


def disks_within(positions: np.ndarray, obstacles, distance: float, rows=None) -> np.ndarray:
    """[B, Q] bool: robots `rows` (default all) of positions [B, N, 2] within `distance` (m) of the edge of
    a disk of obstacles [B, M, 3] (x, y, radius; None or M = 0: none)."""
    own = positions if rows is None else positions[:, np.asarray(rows, dtype=np.int64)]
    if obstacles is None or obstacles.shape[-2] == 0:
        return np.zeros(own.shape[:-1], dtype=bool)
    gap = np.linalg.norm(own[:, :, None] - obstacles[:, None, :, :2], axis=-1) - obstacles[:, None, :, 2]
    return (gap <= distance).any(-1)


def dock(dynamics: Dynamics, spec: ObservationSpec, dock_radius: float, observation: np.ndarray, action: np.ndarray,
         gain: float = 1.0, in_flight=None):
    """Actions [..., 2] with the final approach applied where the target is within `dock_radius` (m);
    `gain`: share of the remaining gap the single integrator closes per step; `in_flight` [..., 2]:
    own displacement (m) still to come from commands already sent (None: none)."""
    share = approach_share(spec, dock_radius, observation, in_flight)
    if not share.any():
        return action
    target = _target(spec, observation, in_flight)
    if dynamics.kind == "single_integrator":
        approach = gain * target / (dynamics.dt * dynamics.v_max)
    else:
        velocity = observation[..., -2:] * spec.v_max  # the point mass observes its own velocity last
        approach = (target / DOCK_TIME - velocity) / (dynamics.dt * dynamics.a_max)
    return action + share[..., None] * (approach - action)


def commands_in_flight(sent, state_step: int, now: float, dt: float) -> np.ndarray:
    """m: how far commands already sent still move a robot between the state of step `state_step`
    (the time of its newest odometry) and the base's step at which a command sent `now` first acts.

    The base steps at t = b dt and then applies the newest command it has (gpg_sim_node; a real base
    acting at once moves less, so this is the most the robot can be ahead): state b = state b - 1 +
    dt v_b, v_b the newest command sent before b dt. A command sent now acts from step
    B = floor(now / dt) + 1, so the states state_step + 1 .. B - 1 are already decided.

    Args:
        sent: [(time sent s, velocity [2] m/s)] in the order sent (the same clock as `now`).
        state_step: step of the state the robot's position is from.
        now: s.
        dt: s.
    """
    moved = np.zeros(2)
    for b in range(state_step + 1, math.floor(now / dt + 1e-6) + 1):
        before = [velocity for at, velocity in sent if at < b * dt - 1e-9]
        if before:
            moved += dt * np.asarray(before[-1], dtype=np.float64)
    return moved
