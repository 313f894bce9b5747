"""The SROS2 policy of gpg_ros.sros2_policy: well-formed by the rules of the sros2 policy schema (0.2.0), and
covering every topic and service that real nodes of the fleet create (checked on live nodes over DDS)."""
import fnmatch
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from ros_peer import RosPeer, odometry, stop  # noqa: E402

from gpg_msgs_py import signed_state, state, topics  # noqa: E402
from gpg_msgs_py.fleet_key import FleetKey  # noqa: E402
from gpg_ros.sros2_policy import fleet_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SI = str(ROOT / "policies" / "single_integrator")
RULES = {"topics": ("publish", "subscribe"), "services": ("reply", "request")}


def policy_text(*args) -> str:
    result = subprocess.run([sys.executable, "-m", "gpg_ros.sros2_policy", *args], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.mark.parametrize("keyed", [False, True])
def test_the_policy_follows_the_sros2_schema_with_one_enclave_per_robot(keyed):
    root = ET.fromstring(policy_text("--robots", "3", *(["--fleet-key"] if keyed else [])))
    assert root.tag == "policy" and root.get("version") == "0.2.0"
    (enclaves,) = list(root)
    assert enclaves.tag == "enclaves"
    paths = [enclave.get("path") for enclave in enclaves]
    assert all(enclave.tag == "enclave" for enclave in enclaves) and len(set(paths)) == len(paths)
    assert {"/gpg/robot_0", "/gpg/robot_1", "/gpg/robot_2", "/gpg/sim_node", "/gpg/fleet_command"} <= set(paths)
    for enclave in enclaves:
        (profiles,) = list(enclave)
        assert profiles.tag == "profiles" and len(profiles) >= 1
        for profile in profiles:
            assert profile.tag == "profile" and profile.get("ns", "").startswith("/") and profile.get("node")
            for expressions in profile:
                assert expressions.tag in RULES, expressions.tag
                qualifiers = {k: v for k, v in expressions.attrib.items() if k in RULES[expressions.tag]}
                assert qualifiers and set(qualifiers.values()) <= {"ALLOW", "DENY"}, expressions.attrib
                assert len(expressions) >= 1 and all(e.tag == expressions.tag[:-1] and e.text for e in expressions)
    robot_1 = enclaves[1][0][0]
    published = [t.text for t in robot_1.find("topics[@publish='ALLOW']")]
    assert robot_1.get("ns") == "/robot_1" and "gpg/features" in published  # its own, relative to its namespace
    assert not any(name.startswith("/robot_") for name in published)  # never another robot's
    read = [t.text for t in robot_1.find("topics[@subscribe='ALLOW']")]
    assert (signed_state.GOALS_SIGNED in read) == keyed and (topics.GOALS in read) != keyed


def test_a_bad_robot_count_is_one_line():
    result = subprocess.run([sys.executable, "-m", "gpg_ros.sros2_policy", "--robots", "0"], capture_output=True,
                            text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 2 and result.stderr.strip() == "sros2_policy: error: --robots 0: expected 1 to 10000"


def allowed(profile: ET.Element, kind: str, rule: str, name: str) -> bool:
    """Whether the policy profile allows `rule` ('publish', 'subscribe', 'reply') on the fully qualified `name`
    (relative expressions resolved against the profile's namespace, `~x` against the node's own name)."""
    namespace, node = profile.get("ns").rstrip("/"), profile.get("node")
    for expressions in profile.findall(f"{kind}[@{rule}='ALLOW']"):
        for expression in (e.text for e in expressions):
            if expression.startswith("~"):
                expression = f"{namespace}/{node}/{expression[1:]}"
            elif not expression.startswith("/"):
                expression = f"{namespace}/{expression}"
            if fnmatch.fnmatchcase(name, expression):
                return True
    return False


def live_graph(peer: RosPeer, node: str, namespace: str, until, timeout: float = 30.0) -> dict[str, set[str]]:
    """The topics a live node publishes and subscribes to and the services it offers, once `until(graph)` holds
    (the peer spinning meanwhile)."""
    end = time.monotonic() + timeout
    graph = {}
    while time.monotonic() < end:
        peer.spin_for(0.2)
        try:
            graph = {"publish": {n for n, _ in peer.node.get_publisher_names_and_types_by_node(node, namespace)},
                     "subscribe": {n for n, _ in peer.node.get_subscriber_names_and_types_by_node(node, namespace)},
                     "reply": {n for n, _ in peer.node.get_service_names_and_types_by_node(node, namespace)}}
        except Exception:  # noqa: BLE001 -- rclpy raises NodeNameNonExistentError until discovery has the node
            continue
        if until(graph):
            return graph
    raise AssertionError(f"{namespace}/{node}: not seen as expected within {timeout} s: {graph}")


def assert_covered(policy: ET.ElementTree, enclave: str, graph: dict[str, set[str]]) -> None:
    (profile,) = policy.getroot().find(f"enclaves/enclave[@path='{enclave}']/profiles")
    for rule, names in graph.items():
        kind = "services" if rule == "reply" else "topics"
        missing = sorted(name for name in names if not allowed(profile, kind, rule, name))
        assert not missing, f"{enclave}: {rule} not allowed by the policy: {missing}"


@pytest.mark.parametrize("keyed", [False, True])
def test_every_topic_and_service_of_a_live_agent_and_bridge_is_in_its_policy(ros_domain, tmp_path, keyed):
    """A robot_agent following a neighbour, a goals publisher and a pose aggregator, open or keyed: each topic
    it publishes or reads and each service it offers is allowed by its enclave's profile."""
    key_path = tmp_path / "fleet.key"
    key_path.write_bytes(b"the fleet's own secret, 32 bytes")
    key_path.chmod(0o600)
    key = FleetKey.load(key_path)
    keyed_args = ["-p", f"fleet_key:={key_path}"] if keyed else []
    goals_file = tmp_path / "goals.json"
    goals_file.write_text("[[3.0, 0.0], [3.0, 1.0]]")
    commands = [[sys.executable, "-m", "gpg_ros.robot_agent", "--ros-args", "-r", "__ns:=/robot_0", "-p",
                 f"policy:={SI}", *keyed_args],
                [sys.executable, "-m", "gpg_ros.goals_publisher", "--ros-args", "-p", f"goals_file:={goals_file}",
                 *keyed_args],
                [sys.executable, "-m", "gpg_ros.pose_aggregator", "--ros-args", "-p", "robots:=2", *keyed_args]]
    processes = [subprocess.Popen(c, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                 for c in commands]
    peer = RosPeer(ros_domain, "policy_check")
    policy = fleet_policy(2, keyed)
    try:
        odom = peer.node.create_publisher(Odometry, "/robot_0/odom", topics.STATE)
        positions = np.array([[0.0, 0.0], [0.6, 0.0]])
        if keyed:
            poses = peer.node.create_publisher(Float64MultiArray, signed_state.POSES_SIGNED, topics.STATE)
        else:
            poses = peer.node.create_publisher(PoseArray, topics.SWARM_POSES, topics.STATE)

        def feed(graph) -> bool:  # the agent follows robot 1 once it has poses with robot 1 beside it
            stamp = peer.node.get_clock().now().to_msg()
            odom.publish(odometry(0.0, 0.0, stamp))
            poses.publish(signed_state.encode(signed_state.POSES_SIGNED, key, stamp, positions) if keyed
                          else state.encode_points(positions, stamp))
            return topics.features_topic(1) in graph["subscribe"]

        agent = live_graph(peer, "robot_agent", "/robot_0", feed)
        assert topics.features_topic(0) in agent["publish"] and "/robot_0/cmd_vel" in agent["publish"]
        assert_covered(policy, "/gpg/robot_0", agent)
        for node in ("goals_publisher", "pose_aggregator"):
            graph = live_graph(peer, node, "/", lambda g: bool(g["publish"]))
            assert_covered(policy, f"/gpg/{node}", graph)
    finally:
        outputs = [stop(process) for process in processes]
        peer.close()
    assert not any("Traceback" in output for output in outputs), outputs

