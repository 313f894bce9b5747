"""The laboratory's intruder: a participant on the fleet's domain without its key (gpg-swarm --intruder).

    python -m gpg_ros.intruder --robots N --what goals:4:24 --what features:4:24:200 ... [--target ROBOT]

Each `--what WHAT:T0:T1[:RATE]` publishes from T0 to T1 simulated seconds
(played against /clock), RATE messages a second (default 10; up to thousands:
they go out in bursts at most MAX_TICK_HZ times a second), what an attacker on
the network could:

- goals: a goal list of its own (the fleet's first list mirrored in x) on `/goals`, and signed with a key of
  its own on `/swarm/goals_signed`;
- estop: `/swarm/estop` true (latched), and signed with its own key on `/swarm/estop_signed`;
- obstacles: a disk over the fleet's goals on `/obstacles`, and signed with its own key on `/obstacles_signed`;
- poses: every robot 1 m off where it is, on `/swarm/poses` and signed with its own key on
  `/swarm/poses_signed`;
- features: messages on the target robot's `gpg/features` topic, in turn well-formed with random values at
  the robot's current step (no authenticator, made anew each tick), a real message of its own with random
  bytes changed, and random bytes (the last two from a pool of POOL_SIZE made anew every second, so that a
  flood costs the intruder a publish each);
- replay: the target robot's own feature and assignment messages, recorded as they pass and published again
  about REPLAY_DELAY_S later (valid authenticators, old counters); RATE is not used: each is replayed once.

On exit it prints one line of what it sent, per kind. Whether the fleet refused
it is in the agents' diagnostics (gpg-swarm's summary adds them up).
"""
from __future__ import annotations

import argparse
import collections
import os
import sys

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Float64MultiArray

from gpg_msgs_py import cdr, runtime, signed_state, state, topics
from gpg_msgs_py import features as wire
from gpg_msgs_py.fleet_key import FleetKey

KINDS = ("goals", "estop", "obstacles", "poses", "features", "replay")
DEFAULT_RATE_HZ = 10.0
MAX_TICK_HZ = 100.0  # the intruder's timer at most: a higher RATE goes out in bursts
REPLAY_DELAY_S = 1.0  # wall s between recording a robot's message and publishing it again
POOL_SIZE = 64  # mutated and random feature messages made at a time
USAGE = f"expected WHAT:T0:T1[:RATE] with WHAT one of {', '.join(KINDS)}, 0 <= T0 < T1 (simulated s), RATE > 0 (Hz)"


def parse_what(text: str) -> tuple[str, float, float, float]:
    """'goals:4:24' -> ('goals', 4.0, 24.0, DEFAULT_RATE_HZ); 'features:4:24:200' -> (..., 200.0); ValueError in
    one line otherwise."""
    kind, *numbers = text.split(":")
    try:
        start, end, *rate = [float(n) for n in numbers]
    except ValueError:
        raise ValueError(f"--intruder {text!r}: {USAGE}") from None
    rate = rate[0] if len(rate) == 1 else (DEFAULT_RATE_HZ if not rate else -1.0)
    if kind not in KINDS or not 0 <= start < end or not 0 < rate < 1e6:
        raise ValueError(f"--intruder {text!r}: {USAGE}")
    return kind, start, end, rate


class Intruder(Node):
    """The intruder node; see the module docstring."""

    def __init__(self, robots: int, plan: list[tuple[str, float, float, float]], goals: np.ndarray, target: int = 0):
        super().__init__("intruder")
        self.robots, self.plan, self.target = robots, plan, target
        self.own_key = FleetKey(os.urandom(32))  # a key of its own: not the fleet's
        self.goals = goals * np.array([-1.0, 1.0])
        centre, spread = goals.mean(axis=0), float(np.ptp(goals, axis=0).max(initial=0.0))
        self.obstacle = np.array([[centre[0], centre[1], spread / 2 + 1.0]])
        self.sim_time = 0.0
        self.positions: np.ndarray | None = None  # the fleet's poses, heard on /swarm/poses (m)
        self.forged: np.ndarray | None = None  # the last poses it published, 1 m off those
        self.sent = collections.Counter()
        self.owed = collections.Counter()  # kind -> messages due but not yet sent (a fraction carried over)
        self.recorded: collections.deque = collections.deque()  # (wall s, publisher, CDR bytes)
        self.own_messages: collections.deque = collections.deque(maxlen=16)  # the target's, for mutation
        self.pool: list[bytes] = []  # mutated and random feature messages
        self.pool_made_at = -1.0  # wall s
        self.rng = np.random.default_rng(0)
        self.pubs = {
            "goals": self.create_publisher(PoseArray, topics.GOALS, topics.LATCHED),
            "goals_signed": self.create_publisher(Float64MultiArray, signed_state.GOALS_SIGNED, topics.LATCHED),
            "estop": self.create_publisher(Bool, topics.ESTOP, topics.LATCHED),
            "estop_signed": self.create_publisher(Float64MultiArray, signed_state.ESTOP_SIGNED, topics.LATCHED),
            "obstacles": self.create_publisher(Float64MultiArray, topics.OBSTACLES, topics.LATCHED),
            "obstacles_signed": self.create_publisher(Float64MultiArray, signed_state.OBSTACLES_SIGNED,
                                                      topics.LATCHED),
            "poses": self.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE),
            "poses_signed": self.create_publisher(Float64MultiArray, signed_state.POSES_SIGNED, topics.STATE),
            "features": self.create_publisher(Float64MultiArray, topics.features_topic(target),
                                              topics.FEATURES_REALTIME),
            "assignment": self.create_publisher(Float64MultiArray, topics.assignment_topic(target),
                                                topics.ASSIGNMENT_REALTIME),
        }
        self.create_subscription(Clock, topics.CLOCK, self._on_clock, topics.STATE)
        self.create_subscription(PoseArray, topics.SWARM_POSES, self._on_poses, topics.SENSOR, raw=True)
        for kind, qos in (("features", topics.FEATURES_REALTIME), ("assignment", topics.ASSIGNMENT_REALTIME)):
            topic = (topics.features_topic if kind == "features" else topics.assignment_topic)(target)
            self.create_subscription(Float64MultiArray, topic, lambda data, k=kind: self._record(k, data), qos,
                                     raw=True)
        self.tick_s = 1.0 / min(MAX_TICK_HZ, max(rate for _, _, _, rate in plan)) if plan else 1.0
        self.create_timer(self.tick_s, self._act)

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = state.stamp_to_seconds(msg.clock)

    def _on_poses(self, data: bytes) -> None:
        try:
            positions = cdr.pose_array_from_cdr(data)[2]
        except cdr.CdrError:
            return
        if self.forged is None or positions.shape != self.forged.shape or not np.array_equal(positions, self.forged):
            self.positions = positions  # the fleet's, not its own forgery heard back

    def _record(self, kind: str, data: bytes) -> None:
        data = bytes(data)
        if kind == "features":
            self.own_messages.append(data)
        if self._rate("replay"):
            self.recorded.append((self.get_clock().now().nanoseconds * 1e-9, self.pubs[kind], data))

    def _rate(self, kind: str) -> float:
        """Messages a second of `kind` now (0: not active)."""
        return sum(rate for k, t0, t1, rate in self.plan if k == kind and t0 <= self.sim_time < t1)

    def _due(self, kind: str) -> int:
        """How many messages of `kind` go out this tick: its rate times the tick, the fraction carried over."""
        self.owed[kind] += self._rate(kind) * self.tick_s
        count = int(self.owed[kind])
        self.owed[kind] -= count
        return count

    def _act(self) -> None:
        stamp = state.seconds_to_stamp(self.sim_time)
        for _ in range(self._due("goals")):
            self._send("goals", state.encode_points(self.goals, stamp), self.goals, stamp)
        for _ in range(self._due("estop")):
            self._send("estop", Bool(data=True), [1.0], stamp)
        for _ in range(self._due("obstacles")):
            self._send("obstacles", state.encode_obstacles(self.obstacle), self.obstacle, stamp)
        for _ in range(self._due("poses")):
            if self.positions is not None:
                self.forged = self.positions + 1.0
                self._send("poses", state.encode_points(self.forged, stamp), self.forged, stamp)
        now = self.get_clock().now().nanoseconds * 1e-9
        due = self._due("features")
        if due:
            if now - self.pool_made_at >= 1.0:
                self.pool, self.pool_made_at = [self._damaged_feature_message(n) for n in range(POOL_SIZE)], now
            well_formed = self._well_formed_feature_message()
            first = self.sent["features"]
            for n in range(due):
                k = first + n  # in turn over the whole run, at any rate
                self.pubs["features"].publish(well_formed if k % 3 == 0 else self.pool[k % POOL_SIZE])
            self.sent["features"] += due
        while self.recorded and now - self.recorded[0][0] >= REPLAY_DELAY_S:
            _, publisher, data = self.recorded.popleft()
            publisher.publish(data)
            self.sent["replay"] += 1

    def _send(self, kind: str, plain, values, stamp) -> None:
        """`kind`'s standard message, and its signed companion under the intruder's own key."""
        self.pubs[kind].publish(plain)
        topic = {"goals": signed_state.GOALS_SIGNED, "estop": signed_state.ESTOP_SIGNED,
                 "obstacles": signed_state.OBSTACLES_SIGNED, "poses": signed_state.POSES_SIGNED}[kind]
        self.pubs[f"{kind}_signed"].publish(signed_state.encode(topic, self.own_key, stamp, values))
        self.sent[kind] += 2

    def _well_formed_feature_message(self) -> bytes:
        """CDR bytes of a feature message of the target at its current step, random values, no authenticator."""
        step = int(round(self.sim_time / 0.1))
        return wire.encode_cdr(wire.FeatureMessage(self.target, step, int(self.rng.integers(0, 2)),
                                                   int(self.rng.integers(0, 3)),
                                                   self.rng.normal(size=int(self.rng.choice([18, 2, 64])))))

    def _damaged_feature_message(self, n: int) -> bytes:
        """CDR bytes for the target's feature topic: one of its own messages with random bytes changed (odd n,
        once it has been heard), else random bytes."""
        if n % 2 and self.own_messages:
            data = np.frombuffer(self.own_messages[int(self.rng.integers(len(self.own_messages)))], np.uint8).copy()
            at = self.rng.integers(0, len(data), size=int(self.rng.integers(1, 8)))
            data[at] = self.rng.integers(0, 256, size=len(at))
            return data.tobytes()
        return self.rng.integers(0, 256, size=int(self.rng.integers(0, 400)), dtype=np.uint8).tobytes()

    def close(self) -> None:
        print("intruder: sent " + (", ".join(f"{count} {kind}" for kind, count in sorted(self.sent.items())) or
                                   "nothing"), file=sys.stderr, flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpg_ros.intruder", description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, required=True)
    p.add_argument("--what", action="append", default=[], metavar="WHAT:T0:T1[:RATE]")
    p.add_argument("--target", type=int, default=0, help="the robot whose topics features and replay aim at")
    p.add_argument("--scenario", default=None, help="the fleet's scenario (its goals, mirrored, are the forged list)")
    args = p.parse_args(argv)
    try:
        plan = [parse_what(text) for text in args.what]
    except ValueError as error:
        print(f"gpg_ros.intruder: {error}", file=sys.stderr)
        return 2
    goals = np.zeros((1, 2))
    if args.scenario:
        from gpg_core.scenario import load_scenario

        goals = load_scenario(args.scenario).goals
    stop = runtime.init([])
    node = Intruder(args.robots, plan, goals, args.target)
    executor = runtime.make_executor()
    executor.add_node(node)
    runtime.spin_until(executor, stop, [node])
    return 0


if __name__ == "__main__":
    sys.exit(main())
