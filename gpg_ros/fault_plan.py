"""What goes wrong in a gpg-swarm run, and when: the laboratory's fault flags, parsed and checked.

    --kill I:T           robot I's agent process SIGKILLed at T s
    --join I:T           robot I's agent started only at T s (the robot stands at its start)
    --partition H:T0:T1  host H cut off from the bridge from T0 to T1 s (needs --hosts)
    --estop T0:T1        /swarm/estop true from T0 to T1 s
    --delay D[:J]        every message an agent receives seen D +- J s late
    --loss P             each UDP packet into each agent host dropped with probability P (needs --hosts)
    --bandwidth MBIT     each agent host's link capped (needs --hosts)

Times are simulated seconds. `FaultPlan.events()` is the schedule the launcher
plays against the simulator's `/clock`. Every mistake is a `FaultPlanError`
with one sentence naming the flag.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


class FaultPlanError(ValueError):
    """A fault flag that cannot be carried out; str() names it and says why."""


@dataclass(frozen=True)
class Event:
    """One scheduled action: kind in ('kill', 'join', 'cut', 'heal', 'estop', 'release'), at t s."""

    t: float
    kind: str
    target: int = -1  # robot id (kill, join) or host (cut, heal)


@dataclass
class FaultPlan:
    num_robots: int
    hosts: int = 0
    kills: dict[int, float] = field(default_factory=dict)  # robot -> t
    joins: dict[int, float] = field(default_factory=dict)  # robot -> t
    partitions: list[tuple[int, float, float]] = field(default_factory=list)  # (host, t0, t1)
    estops: list[tuple[float, float]] = field(default_factory=list)
    delay: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    bandwidth_mbit: float | None = None

    @property
    def own_process(self) -> set[int]:
        """Robots whose agent must run in a process of its own (killed or joining)."""
        return set(self.kills) | set(self.joins)

    def network_faults(self) -> str | None:
        """The link faults of the plan in words ('loss 0.1, delay 0.03 s, 3 Mbit/s'), None without any."""
        parts = [f"loss {self.loss:g}" if self.loss else "", f"delay {self.delay:g} s" if self.delay else "",
                 f"{self.bandwidth_mbit:g} Mbit/s" if self.bandwidth_mbit else ""]
        return ", ".join(part for part in parts if part) or None

    def events(self) -> list[Event]:
        """Every scheduled action, in time order."""
        events = [Event(t, "kill", robot) for robot, t in self.kills.items()]
        events += [Event(t, "join", robot) for robot, t in self.joins.items()]
        for host, t0, t1 in self.partitions:
            events += [Event(t0, "cut", host), Event(t1, "heal", host)]
        for t0, t1 in self.estops:
            events += [Event(t0, "estop"), Event(t1, "release")]
        return sorted(events, key=lambda e: (e.t, e.kind))


def _number(flag: str, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultPlanError(f"{flag} {text!r}: {what} must be a number") from None
    if not math.isfinite(value) or value < 0:
        raise FaultPlanError(f"{flag} {text!r}: {what} must be a finite number >= 0")
    return value


def _robot(flag: str, text: str, num_robots: int) -> int:
    if not text.isdigit() or int(text) >= num_robots:
        raise FaultPlanError(f"{flag}: {text!r} is not a robot id of this scenario (0..{num_robots - 1})")
    return int(text)


def _pair(flag: str, item: str) -> tuple[str, str]:
    parts = item.split(":")
    if len(parts) != 2:
        raise FaultPlanError(f"{flag} {item!r}: expected two fields separated by ':'")
    return parts[0], parts[1]


def fault_plan(num_robots: int, hosts: int = 0, kill=(), join=(), partition=(), estop=(), delay: str | None = None,
               loss: float = 0.0, bandwidth: float | None = None, lockstep: bool = False) -> FaultPlan:
    """The checked plan of a run with `num_robots` robots on `hosts` agent hosts (0: no laboratory)."""
    plan = FaultPlan(num_robots, hosts)
    faults = bool(kill or join or partition or estop or delay or loss or bandwidth)
    if lockstep and faults:
        raise FaultPlanError("faults (--kill, --join, --partition, --estop, --delay, --loss, --bandwidth) are for "
                             "asynchronous runs: lockstep would wait for the robots they stop; drop --lockstep")
    for item in kill:
        robot, t = _pair("--kill", item)
        plan.kills[_robot("--kill", robot, num_robots)] = _number("--kill", t, "the time")
    for item in join:
        robot, t = _pair("--join", item)
        plan.joins[_robot("--join", robot, num_robots)] = _number("--join", t, "the time")
    both = set(plan.kills) & set(plan.joins)
    for robot in both:
        if plan.kills[robot] <= plan.joins[robot]:
            raise FaultPlanError(f"robot {robot} is killed at {plan.kills[robot]:g} s, before it joins at "
                                 f"{plan.joins[robot]:g} s")
    if len(plan.joins) == num_robots:
        raise FaultPlanError("--join: every robot would join late; the run needs at least one agent at the start")
    for item in partition:
        parts = item.split(":")
        if len(parts) != 3:
            raise FaultPlanError(f"--partition {item!r}: expected HOST:T0:T1")
        if not hosts:
            raise FaultPlanError("--partition needs --hosts H: a partition cuts a host's network link")
        if not parts[0].isdigit() or not 1 <= int(parts[0]) <= hosts:
            raise FaultPlanError(f"--partition {item!r}: host must be one of the agent hosts 1..{hosts}")
        t0, t1 = _number("--partition", parts[1], "T0"), _number("--partition", parts[2], "T1")
        if t1 <= t0:
            raise FaultPlanError(f"--partition {item!r}: T1 must be later than T0")
        plan.partitions.append((int(parts[0]), t0, t1))
    for item in estop:
        first, second = _pair("--estop", item)
        t0, t1 = _number("--estop", first, "T0"), _number("--estop", second, "T1")
        if t1 <= t0:
            raise FaultPlanError(f"--estop {item!r}: T1 must be later than T0")
        plan.estops.append((t0, t1))
    if delay:
        first, _, second = delay.partition(":")
        plan.delay = _number("--delay", first, "D")
        plan.jitter = _number("--delay", second, "J") if second else 0.0
        if plan.jitter > plan.delay:
            raise FaultPlanError(f"--delay {delay!r}: the jitter J must not exceed the delay D")
    if loss:
        if not hosts:
            raise FaultPlanError("--loss needs --hosts H: packets are dropped by each host's kernel")
        if not 0.0 <= loss < 1.0:
            raise FaultPlanError(f"--loss {loss}: expected a probability 0 <= P < 1")
        plan.loss = float(loss)
    if bandwidth is not None:
        if not hosts:
            raise FaultPlanError("--bandwidth needs --hosts H: it caps each host's link")
        if not bandwidth > 0:
            raise FaultPlanError(f"--bandwidth {bandwidth}: expected a positive number of Mbit/s")
        plan.bandwidth_mbit = float(bandwidth)
    return plan


def host_of_robot(robot: int, num_robots: int, hosts: int) -> int:
    """The agent host (1..hosts) of `robot`: contiguous blocks of ids, as even as they divide."""
    return 1 + (robot * hosts) // num_robots if hosts else 0
