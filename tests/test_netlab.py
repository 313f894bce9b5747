"""The network laboratory: hosts in namespaces carry DDS over UDP, links go down, the kernel drops packets.

Skipped, with the reason, where namespaces cannot be made (not root, no `ip`) or,
for loss, where nftables is missing. Every lab is removed on the way out, also
when an assertion fails (NetworkLab is a context manager).
"""
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpg_ros.netlab import NetworkLab, lab_problem

ROOT = Path(__file__).resolve().parents[1]

needs_lab = pytest.mark.skipif(lab_problem() is not None, reason=str(lab_problem()))
needs_nft = pytest.mark.skipif(lab_problem(need_nft=True) is not None, reason=str(lab_problem(need_nft=True)))


def namespaces() -> set[str]:
    return set(subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split())


@needs_lab
def test_two_hosts_deliver_features_over_udp_and_stop_while_the_link_is_down():
    pytest.importorskip("rclpy")
    with NetworkLab(2) as lab:
        env = lab.environment()
        receiver = subprocess.Popen(lab.command(2, [sys.executable, "-m", "gpg_ros.netcheck", "receive",
                                                    "--seconds", "11"]), env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                    text=True)
        sender = subprocess.Popen(lab.command(1, [sys.executable, "-m", "gpg_ros.netcheck", "send", "--seconds", "10"]),
                                  env=env, cwd=ROOT)
        started = time.time()
        time.sleep(4.0)
        cut = time.time()
        lab.set_link(1, up=False)
        time.sleep(3.0)
        healed = time.time()
        lab.set_link(1, up=True)
        output, _ = receiver.communicate(timeout=30)
        sender.wait(timeout=30)
        created = set(lab.created)
    assert not created & namespaces()  # removed
    lines = [json.loads(line) for line in output.splitlines()]
    arrivals = [line["t"] for line in lines if "t" in line]
    before = [t for t in arrivals if started < t < cut]
    during = [t for t in arrivals if cut + 0.2 < t < healed]
    after = [t for t in arrivals if t > healed + 2.0]
    assert len(before) > 20, f"features did not cross from host 1 to host 2: {len(arrivals)} arrived"
    assert during == [], f"{len(during)} messages crossed a link that was down"
    assert len(after) > 10, "delivery did not resume once the link was up again"


@needs_nft
def test_loss_drops_udp_packets_at_the_rate_asked():
    receive = ("import socket\ns = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\ns.bind(('0.0.0.0', 40000))\n"
               "s.settimeout(2.0)\nn = 0\ntry:\n    while True:\n        s.recv(100)\n        n += 1\n"
               "except OSError:\n    print(n)\n")
    sent = 4000
    with NetworkLab(2) as lab:
        lab.set_loss(2, 0.3)
        receiver = subprocess.Popen(lab.command(2, [sys.executable, "-c", receive]), stdout=subprocess.PIPE, text=True)
        time.sleep(0.5)
        send = (f"import socket, time\ns = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
                f"for i in range({sent}):\n    s.sendto(b'x' * 64, ('{lab.address(2)}', 40000))\n"
                f"    time.sleep(0.0002)\n")
        subprocess.run(lab.command(1, [sys.executable, "-c", send]), check=True, timeout=60)
        received = int(receiver.communicate(timeout=30)[0])
        seen, dropped = lab.udp_counters(2)
    assert seen == sent and dropped + received == sent
    assert abs(dropped / sent - 0.3) < 0.03, f"dropped {dropped} of {sent}"


@needs_lab
def test_a_lab_is_removed_when_the_code_inside_it_fails():
    with pytest.raises(RuntimeError):
        with NetworkLab(1) as lab:
            names = set(lab.created)
            assert names <= namespaces()
            raise RuntimeError("a failing test")
    assert not names & namespaces()
