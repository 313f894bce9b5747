"""Robot dynamics: single integrator and point mass (double integrator).

Both integrate with time step dt (s) on [..., 2] arrays (numpy or torch):

single integrator, control = velocity u (m/s), |u| <= v_max:
    p' = p + dt * u,                 v' = u
point mass, control = acceleration a (m/s^2), |a| <= a_max:
    v' = clip(v + dt * a, v_max),    p' = p + dt * v'   (semi-implicit Euler)

`clip(x, m)` scales x down to norm m when longer. The policy's raw action is
in units of the control limit: the command is limit * clip(action, 1).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

DYNAMICS = ("single_integrator", "double_integrator")


@dataclass(frozen=True)
class Dynamics:
    """Dynamics model and limits.

    Attributes:
        kind: "single_integrator" (velocity control) or "double_integrator"
            (acceleration control, velocity state).
        dt: control period, s.
        v_max: speed limit, m/s.
        a_max: acceleration limit, m/s^2 (double integrator only).
    """

    kind: str = "single_integrator"
    dt: float = 0.1
    v_max: float = 1.0
    a_max: float = 2.0

    def __post_init__(self) -> None:
        if self.kind not in DYNAMICS:
            raise ValueError(f"dynamics {self.kind!r}, expected one of {DYNAMICS}")

    @property
    def control_limit(self) -> float:
        """Norm bound of the control: v_max (m/s) or a_max (m/s^2)."""
        return self.v_max if self.kind == "single_integrator" else self.a_max

    def to_dict(self) -> dict:
        return asdict(self)


def clip_norm(x, limit: float):
    """Scale rows of x [..., 2] (numpy or torch) down to norm `limit` where longer."""
    norm = (x * x).sum(-1, keepdims=True) ** 0.5
    return x * (limit / norm.clip(min=limit))


def command_from_action(dynamics: Dynamics, action):
    """Policy action (units of the control limit) -> control command within limits."""
    return clip_norm(action * dynamics.control_limit, dynamics.control_limit)


def velocity_from_command(dynamics: Dynamics, velocity, command):
    """The velocity (m/s) a cmd_vel carries for a command: the command itself for the single
    integrator; for the point mass the velocity wanted after the step, v + dt a."""
    return command if dynamics.kind == "single_integrator" else velocity + dynamics.dt * command


def command_from_velocity(dynamics: Dynamics, velocity, wanted):
    """Inverse of velocity_from_command: cmd_vel's velocity (m/s) -> the command to integrate."""
    return wanted if dynamics.kind == "single_integrator" else (wanted - velocity) / dynamics.dt


def integrate(dynamics: Dynamics, positions, velocities, command):
    """One step of the dynamics; returns (positions', velocities'), numpy or torch."""
    if dynamics.kind == "single_integrator":
        velocity = clip_norm(command, dynamics.v_max)
    else:
        velocity = clip_norm(velocities + dynamics.dt * clip_norm(command, dynamics.a_max), dynamics.v_max)
    return positions + dynamics.dt * velocity, velocity
