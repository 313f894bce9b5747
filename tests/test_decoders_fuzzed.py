"""Every decoder that reads from the network or from disk, fed random and mutated input (hypothesis): it returns a
message that passed its checks or raises its documented rejection, never anything else, and allocates no more
than its input holds. Bounded: a fixed number of examples each, no deadline (the machine is shared)."""
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")
from gpg_core.assignment.protocol import ProtocolSpec  # noqa: E402
from gpg_core.assignment.robot import AssignmentMessage  # noqa: E402
from gpg_core.policy_folder import PolicyError, load_policy  # noqa: E402
from gpg_core.scenario import ScenarioError, scenario_from_mapping  # noqa: E402
from gpg_msgs_py import assignment as assignment_wire  # noqa: E402
from gpg_msgs_py import cdr, state  # noqa: E402
from gpg_msgs_py import features as wire  # noqa: E402
from gpg_msgs_py.fleet_key import FleetKey  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
VECTOR_SIZES = (18, 32)
SPEC = ProtocolSpec()
N = 12


def mutated(valid: bytes):
    """Strategy: `valid` with a few bytes overwritten, truncated or extended."""
    edits = st.lists(st.tuples(st.integers(0, max(0, len(valid) - 1)), st.integers(0, 255)), max_size=8)
    return st.tuples(edits, st.integers(0, len(valid) + 16), st.binary(max_size=16)).map(
        lambda t: _apply(valid, *t))


def _apply(valid: bytes, edits, cut: int, tail: bytes) -> bytes:
    data = bytearray(valid)
    for offset, value in edits:
        data[offset] = value
    return bytes(data[:cut]) + (tail if cut >= len(valid) else b"")


FEATURE = wire.encode_cdr(wire.FeatureMessage(3, 7, 0, 1, np.linspace(-1, 1, 18)))
ASSIGNMENT = assignment_wire.encode_cdr(AssignmentMessage(
    sender=2, epoch=12345, generation=(1 << 20) + 2, round=40, digest=987654321, known=3, listed=(0, 1),
    entries=np.array([[0, 1.5, 0, 0.5, 1.0, 0, 4], [1, 2.0, 1, -1.0, 3.0, 0, -1]], dtype=np.float64)))
POSES = bytes(__import__("rclpy.serialization", fromlist=["serialize_message"]).serialize_message(
    state.encode_points(np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]))))


def _odometry_bytes() -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    msg = Odometry()
    msg.child_frame_id = "robot_0/base_link"
    msg.pose.pose.position.x = 1.0
    return bytes(serialize_message(msg))


ODOMETRY = _odometry_bytes()


def test_the_valid_messages_decode():
    assert wire.decode_cdr_once(FEATURE, VECTOR_SIZES).sender == 3
    assert assignment_wire.decode_cdr(ASSIGNMENT, SPEC, N).sender == 2
    assert cdr.pose_array_from_cdr(POSES)[2].shape == (3, 2)
    assert cdr.odometry_from_cdr(ODOMETRY)[2][0] == 1.0


@FUZZ
@given(st.one_of(st.binary(max_size=600), mutated(FEATURE)))
def test_feature_messages_decode_or_are_rejected(data):
    try:
        message = wire.decode_cdr_once(data, VECTOR_SIZES)
    except wire.FeatureRejected:
        return
    assert message.vector.size == VECTOR_SIZES[message.layer] and np.isfinite(message.vector).all()


@FUZZ
@given(st.one_of(st.binary(max_size=600), mutated(ASSIGNMENT)))
def test_assignment_messages_decode_or_are_rejected(data):
    try:
        received = assignment_wire.decode_cdr(data, SPEC, N)
    except assignment_wire.AssignmentRejected:
        return
    assert 0 <= received.sender < N


KEY = FleetKey(b"the fleet's own secret, 32 bytes")
SIGNED_FEATURE = wire.encode_cdr(wire.FeatureMessage(3, 7, 0, 1, np.linspace(-1, 1, 18)), KEY)
SIGNED_ASSIGNMENT = assignment_wire.encode_cdr(assignment_wire.decode_cdr(ASSIGNMENT, SPEC, N).message, KEY)


@FUZZ
@given(st.one_of(mutated(SIGNED_FEATURE), mutated(SIGNED_ASSIGNMENT)))
def test_damaged_signed_robot_messages_are_refused_by_a_keyed_fleet(data):
    """A member's message with bytes changed (its label, authenticator, counters or values): a keyed fleet's
    decoders refuse it with a cause, or take it only when the authenticator still holds (the bytes changed
    were not covered by it, e.g. the layout's padding)."""
    try:
        message = wire.decode_cdr_once(data, VECTOR_SIZES, KEY)
    except wire.FeatureRejected:
        pass
    else:
        assert message.sender == 3 and message.vector.size == 18
    try:
        received = assignment_wire.decode_cdr(data, SPEC, N, KEY)
    except assignment_wire.AssignmentRejected:
        pass
    else:
        assert received.sender == 2


@FUZZ
@given(st.integers(0, 60), st.integers(0, 4), st.text(max_size=6))
def test_a_member_message_with_its_label_changed_is_refused_with_a_cause(at, length, text):
    """Any text put into a signed label (non-ASCII included: once a TypeError from hmac.compare_digest that
    stopped an agent host) is refused with one of fleet_key's causes, or taken when its key id and tag are
    unchanged."""
    from gpg_msgs_py.fleet_key import Refused

    label, values = cdr.float64_multi_array_parts(SIGNED_FEATURE)
    changed = label[:at] + text + label[at + length:]
    for kind in (wire.KIND, b"goals"):
        try:
            KEY.check(kind, changed, values)
        except Refused as refused:
            assert refused.cause in ("unsigned", "other fleet", "forged")
        else:  # the text before the separator is the message's name, not covered by the authenticator
            assert changed.partition("#")[2] == label.partition("#")[2] and kind == wire.KIND
    data = cdr.float64_multi_array_to_cdr(values, changed, wire.HEADER_SIZE)
    try:
        wire.decode_cdr_once(data, VECTOR_SIZES, KEY)
    except wire.FeatureRejected:
        assert changed != label


@FUZZ
@given(st.one_of(st.binary(max_size=600), mutated(POSES), mutated(ODOMETRY)))
def test_poses_and_odometry_decode_or_are_rejected(data):
    for decode in (cdr.pose_array_from_cdr, cdr.odometry_from_cdr, cdr.float64_multi_array_from_cdr):
        try:
            result = decode(data)
        except cdr.CdrError:
            continue
        values = result[2] if isinstance(result, tuple) else result
        assert np.asarray(values).size * 8 <= len(data)  # nothing made up beyond the bytes there are


@FUZZ
@given(st.binary(max_size=400))
def test_signed_state_companions_decode_or_are_refused(data):
    from gpg_msgs_py import signed_state
    from gpg_msgs_py.fleet_key import FleetKey

    key = FleetKey(b"the fleet's own secret, 32 bytes")
    try:
        signed_state.read_points(signed_state.POSES_SIGNED, key, data, signed_state.NewerStamps())
    except signed_state.StateRefused as refused:
        assert refused.cause in ("malformed", "unsigned", "other fleet", "forged", "replayed")


@FUZZ
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=13))
def test_signed_obstacle_lists_are_disks_or_refused_as_malformed(values):
    """Whatever a key holder signs, the agent takes only whole rows of finite (x, y, r > 0)."""
    from builtin_interfaces.msg import Time

    from gpg_msgs_py import signed_state
    from gpg_msgs_py.fleet_key import FleetKey

    key = FleetKey(b"the fleet's own secret, 32 bytes")
    data = signed_state.encode(signed_state.OBSTACLES_SIGNED, key, Time(sec=1), values)
    try:
        _, disks = signed_state.read_obstacles(key, data, signed_state.NewerStamps())
    except signed_state.StateRefused as refused:
        assert refused.cause == "malformed"
    else:
        assert disks.shape == (len(values) // 3, 3) and np.isfinite(disks).all() and (disks[:, 2] > 0).all()


@FUZZ
@given(st.integers(0, 2**32 - 1))
def test_a_forged_count_never_allocates_beyond_the_message(count):
    """A PoseArray or Float64MultiArray claiming up to 2^32 elements in a short message is refused at once."""
    forged = bytearray(POSES)
    _, _, offset = cdr._header(bytes(forged))
    struct.pack_into("<I", forged, offset, count)
    try:
        points = cdr.pose_array_from_cdr(bytes(forged))[2]
    except cdr.CdrError:
        return
    assert len(points) <= len(forged) // (8 * cdr.POSE_DOUBLES)


@FUZZ
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3), max_size=5))
def test_goal_lists_decode_or_are_rejected(rows):
    msg = state.PoseArray()
    from geometry_msgs.msg import Pose

    for row in rows:
        pose = Pose()
        pose.position.x, pose.position.y = (list(row) + [0.0, 0.0])[:2]
        msg.poses.append(pose)
    try:
        points = state.decode_points(msg, "goal")
    except state.StateRejected:
        return
    assert points.shape == (len(rows), 2) and np.isfinite(points).all()


JSON_VALUES = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats() | st.text(max_size=8),
                           lambda children: st.lists(children, max_size=6) | st.dictionaries(st.text(max_size=12),
                                                                                             children, max_size=6),
                           max_leaves=40)
SCENARIO = json.loads((ROOT / "scenarios" / "n20" / "F2-chevron-20.json").read_text())


@FUZZ
@given(st.one_of(st.dictionaries(st.sampled_from(list(SCENARIO) + ["obstacles", "goal_changes", "x"]), JSON_VALUES,
                                 max_size=8),
                 st.tuples(st.sampled_from(list(SCENARIO) + ["obstacles", "goal_changes"]), JSON_VALUES).map(
                     lambda kv: {**SCENARIO, kv[0]: kv[1]})))
def test_scenario_mappings_load_or_are_refused_in_one_line(mapping):
    try:
        scenario = scenario_from_mapping(mapping, source="fuzzed.json")
    except ScenarioError as error:
        assert "\n" not in str(error)
        return
    assert scenario.num_robots > 0 and np.isfinite(scenario.starts).all()


POLICY = json.loads((ROOT / "policies" / "single_integrator" / "policy.json").read_text())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.tuples(st.sampled_from(sorted(POLICY)), JSON_VALUES))
def test_policy_files_load_or_are_refused_in_one_line(tmp_path_factory, change):
    folder = tmp_path_factory.mktemp("policy")
    key, value = change
    (folder / "policy.json").write_text(json.dumps({**POLICY, key: value}))
    (folder / "weights.npz").write_bytes((ROOT / "policies" / "single_integrator" / "weights.npz").read_bytes())
    try:
        load_policy(folder)
    except PolicyError as error:
        assert "\n" not in str(error)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(mutated((ROOT / "policies" / "single_integrator" / "weights.npz").read_bytes()[:4096]))
def test_damaged_weights_are_refused_in_one_line(tmp_path_factory, damaged):
    folder = tmp_path_factory.mktemp("policy")
    (folder / "policy.json").write_text(json.dumps(POLICY))
    (folder / "weights.npz").write_bytes(damaged)
    with pytest.raises(PolicyError) as error:
        load_policy(folder)
    assert "\n" not in str(error.value)
