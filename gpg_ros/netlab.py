"""A network laboratory on one machine: "hosts" in Linux network namespaces on one bridge.

    lab = NetworkLab(hosts=3)          # host 0 (base station) + hosts 1..3
    with lab:                          # created here, always removed on the way out
        lab.set_loss(2, 0.3)           # 30 % of the UDP packets into host 2 dropped by the kernel
        lab.set_bandwidth(1, 2.0)      # host 1's link capped at 2 Mbit/s each way
        lab.set_link(3, up=False)      # host 3 cut off (partition)
        subprocess.Popen(lab.command(1, ["python", "-m", ...]), env=lab.environment())

Layout: one namespace `<prefix>-sw` holds a Linux bridge `br0` and, per host k,
the bridge end `h<k>` of a veth pair whose other end is `eth0` in namespace
`<prefix>-h<k>` with address 10.<a>.<b>.<k + 1>/24. Nothing is connected to the
machine's own namespace, so no packet can leave the machine, and each run's
namespaces are its own (the prefix holds the launcher's pid and a random
token; namespaces left behind by a process that no longer exists are removed
by the next lab).

Faults are the kernel's, per host:
- loss: an nftables rule in the host's namespace, `meta l4proto udp numgen random
  mod 10000 < 10000 P drop` on the input hook, so each incoming UDP datagram
  (after reassembly: a fragmented DDS message is dropped whole) is lost with
  probability P; a counter before it counts every incoming datagram;
- bandwidth: a token bucket (tc `tbf`) on both ends of the host's veth pair,
  so the cap holds for what the host sends and for what it receives;
- partition: the bridge end of the host's veth pair set down (the host's
  `eth0` loses carrier; nothing crosses until it is set up again).
Latency cannot come from the kernel here (no `netem` module on these kernels):
robot_agent's `receive_delay` does it in the agent instead.

DDS in the lab: the environment() of every process started in it selects Fast
DDS's UDPv4 transport only (its shared-memory transport would carry traffic
between processes of different hosts without crossing the bridge) and subnet
discovery (multicast on the bridge), whatever the caller's environment says.
Needs root and iproute2's `ip` (and nftables' `nft` for loss); without them
`LabUnavailable` says so in one line.
"""
from __future__ import annotations

import ctypes
import os
import re
import secrets
import shutil
import subprocess
from pathlib import Path

NETNS_DIR = Path("/run/netns")
PREFIX = "gpglab"
CLONE_NEWNET = 0x40000000
_NAME = re.compile(rf"^{PREFIX}-(\d+)-[0-9a-f]+-(?:sw|h\d+)$")


class LabUnavailable(RuntimeError):
    """The laboratory cannot be built on this machine; str() says why, in one line."""


def lab_problem(need_nft: bool = False) -> str | None:
    """Why a laboratory cannot be built here (None: it can)."""
    if os.geteuid() != 0:
        return "the network laboratory (--hosts) needs root, to create network namespaces"
    if shutil.which("ip") is None:
        return "the network laboratory (--hosts) needs iproute2's ip (apt-get install iproute2)"
    if need_nft and shutil.which("nft") is None:
        return "--loss needs nftables' nft (apt-get install nftables, or `make lab-tools`)"
    return None


def _run(*command: str) -> str:
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise LabUnavailable(f"`{' '.join(command)}` failed: {result.stderr.strip() or result.stdout.strip()}")
    return result.stdout


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_namespaces() -> list[str]:
    """Delete laboratory namespaces whose creating process no longer exists; returns their names."""
    removed = []
    if not NETNS_DIR.is_dir():
        return removed
    for entry in NETNS_DIR.iterdir():
        match = _NAME.match(entry.name)
        if match and not _pid_alive(int(match.group(1))):
            subprocess.run(["ip", "netns", "delete", entry.name], capture_output=True)
            removed.append(entry.name)
    return removed


class NetworkLab:
    """Hosts 0..`hosts` in namespaces on one bridge (see the module docstring).

    Args:
        hosts: agent hosts; host 0, the base station (simulator, recorder, launcher), comes on top.
    """

    def __init__(self, hosts: int):
        if hosts < 1:
            raise ValueError(f"--hosts {hosts}: expected at least 1 host")
        if hosts > 200:
            raise ValueError(f"--hosts {hosts}: at most 200 hosts")
        self.hosts = hosts
        token = secrets.token_hex(3)
        self.prefix = f"{PREFIX}-{os.getpid()}-{token}"
        # One /24 per run, from the token (all inside this run's namespaces, never routed anywhere).
        self.subnet = f"10.{200 + int(token[:2], 16) % 50}.{int(token[2:4], 16)}"
        self.created: list[str] = []
        self.loss: dict[int, float] = {}

    # ----- names -----
    @property
    def switch(self) -> str:
        return f"{self.prefix}-sw"

    def namespace(self, host: int) -> str:
        self._check_host(host)
        return f"{self.prefix}-h{host}"

    def address(self, host: int) -> str:
        self._check_host(host)
        return f"{self.subnet}.{host + 1}"

    def _check_host(self, host: int) -> None:
        if not 0 <= host <= self.hosts:
            raise ValueError(f"host {host}: this laboratory has hosts 0..{self.hosts}")

    # ----- life cycle -----
    def __enter__(self) -> "NetworkLab":
        self.create()
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def create(self) -> None:
        """Build the namespaces, the bridge and the links (removed again on any failure)."""
        problem = lab_problem()
        if problem:
            raise LabUnavailable(problem)
        remove_stale_namespaces()
        try:
            self._add_namespace(self.switch)
            _run("ip", "-n", self.switch, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
            _run("ip", "-n", self.switch, "link", "set", "br0", "up")
            for host in range(self.hosts + 1):
                ns = self.namespace(host)
                self._add_namespace(ns)
                _run("ip", "-n", self.switch, "link", "add", f"h{host}", "type", "veth", "peer", "name", "eth0",
                     "netns", ns)
                _run("ip", "-n", self.switch, "link", "set", f"h{host}", "master", "br0", "up")
                _run("ip", "-n", ns, "link", "set", "lo", "up")
                _run("ip", "-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
                _run("ip", "-n", ns, "link", "set", "eth0", "up")
                _run("ip", "-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")  # DDS discovery multicast
        except BaseException:
            self.close()
            raise

    def _add_namespace(self, name: str) -> None:
        _run("ip", "netns", "add", name)
        self.created.append(name)

    def close(self) -> None:
        """Remove every namespace this lab created (links and rules go with them). Safe to call twice."""
        for name in reversed(self.created):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)
        self.created = []

    # ----- running things in a host -----
    def command(self, host: int, argv: list[str]) -> list[str]:
        """`argv` run inside host `host` (ip netns exec replaces itself by argv: signals reach it)."""
        return ["ip", "netns", "exec", self.namespace(host), *argv]

    @staticmethod
    def environment(base: dict | None = None) -> dict:
        """The environment of a DDS process in the lab: UDPv4 only, subnet discovery."""
        env = dict(os.environ if base is None else base)
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        env.pop("ROS_STATIC_PEERS", None)
        env.pop("ROS_LOCALHOST_ONLY", None)
        return env

    def enter(self, host: int) -> None:
        """Move this process into host `host`'s namespace (call before any DDS participant or thread)."""
        libc = ctypes.CDLL(None, use_errno=True)
        fd = os.open(NETNS_DIR / self.namespace(host), os.O_RDONLY)
        try:
            if libc.setns(fd, CLONE_NEWNET) != 0:
                raise LabUnavailable(f"cannot enter {self.namespace(host)}: {os.strerror(ctypes.get_errno())}")
        finally:
            os.close(fd)

    # ----- faults -----
    def set_loss(self, host: int, probability: float) -> None:
        """Drop each UDP datagram into `host` with `probability` (0 <= P < 1), at the kernel."""
        if not 0.0 <= probability < 1.0:
            raise ValueError(f"loss {probability}: expected 0 <= P < 1")
        problem = lab_problem(need_nft=True)
        if problem:
            raise LabUnavailable(problem)
        ns = self.namespace(host)
        subprocess.run(["ip", "netns", "exec", ns, "nft", "delete", "table", "inet", PREFIX], capture_output=True)
        threshold = int(round(probability * 10000))
        rules = (f"table inet {PREFIX} {{\n chain input {{\n  type filter hook input priority 0; policy accept;\n"
                 f"  meta l4proto udp counter\n"
                 f"  meta l4proto udp numgen random mod 10000 < {threshold} counter drop\n }}\n}}\n")
        result = subprocess.run(["ip", "netns", "exec", ns, "nft", "-f", "-"], input=rules, capture_output=True,
                                text=True)
        if result.returncode != 0:
            raise LabUnavailable(f"nft in {ns} failed: {result.stderr.strip()}")
        self.loss[host] = probability

    def udp_counters(self, host: int) -> tuple[int, int]:
        """(UDP datagrams that reached `host`'s input hook, of which dropped) since set_loss."""
        if host not in self.loss:
            return (0, 0)
        listing = _run("ip", "netns", "exec", self.namespace(host), "nft", "list", "table", "inet", PREFIX)
        counts = [int(n) for n in re.findall(r"counter packets (\d+)", listing)]
        return (counts[0], counts[1]) if len(counts) >= 2 else (0, 0)

    def set_bandwidth(self, host: int, mbit: float) -> None:
        """Cap `host`'s link at `mbit` Mbit/s in each direction (tc tbf on both veth ends)."""
        if not mbit > 0:
            raise ValueError(f"bandwidth {mbit}: expected a positive number of Mbit/s")
        rate_bytes = mbit * 1e6 / 8
        burst = max(16_000, int(rate_bytes / 50))  # 20 ms of traffic, at least a few full frames
        for ns, dev in ((self.namespace(host), "eth0"), (self.switch, f"h{host}")):
            _run("ip", "netns", "exec", ns, "tc", "qdisc", "replace", "dev", dev, "root", "tbf",
                 "rate", f"{int(mbit * 1e6)}bit", "burst", str(burst), "latency", "100ms")

    def set_link(self, host: int, up: bool) -> None:
        """Connect (up) or cut off (down) `host` from the bridge."""
        _run("ip", "-n", self.switch, "link", "set", f"h{host}", "up" if up else "down")
