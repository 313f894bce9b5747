"""The robot topics the agents of one process follow (feature vectors, assignment messages): one subscription
per topic, shared.

An agent host (gpg_ros.agent_host) runs dozens of robot_agent nodes in one
process. When each of them subscribed to the feature topic of every robot it
follows (its neighbours, the robots that may list it, those within reach of
becoming neighbours: 17-30 robots each in a 100-robot ring at F2), DDS handed
every message to each following agent and each decoded it again, and every
change of a neighbourhood created or destroyed a DDS reader. On that run, 100
robots over two processes, publishing, creating subscriptions and decoding were
30 % of the agents' CPU (benchmarks/profile_runtime.py).

Here a process subscribes once to each topic any of its agents follows,
decodes each message once (gpg_msgs_py.features.decode_cdr_once,
gpg_msgs_py.assignment.decode_cdr) and hands it to the agents that follow its
sender, in the order they began following. What stays each agent's own: its
checks of the sender and the step (features.check_receiver), its emulated loss
and receive delay, its inbox. A topic no agent follows any longer keeps its
reader for LINGER_S, so that a robot that leaves a neighbourhood and comes back
within that time is not matched anew by DDS; messages on it meanwhile are kept,
not decoded. One bus serves one kind of topic (`feature_bus`, `assignment_bus`).

With a transient-local QoS (lockstep) DDS replays a writer's last `depth`
messages to each new reader, and a robot that has just begun to follow a
neighbour relies on that for the rounds sent before the match. A shared reader
is matched once, so the bus keeps the last `depth` messages of each topic
itself and replays them to each agent that begins to follow it.

A robot_agent alone in its process has a bus of its own: the same code path.
"""
from __future__ import annotations

import collections
import contextlib
import time
import traceback

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from std_msgs.msg import Float64MultiArray

import numpy as np

from gpg_msgs_py import assignment as assignment_wire
from gpg_msgs_py import cdr
from gpg_msgs_py import features as wire
from gpg_msgs_py import topics
from gpg_msgs_py.fleet_key import FleetKey, Refused, ReplayWindow

LINGER_S = 2.0  # s a topic no agent follows stays subscribed (wall time)
REPEAT_S = 0.5  # wall s a keyed fleet takes copies of a member's message after its first (feature_repeats)
REORDER_STEPS = 2  # steps behind a member's newest feature message that a keyed fleet still takes (reordering)
MATCH_GRACE_S = 2.0  # wall s a new reader that has delivered nothing yet may still be waiting for DDS to match it
# Feature subscriptions come and go with the neighbours and all use the agents' own QoS, so they need no QoS-event
# handlers (rclpy's default ones cost a wait-set entry each; other topics keep theirs, whose incompatible-QoS
# warnings help when a real robot's odometry is published otherwise).
NO_QOS_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


class TopicBus:
    """The shared subscriptions of one process to one kind of robot topic, created on `node`.

    Args:
        node: the node that owns the subscriptions (the agent host's first agent, or the lone agent).
        topic_of: robot id -> its topic.
        decode: (CDR bytes, sender id of the topic) -> the decoded message; raises `rejection` for a message that
            cannot be read (or, in a keyed fleet, is refused).
        rejection: the exception type `decode` raises.
        qos: the topics' QoS (lockstep or real time).
        receive, reject: the names of the agent's methods a message and a rejection go to.
    """

    def __init__(self, node: Node, topic_of, decode, rejection: type[Exception], qos, receive: str, reject: str):
        self.node, self.topic_of, self.decode, self.rejection, self.qos = node, topic_of, decode, rejection, qos
        self.receive, self.reject = receive, reject
        self._decoder_failed = False  # a decoder raised something else than its rejection (logged once)
        self._followers: dict[int, list] = {}  # sender -> agents following it
        self._subscriptions: dict[int, object] = {}
        self._idle_since: dict[int, float] = {}  # sender -> wall s since no agent follows it
        self._followed_by: dict[int, set[int]] = {}  # id(agent) -> senders it follows
        self._matching: dict[int, float] = {}  # sender -> wall s its reader was made, until its first message
        replays = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self._history: dict[int, collections.deque] = collections.defaultdict(
            lambda: collections.deque(maxlen=qos.depth if replays else 0))  # sender -> [CDR bytes, decoded or None]

    def follow(self, agent, senders) -> list:
        """`agent` follows exactly `senders` (robot ids) from now on. Returns what the agent is to be replayed of
        the senders it begins to follow (decoded messages or rejections, oldest first), for it to `deliver` once
        its own call is done: handed here, they would reach it in the middle of setting up its step."""
        replayed = []
        now = time.monotonic()
        wanted = set(int(j) for j in senders)
        before = self._followed_by.get(id(agent), set())
        for j in before - wanted:
            followers = self._followers[j]
            followers.remove(agent)
            if not followers:
                self._idle_since[j] = now
        self._followed_by[id(agent)] = wanted
        for j in [j for j in dict.fromkeys(int(j) for j in senders) if j not in before]:
            self._followers.setdefault(j, []).append(agent)
            self._idle_since.pop(j, None)
            if j not in self._subscriptions:
                self._matching[j] = now
                self._subscriptions[j] = self.node.create_subscription(
                    Float64MultiArray, self.topic_of(j), lambda data, j=j: self._on_message(j, data),
                    self.qos, raw=True, event_callbacks=NO_QOS_EVENTS)
            replayed += [self._decoded(entry) for entry in self._history.get(j, ())]  # what a reader of its
            # own would have been replayed
        for j in [j for j, since in self._idle_since.items() if now - since >= LINGER_S]:
            self._matching.pop(j, None)
            self.node.destroy_subscription(self._subscriptions.pop(j))
            del self._idle_since[j], self._followers[j]
            self._history.pop(j, None)
        return replayed

    def unmatched(self, senders) -> list[int]:
        """Those of `senders` whose messages cannot reach this process yet: no reader, or a reader made less than
        MATCH_GRACE_S ago that has delivered nothing (DDS may still be matching it)."""
        now = time.monotonic()
        for j in [j for j, made in self._matching.items() if now - made >= MATCH_GRACE_S]:
            del self._matching[j]
        return [j for j in senders if j not in self._subscriptions or j in self._matching]

    def subscribed(self) -> list[int]:
        """The senders whose topics have a reader now (followed or lingering)."""
        return sorted(self._subscriptions)

    def _on_message(self, sender: int, data: bytes) -> None:
        self._matching.pop(sender, None)
        entry = [data, None, sender]
        history = self._history[sender]
        if history.maxlen:
            history.append(entry)
        followers = self._followers.get(sender)
        if followers:  # else lingering: no one follows it now
            item = self._decoded(entry)
            for agent in list(followers):
                self.deliver(item, agent)

    def _decoded(self, entry: list):
        """The message of `entry` [CDR bytes, decoded or None, sender], decoded once (or the rejection). Anything
        else a decoder raises on bytes from the network is a bug of ours (tests/test_decoders_fuzzed.py looks for
        them); it becomes a rejection too, logged once with its traceback, so that one message cannot stop every
        agent of the process."""
        if entry[1] is None:
            try:
                entry[1] = self.decode(entry[0], entry[2])
            except self.rejection as error:
                entry[1] = error
            except Exception as error:  # noqa: BLE001 -- see the docstring
                if not self._decoder_failed:
                    self._decoder_failed = True
                    self.node.get_logger().error(f"decoder error on robot_{entry[2]}'s {self.topic_of(entry[2])} "
                                                 f"(reported once; the message is rejected):\n"
                                                 f"{traceback.format_exc()}")
                entry[1] = self.rejection(f"decoder error: {type(error).__name__}")
                entry[1].topic_of = entry[2]
        return entry[1]

    def deliver(self, item, agent) -> None:
        """Hand a decoded message, or the rejection of one that could not be read, to `agent`."""
        if isinstance(item, self.rejection):
            getattr(agent, self.reject)(item)
        else:
            getattr(agent, self.receive)(item)


def feature_bus(node: Node, vector_sizes, qos, key: FleetKey | None = None) -> TopicBus:
    """The bus of the feature topics, decoded for a policy's vector sizes per layer; with the fleet `key`, each
    message's authenticator checked first and each sender's (step, layer, hop) held to its ReplayWindow (copies
    within REPEAT_S taken, steps up to REORDER_STEPS behind let through)."""
    sizes = list(vector_sizes)
    if key is None:
        def decode_open(data: bytes, sender: int):
            with _on_topic_of(sender):
                return wire.decode_cdr_once(data, sizes)

        return TopicBus(node, topics.features_topic, decode_open, wire.FeatureRejected, qos, "receive_features",
                        "features_rejected")
    window = ReplayWindow(REPEAT_S, behind=REORDER_STEPS)

    def decode(data: bytes, sender: int):
        with _on_topic_of(sender):
            _early(window, sender, data, slice(2, 5), wire.FeatureRefused)  # a replay costs no authenticator check
            message = wire.decode_cdr_once(data, sizes, key)
            _admit(window, sender, (message.step, message.layer, message.hop), wire.FeatureRefused)
        return message

    return TopicBus(node, topics.features_topic, decode, wire.FeatureRejected, qos, "receive_features",
                    "features_rejected")


def assignment_bus(node: Node, spec, num_robots: int | None, qos, key: FleetKey | None = None) -> TopicBus:
    """The bus of the assignment topics, checked against the protocol `spec` and a swarm of `num_robots` (None: any
    size; each agent then checks the ids against its own swarm); with the fleet `key`, each message's
    authenticator checked first and each sender's rounds held to its ReplayWindow."""
    bound = assignment_wire.MAX_ROBOTS if num_robots is None else num_robots
    if key is None:
        def decode_open(data: bytes, sender: int):
            with _on_topic_of(sender):
                return assignment_wire.decode_cdr(data, spec, bound)

        return TopicBus(node, topics.assignment_topic, decode_open, assignment_wire.AssignmentRejected, qos,
                        "receive_assignment", "assignment_rejected")
    window = ReplayWindow(REPEAT_S)

    def decode(data: bytes, sender: int):
        with _on_topic_of(sender):
            _early(window, sender, data, slice(4, 5), assignment_wire.AssignmentRefused)
            received = assignment_wire.decode_cdr(data, spec, bound, key)
            _admit(window, sender, (received.round,), assignment_wire.AssignmentRefused)
        return received

    return TopicBus(node, topics.assignment_topic, decode, assignment_wire.AssignmentRejected, qos,
                    "receive_assignment", "assignment_rejected")


def _early(window: ReplayWindow, sender: int, data: bytes, counter_at: slice, refusal) -> None:
    """Refuse an old counter (values[counter_at] of the message, not yet authenticated) before the authenticator
    and the fields are checked: a flood of replays then costs a parse each. A message that cannot be parsed here
    is left to the decoder's own rejection."""
    try:
        values = cdr.float64_multi_array_parts(data)[1][counter_at]
    except cdr.CdrError:
        return
    if len(values) == counter_at.stop - counter_at.start and np.isfinite(values).all():
        try:
            window.check(sender, tuple(int(v) for v in values), time.monotonic())
        except Refused as refused:
            raise refusal(refused) from None


def _admit(window: ReplayWindow, sender: int, counter: tuple, refusal) -> None:
    try:
        window.admit(sender, counter, time.monotonic())
    except Refused as refused:
        raise refusal(refused) from None


@contextlib.contextmanager
def _on_topic_of(sender: int):
    """A rejection or refusal raised within names the robot whose topic the message came on (its `topic_of`
    attribute), so the agents log one line per cause and sender."""
    try:
        yield
    except (wire.FeatureRejected, assignment_wire.AssignmentRejected) as rejected:
        rejected.topic_of = sender
        raise
