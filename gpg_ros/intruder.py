"""The laboratory's intruder: a participant on the fleet's domain without its key (gpg-swarm --intruder).

    python -m gpg_ros.intruder --robots N --what goals:4:24 --what estop:4:24 ... [--rate HZ]

From T0 to T1 simulated seconds (played against /clock) it publishes, `rate`
times a second, what an attacker on the network could:

- goals: a goal list of its own (the fleet's first list mirrored in x) on `/goals`, and signed with a key of
  its own on `/swarm/goals_signed`;
- estop: `/swarm/estop` true (latched), and signed with its own key on `/swarm/estop_signed`;
- features: a feature message of every robot, random values at the robot's current step, on each robot's
  `gpg/features` topic, without an authenticator;
- replay: the robots' own feature and assignment messages, recorded as they pass and published again about
  a second later (valid authenticators, old counters);
- poses: every robot 1 m off where it is, on `/swarm/poses` and signed with its own key on
  `/swarm/poses_signed`.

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

KINDS = ("goals", "estop", "features", "replay", "poses")
REPLAY_DELAY_S = 1.0  # wall s between recording a robot's message and publishing it again


def parse_what(text: str) -> tuple[str, float, float]:
    """'goals:4:24' -> ('goals', 4.0, 24.0); ValueError in one line otherwise."""
    kind, _, span = text.partition(":")
    t0, _, t1 = span.partition(":")
    try:
        start, end = float(t0), float(t1)
    except ValueError:
        raise ValueError(f"--intruder {text!r}: expected WHAT:T0:T1 with WHAT one of {', '.join(KINDS)}") from None
    if kind not in KINDS or not 0 <= start < end:
        raise ValueError(f"--intruder {text!r}: expected WHAT:T0:T1 with WHAT one of {', '.join(KINDS)} and "
                         f"0 <= T0 < T1 (simulated s)")
    return kind, start, end


class Intruder(Node):
    """The intruder node; see the module docstring."""

    def __init__(self, robots: int, plan: list[tuple[str, float, float]], rate: float, goals: np.ndarray):
        super().__init__("intruder")
        self.robots, self.plan = robots, plan
        self.own_key = FleetKey(os.urandom(32))  # a key of its own: not the fleet's
        self.goals = goals * np.array([-1.0, 1.0])
        self.sim_time = 0.0
        self.positions: np.ndarray | None = None
        self.sent = collections.Counter()
        self.recorded: collections.deque = collections.deque()  # (wall s, publisher, CDR bytes)
        self.rng = np.random.default_rng(0)
        self.pubs = {
            "goals": self.create_publisher(PoseArray, topics.GOALS, topics.LATCHED),
            "goals_signed": self.create_publisher(Float64MultiArray, signed_state.GOALS_SIGNED, topics.LATCHED),
            "estop": self.create_publisher(Bool, topics.ESTOP, topics.LATCHED),
            "estop_signed": self.create_publisher(Float64MultiArray, signed_state.ESTOP_SIGNED, topics.LATCHED),
            "poses": self.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE),
            "poses_signed": self.create_publisher(Float64MultiArray, signed_state.POSES_SIGNED, topics.STATE),
        }
        self.robot_pubs = {(kind, i): self.create_publisher(Float64MultiArray, topic(i), qos)
                           for kind, topic, qos in (("features", topics.features_topic, topics.FEATURES_REALTIME),
                                                    ("assignment", topics.assignment_topic, topics.ASSIGNMENT_REALTIME))
                           for i in range(robots)}
        self.create_subscription(Clock, topics.CLOCK, self._on_clock, topics.STATE)
        self.create_subscription(PoseArray, topics.SWARM_POSES, self._on_poses, topics.SENSOR, raw=True)
        if any(kind == "replay" for kind, _, _ in plan):
            for (kind, i), publisher in self.robot_pubs.items():
                topic = (topics.features_topic if kind == "features" else topics.assignment_topic)(i)
                qos = topics.FEATURES_REALTIME if kind == "features" else topics.ASSIGNMENT_REALTIME
                self.create_subscription(Float64MultiArray, topic, lambda data, p=publisher: self._record(p, data),
                                         qos, raw=True)
        self.create_timer(1.0 / rate, self._act)

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = state.stamp_to_seconds(msg.clock)

    def _on_poses(self, data: bytes) -> None:
        try:
            self.positions = cdr.pose_array_from_cdr(data)[2]
        except cdr.CdrError:
            pass

    def _record(self, publisher, data: bytes) -> None:
        if self._active("replay"):
            self.recorded.append((self.get_clock().now().nanoseconds * 1e-9, publisher, bytes(data)))

    def _active(self, kind: str) -> bool:
        return any(k == kind and t0 <= self.sim_time < t1 for k, t0, t1 in self.plan)

    def _act(self) -> None:
        stamp = state.seconds_to_stamp(self.sim_time)
        if self._active("goals"):
            self.pubs["goals"].publish(state.encode_points(self.goals, stamp))
            self.pubs["goals_signed"].publish(signed_state.encode(signed_state.GOALS_SIGNED, self.own_key, stamp,
                                                                  self.goals))
            self.sent["goals"] += 2
        if self._active("estop"):
            self.pubs["estop"].publish(Bool(data=True))
            self.pubs["estop_signed"].publish(signed_state.encode(signed_state.ESTOP_SIGNED, self.own_key, stamp, [1.0]))
            self.sent["estop"] += 2
        if self._active("poses") and self.positions is not None:
            shifted = self.positions + 1.0
            self.pubs["poses"].publish(state.encode_points(shifted, stamp))
            self.pubs["poses_signed"].publish(signed_state.encode(signed_state.POSES_SIGNED, self.own_key, stamp,
                                                                  shifted))
            self.sent["poses"] += 2
        if self._active("features"):
            step = int(round(self.sim_time / 0.1))
            for i in range(self.robots):
                message = wire.FeatureMessage(i, step, 0, 1, self.rng.normal(size=18))
                self.robot_pubs[("features", i)].publish(wire.encode_cdr(message))
                self.sent["features"] += 1
        now = self.get_clock().now().nanoseconds * 1e-9
        while self.recorded and now - self.recorded[0][0] >= REPLAY_DELAY_S:
            _, publisher, data = self.recorded.popleft()
            publisher.publish(data)
            self.sent["replay"] += 1

    def close(self) -> None:
        print("intruder: sent " + (", ".join(f"{count} {kind}" for kind, count in sorted(self.sent.items())) or
                                   "nothing"), file=sys.stderr, flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpg_ros.intruder", description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, required=True)
    p.add_argument("--what", action="append", default=[], metavar="WHAT:T0:T1")
    p.add_argument("--rate", type=float, default=10.0, help="Hz of each kind's messages (features: per robot)")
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
    node = Intruder(args.robots, plan, args.rate, goals)
    executor = runtime.make_executor()
    executor.add_node(node)
    runtime.spin_until(executor, stop, [node])
    return 0


if __name__ == "__main__":
    sys.exit(main())
