"""Frames and drive models between the planar world and a real robot (SI units).

- `Frame2D`: the world-from-odom transform (x, y in m, yaw in rad) that puts
  a robot's odometry frame into the shared world frame of the goals.
- `body_from_world`: a holonomic robot takes its velocity command in its body
  frame (geometry_msgs/Twist convention).
- `unicycle_from_planar`: a differential-drive robot cannot move sideways;
  controlling the point at `lookahead` L ahead of its axle instead of the axle
  itself makes the map invertible: with heading theta,
      v     =  cos(theta) vx + sin(theta) vy                (m/s)
      omega = (-sin(theta) vx + cos(theta) vy) / L          (rad/s)
  so the look-ahead point moves with the planar velocity (vx, vy) the policy asked for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def rotation(yaw: float) -> np.ndarray:
    """2 x 2 rotation by yaw (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Frame2D:
    """Pose of frame B in frame A: p_A = R(yaw) p_B + (x, y)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def point(self, p) -> np.ndarray:
        return rotation(self.yaw) @ np.asarray(p, dtype=np.float64) + np.array([self.x, self.y])

    def heading(self, yaw: float) -> float:
        return math.atan2(math.sin(yaw + self.yaw), math.cos(yaw + self.yaw))


def body_from_world(velocity, yaw: float) -> np.ndarray:
    """World-frame planar velocity (m/s) -> the same vector in the body frame of heading yaw."""
    return rotation(-yaw) @ np.asarray(velocity, dtype=np.float64)


def lookahead_point(position, yaw: float, body_velocity, omega: float, lookahead: float):
    """Axle position (m), heading (rad), body velocity (m/s) and turn rate (rad/s) -> position (m)
    and body-frame velocity (m/s) of the point `lookahead` m ahead, the point a unicycle steers."""
    point = np.asarray(position, dtype=np.float64) + lookahead * np.array([math.cos(yaw), math.sin(yaw)])
    vx, vy = body_velocity
    return point, np.array([vx, vy + lookahead * omega])


def unicycle_from_planar(velocity, yaw: float, lookahead: float, v_max: float, omega_max: float) -> tuple[float, float]:
    """Planar velocity (m/s) of the look-ahead point -> (v m/s, omega rad/s), clipped to the limits."""
    if lookahead <= 0:
        raise ValueError(f"lookahead {lookahead} m must be > 0")
    vx, vy = np.asarray(velocity, dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    v = c * vx + s * vy
    omega = (-s * vx + c * vy) / lookahead
    return float(np.clip(v, -v_max, v_max)), float(np.clip(omega, -omega_max, omega_max))
