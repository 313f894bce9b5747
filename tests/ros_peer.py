"""A node of a test's own over real DDS and helpers for the ROS tests (imported by them; pytest puts tests/ on sys.path)."""
import subprocess
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


class RosPeer:
    """A node of the test's own, in its own rclpy context on the test's domain."""

    def __init__(self, domain: int, name: str):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def wait_for_subscribers(self, *publishers, timeout: float = 30.0) -> None:
        """Spin until every publisher has matched a subscriber (the agent is up)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and not all(p.get_subscription_count() for p in publishers):
            self.spin_for(0.05)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def stop(process) -> str:
    """SIGINT a node's process (Ctrl-C), then SIGKILL it if it has not exited within 15 s; its output."""
    process.send_signal(2)
    try:
        output, _ = process.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
    return output


def odometry(x: float, y: float, stamp):
    """nav_msgs/Odometry at (x, y) m of its frame, heading 0, stamped `stamp`."""
    from nav_msgs.msg import Odometry

    msg = Odometry()
    msg.header.stamp = stamp
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.w = 1.0
    return msg
