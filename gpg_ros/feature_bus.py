"""The feature topics the agents of one process follow: one subscription per topic, shared.

An agent host (gpg_ros.agent_host) runs dozens of robot_agent nodes in one
process. When each of them subscribed to the feature topic of every robot it
follows (its neighbours, the robots that may list it, those within reach of
becoming neighbours: 17-30 robots each in a 100-robot ring at F2), DDS handed
every message to each following agent and each decoded it again, and every
change of a neighbourhood created or destroyed a DDS reader. On that run, 100
robots over two processes, publishing, creating subscriptions and decoding were
30 % of the agents' CPU (benchmarks/profile_runtime.py).

Here a process subscribes once to each topic any of its agents follows,
decodes each message once (gpg_msgs_py.features.decode_cdr_once) and hands it
to the agents that follow its sender, in the order they began following. What
stays each agent's own: its checks of the sender and the step
(features.check_receiver), its emulated loss and receive delay, its inbox. A
topic no agent follows any longer keeps its reader for LINGER_S, so that a
robot that leaves a neighbourhood and comes back within that time is not
matched anew by DDS; messages on it meanwhile are kept, not decoded.

With a transient-local QoS (lockstep) DDS replays a writer's last `depth`
messages to each new reader, and a robot that has just begun to follow a
neighbour relies on that for the rounds sent before the match. A shared reader
is matched once, so the bus keeps the last `depth` messages of each topic
itself and replays them to each agent that begins to follow it.

A robot_agent alone in its process has a bus of its own: the same code path.
"""
from __future__ import annotations

import collections
import time

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from std_msgs.msg import Float64MultiArray

from gpg_msgs_py import features as wire
from gpg_msgs_py import topics

LINGER_S = 2.0  # s a feature topic no agent follows stays subscribed (wall time)
# Feature subscriptions come and go with the neighbours and all use the agents' own QoS, so they need no QoS-event
# handlers (rclpy's default ones cost a wait-set entry each; other topics keep theirs, whose incompatible-QoS
# warnings help when a real robot's odometry is published otherwise).
NO_QOS_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


class FeatureBus:
    """The shared feature subscriptions of one process, created on `node`.

    Args:
        node: the node that owns the subscriptions (the agent host's first agent, or the lone agent).
        vector_sizes: the feature vector size per layer of the policy every agent of the process runs.
        qos: the feature topics' QoS (lockstep or real time).
    """

    def __init__(self, node: Node, vector_sizes, qos):
        self.node, self.vector_sizes, self.qos = node, list(vector_sizes), qos
        self._followers: dict[int, list] = {}  # sender -> agents following it (receive(message), rejected(error))
        self._subscriptions: dict[int, object] = {}
        self._idle_since: dict[int, float] = {}  # sender -> wall s since no agent follows it
        self._followed_by: dict[int, set[int]] = {}  # id(agent) -> senders it follows
        replays = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        self._history: dict[int, collections.deque] = collections.defaultdict(
            lambda: collections.deque(maxlen=qos.depth if replays else 0))  # sender -> [CDR bytes, decoded or None]

    def follow(self, agent, senders) -> list:
        """`agent` follows exactly `senders` (robot ids) from now on. An agent has `receive_features(message)`
        and `features_rejected(error)`. Returns what the agent is to be replayed of the senders it begins to
        follow (decoded messages or FeatureRejected, oldest first), for it to `deliver` once its own call is
        done: handed here, they would reach it in the middle of setting up its step."""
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
                self._subscriptions[j] = self.node.create_subscription(
                    Float64MultiArray, topics.features_topic(j), lambda data, j=j: self._on_message(j, data),
                    self.qos, raw=True, event_callbacks=NO_QOS_EVENTS)
            replayed += [self._decoded(entry) for entry in self._history.get(j, ())]  # what a reader of its
            # own would have been replayed
        for j in [j for j, since in self._idle_since.items() if now - since >= LINGER_S]:
            self.node.destroy_subscription(self._subscriptions.pop(j))
            del self._idle_since[j], self._followers[j]
            self._history.pop(j, None)
        return replayed

    def subscribed(self) -> list[int]:
        """The senders whose topics have a reader now (followed or lingering)."""
        return sorted(self._subscriptions)

    def _on_message(self, sender: int, data: bytes) -> None:
        entry = [data, None]
        history = self._history[sender]
        if history.maxlen:
            history.append(entry)
        followers = self._followers.get(sender)
        if followers:  # else lingering: no one follows it now
            item = self._decoded(entry)
            for agent in list(followers):
                deliver(item, agent)

    def _decoded(self, entry: list):
        """The message of `entry` [CDR bytes, decoded or None], decoded once (or the FeatureRejected)."""
        if entry[1] is None:
            try:
                entry[1] = wire.decode_cdr_once(entry[0], self.vector_sizes)
            except wire.FeatureRejected as error:
                entry[1] = error
        return entry[1]


def deliver(item, agent) -> None:
    """Hand a decoded message, or the FeatureRejected of one that could not be read, to `agent`."""
    if isinstance(item, wire.FeatureRejected):
        agent.features_rejected(item)
    else:
        agent.receive_features(item)
