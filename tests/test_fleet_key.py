"""The fleet key: loading it, the authenticator robot messages carry, refusals by cause, replays."""
import os

import numpy as np
import pytest

pytest.importorskip("rclpy")
from gpg_core.assignment.robot import AssignmentMessage  # noqa: E402
from gpg_core.assignment.protocol import ProtocolSpec  # noqa: E402
from gpg_msgs_py import assignment as assignment_wire  # noqa: E402
from gpg_msgs_py import features as wire  # noqa: E402
from gpg_msgs_py.fleet_key import FleetKey, FleetKeyError, Refused, ReplayWindow  # noqa: E402

SECRET = b"0123456789abcdef0123456789abcdef"


def key_file(tmp_path, secret=SECRET, mode=0o600, name="fleet.key"):
    path = tmp_path / name
    path.write_bytes(secret)
    os.chmod(path, mode)
    return path


def test_a_key_file_is_read_only_when_its_owner_alone_can_read_it(tmp_path):
    key = FleetKey.load(key_file(tmp_path))
    assert key.key_id == FleetKey(SECRET).key_id and len(key.key_id) == 8
    with pytest.raises(FleetKeyError, match=r"readable by others than its owner \(mode 644\); chmod 600"):
        FleetKey.load(key_file(tmp_path, mode=0o644, name="open.key"))
    with pytest.raises(FleetKeyError, match="at least 16 bytes of secret, this one has 5"):
        FleetKey.load(key_file(tmp_path, secret=b"short", name="short.key"))
    with pytest.raises(FleetKeyError, match="cannot read the fleet key"):
        FleetKey.load(tmp_path / "missing.key")


FEATURE = wire.FeatureMessage(3, 7, 0, 1, np.linspace(-1, 1, 18))


def test_a_signed_feature_message_decodes_with_the_key_and_every_other_is_refused_by_cause():
    key, other = FleetKey(SECRET), FleetKey(b"another fleet's secret, 32 bytes")
    signed = wire.encode_cdr(FEATURE, key)
    assert wire.decode_cdr_once(signed, [18, 32], key).step == 7
    assert wire.decode_cdr_once(signed, [18, 32]).step == 7  # an open fleet reads it as before
    altered = signed[:-8] + np.float64(0.5).tobytes()  # the vector's last value changed: the tag no longer fits
    for data, cause in [(wire.encode_cdr(FEATURE), "unsigned"), (wire.encode_cdr(FEATURE, other), "other fleet"),
                        (altered, "forged")]:
        with pytest.raises(wire.FeatureRefused) as refused:
            wire.decode_cdr_once(data, [18, 32], key)
        assert refused.value.cause == cause and isinstance(refused.value, wire.FeatureRejected)


def test_a_forged_sender_or_step_breaks_the_tag():
    key = FleetKey(SECRET)
    signed = bytearray(wire.encode_cdr(FEATURE, key))
    values_at = len(signed) - 8 * (5 + 18)
    signed[values_at + 8:values_at + 16] = np.float64(4.0).tobytes()  # sender 3 -> 4
    with pytest.raises(wire.FeatureRefused) as refused:
        wire.decode_cdr_once(bytes(signed), [18, 32], key)
    assert refused.value.cause == "forged"


def test_signed_assignment_messages_and_silent_rounds():
    key = FleetKey(SECRET)
    message = AssignmentMessage(sender=2, epoch=12345, generation=(1 << 20) + 2, round=40, digest=987654321, known=3,
                                listed=(0, 1), entries=np.array([[0, 1.5, 0, 0.5, 1.0, 0, 4]], dtype=np.float64))
    spec = ProtocolSpec()
    assert assignment_wire.decode_cdr(assignment_wire.encode_cdr(message, key), spec, 12, key).round == 40
    assert assignment_wire.decode_cdr(assignment_wire.encode_silent_cdr(2, 41, key=key), spec, 12, key).message is None
    with pytest.raises(assignment_wire.AssignmentRefused) as refused:
        assignment_wire.decode_cdr(assignment_wire.encode_cdr(message), spec, 12, key)
    assert refused.value.cause == "unsigned"


def test_the_replay_window_takes_new_counters_and_copies_but_not_old_messages():
    window = ReplayWindow(repeat_s=0.5, behind=2)
    window.admit(1, (10, 0, 1), now=0.0)
    window.admit(1, (10, 0, 1), now=0.2)  # a copy (feature_repeats)
    window.admit(1, (9, 1, 1), now=0.3)  # reordered, one step behind
    window.admit(1, (11, 0, 1), now=0.4)
    with pytest.raises(Refused) as refused:
        window.admit(1, (5, 0, 1), now=0.5)  # a replay of an old step
    assert refused.value.cause == "replayed"
    with pytest.raises(Refused):
        window.admit(1, (11, 0, 1), now=2.0)  # the newest message, replayed long after: a dead robot kept alive
    window.admit(2, (3, 0, 1), now=2.0)  # senders apart
    rounds = ReplayWindow(repeat_s=0.5)
    rounds.admit(4, (100,), now=0.0)
    with pytest.raises(Refused):
        rounds.admit(4, (99,), now=0.1)


def test_signed_state_companions_carry_their_stamp_and_refuse_replays_and_other_keys():
    from builtin_interfaces.msg import Time

    from gpg_msgs_py import signed_state

    key, other = FleetKey(SECRET), FleetKey(b"another fleet's secret, 32 bytes")
    goals = np.array([[1.0, 2.0], [3.0, 4.0]])
    data = signed_state.encode(signed_state.GOALS_SIGNED, key, Time(sec=5, nanosec=500_000_000), goals)
    newer = signed_state.NewerStamps()
    stamp, points = signed_state.read_points(signed_state.GOALS_SIGNED, key, data, newer)
    assert stamp == 5.5 and np.array_equal(points, goals)
    older = signed_state.encode(signed_state.GOALS_SIGNED, key, Time(sec=4), goals)
    for message, cause in [(older, "replayed"), (signed_state.encode(signed_state.GOALS_SIGNED, other, Time(sec=6), goals),
                                                  "other fleet"),
                           (signed_state.encode(signed_state.POSES_SIGNED, key, Time(sec=6), goals), "forged")]:
        with pytest.raises(signed_state.StateRefused) as refused:  # poses signed as poses are not goals
            signed_state.read_points(signed_state.GOALS_SIGNED, key, message, newer)
        assert refused.value.cause == cause


def test_a_signed_obstacle_list_is_read_as_disks_and_a_bad_one_refused_by_cause():
    from builtin_interfaces.msg import Time

    from gpg_msgs_py import signed_state

    key = FleetKey(SECRET)
    disks = np.array([[1.0, 2.0, 0.5], [-3.0, 0.0, 1.0]])
    newer = signed_state.NewerStamps()
    stamp, read = signed_state.read_obstacles(key, signed_state.encode(signed_state.OBSTACLES_SIGNED, key,
                                                                          Time(sec=2), disks), newer)
    assert stamp == 2.0 and np.array_equal(read, disks)
    for values, cause in [(disks[:, :2], "malformed"), (disks * [1, 1, -1], "malformed"), (disks, "replayed")]:
        with pytest.raises(signed_state.StateRefused) as refused:  # rows of 2, a radius < 0, an older stamp
            signed_state.read_obstacles(key, signed_state.encode(signed_state.OBSTACLES_SIGNED, key, Time(sec=1),
                                                                 values), newer)
        assert refused.value.cause == cause
    goals_as_obstacles = signed_state.encode(signed_state.GOALS_SIGNED, key, Time(sec=3), disks)
    with pytest.raises(signed_state.StateRefused) as refused:
        signed_state.read_obstacles(key, goals_as_obstacles, newer)
    assert refused.value.cause == "forged"


def test_the_intruders_plan_is_read_in_one_line():
    from gpg_ros.intruder import parse_what

    assert parse_what("goals:4:24") == ("goals", 4.0, 24.0, 10.0)
    assert parse_what("features:4:24:5000") == ("features", 4.0, 24.0, 5000.0)
    for bad in ("goal:4:24", "estop:5:1", "features:x:3", "features:4:24:0", "features:4:24:5:6", "estop:4"):
        with pytest.raises(ValueError, match="expected WHAT:T0:T1"):
            parse_what(bad)
