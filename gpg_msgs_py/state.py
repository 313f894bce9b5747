"""Encode and decode the shared state topics: swarm poses, goals, obstacles.

- `/swarm/poses`, `/goals`: geometry_msgs/PoseArray in the world frame, one
  pose per robot (index = robot id) or per goal; x, y in m, z = 0, identity
  orientation unless a heading is known (robot poses carry the yaw).
- `/obstacles`: std_msgs/Float64MultiArray of M disks, dims ("obstacles", M, 3 M)
  and ("xyr", 3, 3): rows (x, y, r), m.
"""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, Twist, TwistStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from gpg_msgs_py import cdr

WORLD_FRAME = "world"


class StateRejected(ValueError):
    """A state message that must not be used; str() is the reason, one line."""


COMMAND_SENTINELS = {"sec": (1234567891, "<i"), "nanosec": (987654321, "<I"), "vx": (333.625, "<d"),
                     "vy": (444.875, "<d"), "wz": (555.125, "<d")}


def command_template(stamped: bool, frame_id: str = "") -> cdr.CdrTemplate:
    """A velocity command (Twist, or TwistStamped in `frame_id`) serialized once; each step patches
    linear x (vx), linear y (vy), angular z (wz) and, stamped, the stamp (sec, nanosec) into its bytes."""
    twist = Twist()
    twist.linear.x, twist.linear.y = COMMAND_SENTINELS["vx"][0], COMMAND_SENTINELS["vy"][0]
    twist.angular.z = COMMAND_SENTINELS["wz"][0]
    if not stamped:
        return cdr.CdrTemplate(twist, {k: v for k, v in COMMAND_SENTINELS.items() if k in ("vx", "vy", "wz")})
    msg = TwistStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = COMMAND_SENTINELS["sec"][0], COMMAND_SENTINELS["nanosec"][0]
    msg.header.frame_id = frame_id
    msg.twist = twist
    return cdr.CdrTemplate(msg, COMMAND_SENTINELS)


def seconds_to_stamp(seconds: float) -> Time:
    """Seconds (sim or wall time) -> builtin_interfaces/Time."""
    sec = int(math.floor(seconds))
    return Time(sec=sec, nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def stamp_to_seconds(stamp) -> float:
    """A header stamp (anything with sec and nanosec) -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def step_of(stamp, dt: float) -> int:
    """The control step k of a stamp t = k dt (dt in s)."""
    return int(round(stamp_to_seconds(stamp) / dt))


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Heading (rad, about +z) -> (x, y, z, w)."""
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """(x, y, z, w) -> heading about +z, rad."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def encode_points(points: np.ndarray, stamp=None, yaws: np.ndarray | None = None, frame_id: str = WORLD_FRAME) -> PoseArray:
    """[N, 2] positions (m), optional headings [N] (rad) -> PoseArray."""
    msg = PoseArray()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    poses = []
    for n, (x, y) in enumerate(np.asarray(points, dtype=np.float64)):
        pose = Pose()
        pose.position.x, pose.position.y = float(x), float(y)
        if yaws is not None:
            q = yaw_to_quaternion(float(yaws[n]))
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
        else:
            pose.orientation.w = 1.0
        poses.append(pose)
    msg.poses = poses
    return msg


def decode_points(msg: PoseArray, what: str = "poses") -> np.ndarray:
    """PoseArray -> [N, 2] positions (m); StateRejected on non-finite values."""
    points = np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(points).all():
        bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        raise StateRejected(f"{what} entry {bad} is not finite: {points[bad].tolist()}")
    return points


def encode_obstacles(obstacles: np.ndarray) -> Float64MultiArray:
    """[M, 3] disks (x, y, r), m -> Float64MultiArray."""
    disks = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label="obstacles", size=len(disks), stride=3 * len(disks)),
                                   MultiArrayDimension(label="xyr", size=3, stride=3)], data_offset=0)
    return Float64MultiArray(layout=layout, data=disks.ravel().tolist())


def decode_obstacles(msg: Float64MultiArray) -> np.ndarray:
    """Float64MultiArray -> [M, 3]; StateRejected when malformed."""
    return obstacle_rows(msg.data)


def obstacle_rows(values) -> np.ndarray:
    """Float64 values x0, y0, r0, x1, ... (m) -> [M, 3] disks; StateRejected unless whole finite rows with r > 0."""
    data = np.asarray(values, dtype=np.float64)
    if data.size % 3:
        raise StateRejected(f"obstacle message of {data.size} values, not rows of (x, y, r)")
    disks = data.reshape(-1, 3)
    if not np.isfinite(disks).all() or (disks[:, 2] <= 0).any():
        raise StateRejected("obstacle message with non-finite values or a radius <= 0")
    return disks
