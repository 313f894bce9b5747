"""The topic bus of an agent process (gpg_ros.topic_bus, here its feature topics) over real DDS: one reader per followed topic, each
message decoded once for every agent that follows its sender, the transient-local history replayed to an agent
that begins following late, a reader that has delivered nothing yet reported unmatched, and a topic no one follows
any longer dropped after its linger time."""
import contextlib
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from gpg_msgs_py import features as wire  # noqa: E402
from gpg_msgs_py import topics  # noqa: E402
from gpg_ros import topic_bus  # noqa: E402

SIZES = [4]


class Follower:
    """What the bus hands an agent: the messages in order, and the rejections."""

    def __init__(self):
        self.messages, self.rejected = [], []

    def receive_features(self, message):
        self.messages.append((message.sender, message.step))

    def features_rejected(self, error):
        self.rejected.append(str(error))


def message(sender: int, step: int, size: int = 4) -> bytes:
    return wire.encode_cdr(wire.FeatureMessage(sender, step, 0, 1, np.arange(size, dtype=float)))


def spin_until(executor, condition, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    assert condition(), "timed out"


@contextlib.contextmanager
def bus_and_sender(domain: int):
    """(the bus's node, a sender node, an executor spinning both), in a context of their own on `domain`."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node("bus", context=context)
        sender = rclpy.create_node("sender", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(sender)
        yield node, sender, executor
    finally:
        rclpy.shutdown(context=context)


def test_followers_share_one_reader_and_a_late_follower_is_replayed_the_history(ros_domain, monkeypatch):
    monkeypatch.setattr(topic_bus, "LINGER_S", 0.0)
    with bus_and_sender(ros_domain) as (node, sender, executor):
        pub = sender.create_publisher(Float64MultiArray, topics.features_topic(7), topics.FEATURES_LOCKSTEP)
        bus = topic_bus.feature_bus(node, SIZES, topics.FEATURES_LOCKSTEP)
        first, second, late = Follower(), Follower(), Follower()
        assert bus.follow(first, [7]) == [] and bus.follow(second, [7, 7]) == []
        assert bus.subscribed() == [7]
        assert bus.unmatched([7, 8]) == [7, 8]  # a reader not yet heard from, and no reader
        spin_until(executor, lambda: pub.get_subscription_count() == 1)
        for step in range(3):
            pub.publish(message(7, step))
        pub.publish(message(7, 3, size=5))  # the wrong size for the policy: rejected, for each follower
        spin_until(executor, lambda: len(first.rejected) == 1 and len(second.rejected) == 1)
        assert first.messages == second.messages == [(7, 0), (7, 1), (7, 2)]
        assert bus.unmatched([7, 8]) == [8]  # robot 7's reader has delivered: its silence would count
        assert "has 5 values, expected 4" in first.rejected[0]
        replayed = bus.follow(late, [7])  # handed back, not delivered inside the call
        assert late.messages == []
        for item in replayed:
            bus.deliver(item, late)
        assert late.messages == [(7, 0), (7, 1), (7, 2)] and len(late.rejected) == 1
        for follower in (first, second, late):
            bus.follow(follower, [])
        bus.follow(first, [])  # the linger time (0 here) has passed: the reader is gone
        assert bus.subscribed() == []
        spin_until(executor, lambda: pub.get_subscription_count() == 0)


def test_a_decoder_that_raises_something_else_costs_one_message_not_the_process(ros_domain, monkeypatch):
    """A bug of ours in a decoder (here made on purpose for one message) is that message's rejection, for each
    follower, logged once; the next messages are taken."""
    with bus_and_sender(ros_domain) as (node, sender, executor):
        pub = sender.create_publisher(Float64MultiArray, topics.features_topic(5), topics.FEATURES_LOCKSTEP)
        decode = wire.decode_cdr_once

        def failing_on_step_1(data, sizes, key=None):
            decoded = decode(data, sizes, key)
            if decoded.step == 1:
                raise TypeError("a bug")
            return decoded

        monkeypatch.setattr(wire, "decode_cdr_once", failing_on_step_1)
        bus = topic_bus.feature_bus(node, SIZES, topics.FEATURES_LOCKSTEP)
        first, second = Follower(), Follower()
        bus.follow(first, [5])
        bus.follow(second, [5])
        spin_until(executor, lambda: pub.get_subscription_count() == 1)
        for step in range(4):
            pub.publish(message(5, step))
        spin_until(executor, lambda: len(first.messages) == 3 and len(second.messages) == 3)
        assert first.messages == second.messages == [(5, 0), (5, 2), (5, 3)]
        assert first.rejected == second.rejected == ["decoder error: TypeError"]
