"""The CDR fast paths agree with rclpy's own serializer."""
import numpy as np
import pytest

pytest.importorskip("rclpy")
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from gpg_msgs_py import cdr, state  # noqa: E402
from gpg_sim_node.sim_node import odometry_template  # noqa: E402


def test_pose_array_decodes_like_rclpy():
    rng = np.random.default_rng(0)
    for count, frame in ((0, ""), (1, "w"), (7, "world"), (100, "a_longer_frame_id")):
        points = rng.normal(0, 10, (count, 2))
        msg = state.encode_points(points, frame_id=frame)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
        sec, nanosec, decoded = cdr.pose_array_from_cdr(serialize_message(msg))
        assert (sec, nanosec) == (12, 345)
        assert np.array_equal(decoded, points)
    with pytest.raises(cdr.CdrError):
        cdr.pose_array_from_cdr(b"\x00\x01\x00\x00\x05")


def test_odometry_template_renders_what_rclpy_would_serialize():
    template = odometry_template(3)
    data = template.render(sec=7, nanosec=500_000_000, x=1.5, y=-2.25, vx=0.125, vy=-0.5)
    odom = deserialize_message(data, Odometry)
    assert (odom.header.stamp.sec, odom.header.stamp.nanosec) == (7, 500_000_000)
    assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (1.5, -2.25)
    assert (odom.twist.twist.linear.x, odom.twist.twist.linear.y) == (0.125, -0.5)
    assert odom.child_frame_id == "robot_3/base_link" and odom.pose.pose.orientation.w == 1.0
    expected = Odometry()
    expected.header.stamp.sec, expected.header.stamp.nanosec = 7, 500_000_000
    expected.header.frame_id, expected.child_frame_id = "world", "robot_3/base_link"
    expected.pose.pose.position.x, expected.pose.pose.position.y = 1.5, -2.25
    expected.pose.pose.orientation.w = 1.0
    expected.twist.twist.linear.x, expected.twist.twist.linear.y = 0.125, -0.5
    assert odom == expected  # every field (padding bytes in CDR are not initialised, so not bytes)
