"""Start-up and clean shutdown shared by every runtime process (agents, simulator, launcher).

It lives here, beside the topics and QoS every process shares, so that
gpg_ros and gpg_sim_node both use it without depending on each other.

rclpy's own SIGINT handler shuts the context down under a running executor,
which then fails in the middle of a callback. Here SIGINT and SIGTERM only set
a flag; the spin loop sees it between callbacks, the nodes are destroyed and
the context is shut down in order, and whatever a node must close on the way
out (a bag) is closed by its `close()` before that.
"""
from __future__ import annotations

import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import Executor
from rclpy.signals import SignalHandlerOptions


class StopFlag:
    """Set by SIGINT / SIGTERM (or by code: `set()`)."""

    def __init__(self):
        self._event = threading.Event()
        self.signal_name: str | None = None

    def set(self, signal_name: str | None = None) -> None:
        self.signal_name = signal_name
        self._event.set()

    def __bool__(self) -> bool:
        return self._event.is_set()


DOMAIN_ID_MAX = 232  # Fast DDS: above it the UDP port numbers of a domain pass 65535


class DomainError(ValueError):
    """ROS_DOMAIN_ID is not a domain DDS can use."""


def check_domain_id() -> None:
    """Raise DomainError (one line) when ROS_DOMAIN_ID is set to anything but 0..DOMAIN_ID_MAX."""
    value = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if value and not (value.isdigit() and int(value) <= DOMAIN_ID_MAX):
        raise DomainError(f"ROS_DOMAIN_ID={value}: expected a whole number from 0 to {DOMAIN_ID_MAX} "
                          f"(0-101 is the safe range on Linux)")


def init(args=None) -> StopFlag:
    """rclpy.init without rclpy's signal handlers; returns the flag the signals set.
    Raises DomainError for an unusable ROS_DOMAIN_ID."""
    check_domain_id()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda number, _frame: stop.set(signal.Signals(number).name))
    return stop


def make_executor() -> Executor:
    """rclpy's C++ EventsExecutor where this rclpy has it (Jazzy: experimental), else the
    SingleThreadedExecutor. With dozens of nodes in one process the latter rebuilds a wait
    set of every subscription and timer on each spin, which dominated a 50-robot run."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    return EventsExecutor()


def spin_until(executor: Executor, stop: StopFlag, nodes, period: float = 0.05) -> None:
    """Spin until `stop` is set, then close and destroy `nodes` and shut rclpy down."""
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=period)
    finally:
        shutdown(executor, nodes)


def shutdown(executor: Executor, nodes) -> None:
    """Close (a node's `close()`, if it has one: a bag), remove and destroy `nodes`; shut rclpy down. Each
    node's `begin_close()`, if it has one, runs first, for all of them: the agents of one process send their
    last commands at once, then wait for them together rather than one after the other."""
    for node in nodes:
        begin_close = getattr(node, "begin_close", None)
        if begin_close is not None:
            begin_close()
    for node in nodes:
        close = getattr(node, "close", None)
        if close is not None:
            close()
        executor.remove_node(node)
        node.destroy_node()
    rclpy.try_shutdown()


def run_node(program: str, make_node, user_errors: tuple[type[Exception], ...], argv=None) -> int:
    """main() of a one-node process: build the node (a user error is one line and exit 2), spin it
    until SIGINT / SIGTERM, shut down cleanly, exit 0."""
    try:
        stop = init(argv)
    except DomainError as error:
        print(f"{program}: {error}", file=sys.stderr)
        return 2
    try:
        node = make_node()
    except user_errors as error:
        print(f"{program}: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(node)
    spin_until(executor, stop, [node])
    return 0
