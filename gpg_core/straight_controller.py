"""A hand-written controller: what the learned filter is measured against (no learning, no exchange).

Each robot drives straight at the target its observation shows first (the goal
it holds in the assignment, a spare's stand-by point, or the detour
waypoint around a sensed obstacle), with the same assignment, final approach
and safety filter as the policy it borrows them from. Its action, in units of
the control limit like a policy's, from the target offset r (exact within the
saturation distance s of the observation, its direction beyond):

    single integrator:  a = r / max(|r|, v_max dt)              (full speed, arriving within a step)
    point mass:         v* = min(v_max, sqrt(2 a_max |r|)) r / |r|,   a = (v* - v) / (a_max dt)

The point mass brakes on the square-root profile that stops it at the target
from any speed within a_max. Nothing here uses the graph; the assignment runs on
its own messages, so the controller runs over ROS too (robot_agent's
`controller:=straight`).
"""
from __future__ import annotations

import numpy as np

from gpg_core.graph import GraphShift
from gpg_core.policy_folder import ControllerConfig, Policy

CONTROLLERS = ("policy", "straight")


def straight_action(config: ControllerConfig, observation: np.ndarray) -> np.ndarray:
    """[..., 2] actions (units of the control limit) toward each robot's first observed target."""
    dynamics, spec = config.dynamics, config.observation
    offset = observation[..., 0:2] * spec.feature_scale
    distance = np.linalg.norm(offset, axis=-1, keepdims=True)
    if dynamics.kind == "single_integrator":
        return offset / np.maximum(distance, dynamics.v_max * dynamics.dt)
    velocity = observation[..., -2:] * spec.v_max  # the point mass observes its own velocity last
    speed = np.minimum(dynamics.v_max, np.sqrt(2.0 * dynamics.a_max * distance))
    wanted = speed * offset / np.maximum(distance, 1e-9)
    return (wanted - velocity) / (dynamics.a_max * dynamics.dt)


class StraightController:
    """The hand-written controller with `policy`'s observation, assignment, final approach and shield;
    `evaluation.BatchedControl` runs it as it runs a policy (`config`, `actor`)."""

    def __init__(self, policy: Policy):
        self.config = policy.config
        self.training = {"controller": "straight", "borrowed_from": policy.training.get("out", "")}

    def act(self, observation: np.ndarray, shift: GraphShift) -> np.ndarray:
        return straight_action(self.config, observation)

    def actor(self):
        """The filter stage for one run (as Policy.actor): stateless, `act` itself."""
        return self.act
