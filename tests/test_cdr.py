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


def test_odometry_decodes_like_rclpy():
    rng = np.random.default_rng(1)
    for frame, child in (("", ""), ("odom", "base_link"), ("a_longer_odom_frame", "robot_12/base_link_x")):
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 42, 999_999_999
        msg.header.frame_id, msg.child_frame_id = frame, child
        values = rng.normal(0, 3, 13)
        pose, twist = msg.pose.pose, msg.twist.twist
        (pose.position.x, pose.position.y, pose.position.z, pose.orientation.x, pose.orientation.y,
         pose.orientation.z, pose.orientation.w, twist.linear.x, twist.linear.y, twist.linear.z, twist.angular.x,
         twist.angular.y, twist.angular.z) = (float(v) for v in values)
        msg.pose.covariance = rng.normal(0, 1, 36)
        msg.twist.covariance = rng.normal(0, 1, 36)
        sec, nanosec, decoded = cdr.odometry_from_cdr(serialize_message(msg))
        assert (sec, nanosec) == (42, 999_999_999)
        assert decoded == tuple(float(values[i]) for i in (0, 1, 3, 4, 5, 6, 7, 8, 12))
    with pytest.raises(cdr.CdrError):
        cdr.odometry_from_cdr(serialize_message(Odometry())[:60])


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


def test_feature_messages_built_as_bytes_equal_rclpy_serialisation():
    from std_msgs.msg import Float64MultiArray, String

    from gpg_msgs_py import features as wire

    rng = np.random.default_rng(1)
    for size in (0, 1, 18, 32):
        message = wire.FeatureMessage(3, 41, 1, 2, rng.normal(size=size))
        raw = wire.encode_cdr(message)
        assert deserialize_message(raw, Float64MultiArray) == wire.encode(message)
        decoded = wire.decode_cdr(serialize_message(wire.encode(message)), [size, size])
        assert decoded.vector.tolist() == message.vector.tolist()
        assert (decoded.sender, decoded.step, decoded.layer, decoded.hop) == (3, 41, 1, 2)
    with pytest.raises(wire.FeatureRejected, match="not a Float64MultiArray"):
        wire.decode_cdr(b"\x00\x01\x00\x00\x01", [18])
    for text in ("", "a", '{"robot": 3}'):
        assert deserialize_message(cdr.string_to_cdr(text), String).data == text


def test_a_corrupt_feature_message_is_rejected_with_the_field_named():
    from gpg_msgs_py import features as wire

    good = wire._values(wire.FeatureMessage(3, 41, 0, 2, np.random.default_rng(2).normal(size=50)))
    sizes, senders = [50, 50, 0], range(20)
    def read(values):  # a decode, then the receiver's checks (sender known, at most 2 steps ahead of 40)
        return wire.check_receiver(wire._validated(values, sizes), senders, 40, 2)

    assert read(good).vector.tolist() == good[wire.HEADER_SIZE:].tolist()
    corruptions = {"non-finite": (-1, np.nan), "format": (0, 7.0), "unknown sender": (1, 99.0),
                   "steps ahead": (2, 80.0), "hops count from 1": (4, 0.0), "the policy has 3": (3, 5.0),
                   "not a non-negative integer": (2, 2.5)}
    for reason, (index, value) in corruptions.items():
        bad = good.copy()
        bad[index] = value
        with pytest.raises(wire.FeatureRejected, match=reason):
            read(bad)
    with pytest.raises(wire.FeatureRejected, match="has 49 values, expected 50"):
        read(good[:-1])


def test_assignment_messages_built_as_bytes_equal_rclpy_serialisation_and_corrupt_ones_are_rejected():
    from std_msgs.msg import Float64MultiArray

    from gpg_core.assignment.protocol import ProtocolSpec
    from gpg_core.assignment.robot import AssignmentMessage
    from gpg_msgs_py import assignment as wire

    spec = ProtocolSpec()
    entries = np.array([[4, 1.25, 0, 2.0, -1.5, 3 * 2**20 + 4, 7], [9, 0.5, 1, -3.0, 0.25, 2**20 + 1, -1]])
    message = AssignmentMessage(4, 12345, 3 * 2**20 + 4, 77, 2**51 + 5, 30, (1, 9, 12), entries)
    raw = wire.encode_cdr(message)
    plain = deserialize_message(raw, Float64MultiArray)
    assert plain.layout.data_offset == wire.HEADER_SIZE + 3 and plain.layout.dim[0].size == 14
    received = wire.decode_cdr(serialize_message(plain), spec, 20)
    assert (received.sender, received.round) == (4, 77) and received.message == message
    keepalive = AssignmentMessage(4, 12345, 3 * 2**20 + 4, 80, 2**51 + 5, 30, (), np.zeros((0, 7)))
    assert wire.decode_cdr(wire.encode_cdr(keepalive), spec, 20).message == keepalive  # the header-only path
    silent = wire.decode_cdr(wire.encode_silent_cdr(4, 81, 12345), spec, 20)
    assert (silent.sender, silent.round, silent.message) == (4, 81, None)
    good = wire._values(message, 0)
    header = wire.HEADER_SIZE
    corruptions = {"format": (0, 2.0), "robots 0..19": (1, 25.0), "no integer": (4, 1.5),
                   "names a robot outside": (header, 40.0), "gone flag": (header + 3 + 2, 2.0),
                   "not finite": (header + 3 + 1, np.inf)}
    for reason, (index, value) in corruptions.items():
        bad = good.copy()
        bad[index] = value
        with pytest.raises(wire.AssignmentRejected, match=reason):
            wire.decode_values(bad, spec, 20)
    with pytest.raises(wire.AssignmentRejected, match="its header announces"):
        wire.decode_values(good[:-1], spec, 20)
    too_many = np.concatenate([good[:header], np.zeros(0)])
    too_many[8] = spec.slots + 1
    with pytest.raises(wire.AssignmentRejected, match="at most"):
        wire.decode_values(too_many, spec, 20)


def test_command_templates_render_what_rclpy_would_serialize():
    from geometry_msgs.msg import Twist, TwistStamped

    plain = deserialize_message(state.command_template(False).render(vx=0.5, vy=-0.25, wz=0.0), Twist)
    assert (plain.linear.x, plain.linear.y, plain.linear.z, plain.angular.z) == (0.5, -0.25, 0.0, 0.0)
    stamped = deserialize_message(state.command_template(True, "robot_2/base_link").render(
        vx=0.1, vy=0.0, wz=-1.5, sec=3, nanosec=200_000_000), TwistStamped)
    assert (stamped.header.stamp.sec, stamped.header.stamp.nanosec) == (3, 200_000_000)
    assert stamped.header.frame_id == "robot_2/base_link"
    assert (stamped.twist.linear.x, stamped.twist.angular.z) == (0.1, -1.5)
