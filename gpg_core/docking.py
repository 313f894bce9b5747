"""Final approach (beyond the paper): the last few centimetres to the target goal.

A learned policy's mean action need not vanish exactly on the goal: a policy can
settle 0.1-0.15 m off it, just outside a goal radius of 0.1 m, for good. Within
`dock_radius` of its target (the first goal of its observation, shown free and,
within the saturation distance s, as its exact relative vector r = s x[0:2]),
a robot replaces the policy's action by a straight approach:

    single integrator: velocity gain r / dt (gain 1: arrives next step, within v_max),
    point mass:        next velocity r / DOCK_TIME, i.e. a = (r / DOCK_TIME - v) / dt,

both in units of the control limit like any action, and still through the
safety filter. Between dock_radius / 2 and dock_radius the two actions are
blended linearly, so the command has no jump where docking starts (a jump
would turn a rounding difference between two evaluations into a different run). Goals are at least 0.4 m apart, so a dock radius below 0.2 m
never pulls a robot towards a goal next to its own.

`gain` < 1 closes only that share of the gap per step. Acting on a position one
step old (asynchronous robots), the deadbeat approach x' = x - (x_prev - g) has
its poles on the unit circle (z^2 - z + 1 = 0) and circles the goal for good;
gain 1/2 (z^2 - z + 1/2 = 0, |z| = 0.71) settles. gpg-eval and lockstep runs use 1.
"""
from __future__ import annotations

import numpy as np

from gpg_core.dynamics import Dynamics
from gpg_core.observation import ObservationSpec

DOCK_TIME = 0.5  # s: the point mass closes the remaining gap by dt / DOCK_TIME per step


def dock(dynamics: Dynamics, spec: ObservationSpec, dock_radius: float, observation: np.ndarray, action: np.ndarray,
         gain: float = 1.0):
    """Actions [..., 2] with the final approach applied where the target is within `dock_radius` (m);
    `gain`: share of the remaining gap the single integrator closes per step."""
    if dock_radius <= 0:
        return action
    target = observation[..., 0:2] * spec.feature_scale  # exact within the saturation distance
    radius = min(dock_radius, spec.feature_scale)
    share = np.clip(2 * (radius - np.linalg.norm(target, axis=-1)) / radius, 0.0, 1.0)  # 1 within radius / 2
    share = np.where(observation[..., 2] > 0, share, 0.0)
    if not share.any():
        return action
    if dynamics.kind == "single_integrator":
        approach = gain * target / (dynamics.dt * dynamics.v_max)
    else:
        velocity = observation[..., -2:] * spec.v_max  # the point mass observes its own velocity last
        approach = (target / DOCK_TIME - velocity) / (dynamics.dt * dynamics.a_max)
    return action + share[..., None] * (approach - action)
