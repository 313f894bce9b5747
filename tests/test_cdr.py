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
        message = wire.FeatureMessage(3, 41, 1, 1, (0, 5, 12), rng.normal(size=size), goal=7, proposal=-1,
                                      orphans=((4, 30), (9, -1)), taken=((2, 35, 30, 250, 17), (6, 36, -1, -1, -1)),
                                      kept=11)
        raw = wire.encode_cdr(message)
        assert deserialize_message(raw, Float64MultiArray) == wire.encode(message)
        decoded = wire.decode_cdr(serialize_message(wire.encode(message)), [size, size])
        assert decoded.vector.tolist() == message.vector.tolist()
        assert (decoded.sender, decoded.step, decoded.layer, decoded.goal, decoded.proposal) == (3, 41, 1, 7, -1)
        assert decoded.listed == (0, 5, 12) and decoded.sender_degree == 3
        assert decoded.swap_fields[3:] == (((4, 30), (9, -1)), ((2, 35, 30, 250, 17), (6, 36, -1, -1, -1)), 11)
    bad_news = wire.encode(message)
    bad_news.data[wire.FIXED_SIZE + 1] = 2.5  # an orphan's step that is no integer
    with pytest.raises(wire.FeatureRejected, match="news of orphans"):
        wire.decode(bad_news, [size, size])
    with pytest.raises(wire.FeatureRejected, match="not a Float64MultiArray"):
        wire.decode_cdr(b"\x00\x01\x00\x00\x01", [18])
    for text in ("", "a", '{"robot": 3}'):
        assert deserialize_message(cdr.string_to_cdr(text), String).data == text


def test_the_fast_decode_reads_what_the_field_by_field_checks_read_and_rejects_what_they_reject():
    from gpg_msgs_py import features as wire

    rng = np.random.default_rng(2)
    message = wire.FeatureMessage(3, 41, 0, 2, (0, 5, 12), rng.normal(size=50), goal=7, proposal=5,
                                  orphans=((4, 30),), taken=((2, 35, 30, 250, 17),), kept=-1)
    good = wire._values(message)
    sizes, senders = [50, 50, 0, None], range(20)
    def read(decode, values):  # a decode, then the receiver's checks (sender known, at most 2 steps ahead of 40)
        return wire.check_receiver(decode(values, sizes), senders, 40, 2)

    fast, checked = read(wire._validated, good), read(wire._checked, good)
    fields = lambda m: (m.sender, m.step, m.layer, m.hop, m.swap_fields, m.vector.tolist())  # noqa: E731
    assert fields(fast) == fields(checked) == fields(message)
    corruptions = {"vector NaN": (-1, np.nan), "listed 2.5": (wire.HEADER_SIZE + 1, 2.5),
                   "listed -1": (wire.HEADER_SIZE, -1.0), "version": (0, 7.0), "goal -2": (6, -2.0),
                   "sender 99": (1, 99.0), "step far ahead": (2, 80.0), "hop 0": (4, 0.0), "layer 5": (3, 5.0),
                   "degree past the end": (5, 90.0), "news 2.5": (wire.FIXED_SIZE + 1, 2.5)}
    for name, (index, value) in corruptions.items():
        bad = good.copy()
        bad[index] = value
        with pytest.raises(wire.FeatureRejected) as checked:
            read(wire._checked, bad)
        with pytest.raises(wire.FeatureRejected) as fast:
            read(wire._validated, bad)
        assert str(fast.value) == str(checked.value), name
    with pytest.raises(wire.FeatureRejected, match="has 49 values, expected 50"):
        read(wire._validated, good[:-1])


def test_command_templates_render_what_rclpy_would_serialize():
    from geometry_msgs.msg import Twist, TwistStamped

    plain = deserialize_message(state.command_template(False).render(vx=0.5, vy=-0.25, wz=0.0), Twist)
    assert (plain.linear.x, plain.linear.y, plain.linear.z, plain.angular.z) == (0.5, -0.25, 0.0, 0.0)
    stamped = deserialize_message(state.command_template(True, "robot_2/base_link").render(
        vx=0.1, vy=0.0, wz=-1.5, sec=3, nanosec=200_000_000), TwistStamped)
    assert (stamped.header.stamp.sec, stamped.header.stamp.nanosec) == (3, 200_000_000)
    assert stamped.header.frame_id == "robot_2/base_link"
    assert (stamped.twist.linear.x, stamped.twist.angular.z) == (0.1, -1.5)
