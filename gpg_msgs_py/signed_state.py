"""The state messages of a keyed fleet, signed: swarm poses, goal lists, goal requests, the e-stop, obstacles.

Their standard types have no field for an authenticator (a PoseArray's
frame_id is the frame RViz and TF look up; a Bool is one value), so a keyed
fleet sends each beside its standard message on a signed companion topic,
std_msgs/Float64MultiArray with data [stamp sec, stamp nanosec, values ...]
and the authenticator of gpg_msgs_py.fleet_key in its dimension label:

| companion | values | beside |
|---|---|---|
| `/swarm/poses_signed` | x0, y0, x1, y1, ... (m), index = robot id | `/swarm/poses` |
| `/swarm/goals_signed` (latched) | the goals' x, y (m) | `/goals` |
| `/swarm/goals_request_signed` (latched) | a new goal list for the goals publisher | `/swarm/goals_request` |
| `/swarm/estop_signed` (latched) | 1 (stop) or 0 | `/swarm/estop` |
| `/obstacles_signed` (latched) | the disks' x, y, r (m) | `/obstacles` |

A keyed agent acts on the companions only; what arrives on the standard topics
is counted as refused ("unsigned"), so tools keep their standard messages and
an intruder's go nowhere. Each companion's stamp must not go back
(`NewerStamps`): an older one is a replay. The latched companions are repeated
every REPEAT_S by their publishers: a latched reader keeps the newest message
only, so a flood of forged ones could otherwise keep the fleet's from a robot
that starts late.
"""
from __future__ import annotations

import numpy as np

from gpg_msgs_py import cdr
from gpg_msgs_py.fleet_key import FleetKey, Refused
from gpg_msgs_py.state import StateRejected, obstacle_rows

POSES_SIGNED = "/swarm/poses_signed"
GOALS_SIGNED = "/swarm/goals_signed"
GOALS_REQUEST_SIGNED = "/swarm/goals_request_signed"
ESTOP_SIGNED = "/swarm/estop_signed"
OBSTACLES_SIGNED = "/obstacles_signed"
KINDS = {POSES_SIGNED: b"poses", GOALS_SIGNED: b"goals", GOALS_REQUEST_SIGNED: b"goals request",
         ESTOP_SIGNED: b"estop", OBSTACLES_SIGNED: b"obstacles"}
REPEAT_S = 1.0  # wall s between repeats of a latched companion (the goal list, the obstacles)


class StateRefused(Refused):
    """A signed state message that is malformed or not the fleet's; `cause` as fleet_key's, or 'malformed'."""


def encode(topic: str, key: FleetKey, stamp, values) -> bytes:
    """The companion message of `topic` (a key of KINDS) at `stamp` (sec, nanosec) holding float64 `values`."""
    data = np.concatenate([[float(stamp.sec), float(stamp.nanosec)], np.asarray(values, dtype=np.float64).ravel()])
    kind = KINDS[topic]
    return cdr.float64_multi_array_to_cdr(data, key.label(kind, kind.decode(), data), 2)


def decode(topic: str, key: FleetKey, data: bytes) -> tuple[float, np.ndarray]:
    """(stamp s, values) of a companion message of `topic`, its authenticator checked; StateRefused otherwise."""
    try:
        label, values = cdr.float64_multi_array_parts(data)
    except cdr.CdrError as error:
        raise StateRefused("malformed", f"{topic}: {error}") from None
    try:
        key.check(KINDS[topic], label, values)
    except Refused as refused:
        raise StateRefused(refused.cause, f"{topic}: {refused}") from None
    if len(values) < 2 or not np.isfinite(values).all():
        raise StateRefused("malformed", f"{topic}: a stamp and finite values expected")
    return values[0] + values[1] * 1e-9, values[2:]


def points(values: np.ndarray, topic: str) -> np.ndarray:
    """[N, 2] positions (m) of a poses or goals companion's values; StateRefused for an odd count."""
    if len(values) % 2:
        raise StateRefused("malformed", f"{topic}: {len(values)} values, expected x, y pairs")
    return values.reshape(-1, 2)


def read_points(topic: str, key: FleetKey, data: bytes, newer: "NewerStamps") -> tuple[float, np.ndarray]:
    """(stamp s, [N, 2] positions m) of a poses, goals or goal-request companion: its authenticator checked, its
    stamp not older than the newest `newer` took on that topic; StateRefused otherwise."""
    stamp, values = decode(topic, key, data)
    positions = points(values, topic)
    newer.admit(topic, stamp)
    return stamp, positions


def read_obstacles(key: FleetKey, data: bytes, newer: "NewerStamps") -> tuple[float, np.ndarray]:
    """(stamp s, [M, 3] disks x, y, r m) of an obstacles companion: its authenticator checked, whole finite rows
    with r > 0, its stamp not older than the newest taken; StateRefused otherwise."""
    stamp, values = decode(OBSTACLES_SIGNED, key, data)
    try:
        disks = obstacle_rows(values)
    except StateRejected as error:
        raise StateRefused("malformed", f"{OBSTACLES_SIGNED}: {error}") from None
    newer.admit(OBSTACLES_SIGNED, stamp)
    return stamp, disks


def read_estop(key: FleetKey, data: bytes, newer: "NewerStamps") -> tuple[float, bool]:
    """(stamp s, whether to stop) of an e-stop companion: its authenticator checked, its stamp not older than the
    newest taken; StateRefused otherwise."""
    stamp, values = decode(ESTOP_SIGNED, key, data)
    newer.admit(ESTOP_SIGNED, stamp)
    return stamp, bool(len(values) and values[0] != 0)


class NewerStamps:
    """The newest stamp taken per companion topic: an older one is refused as a replay ('replayed')."""

    def __init__(self):
        self._newest: dict[str, float] = {}

    def admit(self, topic: str, stamp: float) -> None:
        newest = self._newest.get(topic, -np.inf)
        if stamp < newest:
            raise StateRefused("replayed", f"{topic}: stamp {stamp:.3f} s older than the newest taken, {newest:.3f} s")
        self._newest[topic] = stamp
