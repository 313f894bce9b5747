"""Faults for gpg-eval: robots that die and messages that are lost, played on per-robot controllers.

`gpg-eval --kill I:T --join I:T --loss P --seed S` runs every robot's own RobotController
(the code robot_agent runs) and passes each round's feature vectors between them as a
lockstep ROS run would, and runs the assignment protocol with the same faults as masks
on its inbox (gpg_core.assignment.batched, the code robot_agent runs for one robot):
each message from a sender to a receiver, feature or assignment, is lost independently
with probability P (seeded; K copies sent, lost when all are), and from T s of simulated
time on robot I neither acts nor sends: it stands where it is, an obstacle the others
sense, until its links mark it gone and the others plan without it. A joining robot
(--join I:T) stands at its start, silent, until T, then starts as a robot just switched
on: it joins the goal list, and the others plan with it once its entry reaches them.
Without faults this equals the batched rollout (tests check it), so the faults are the
only difference: a missing vector reweights the receiver's row of S, a missing
assignment message delays the flood, as over DDS.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpg_core.robot_controller import RobotController


class FaultError(ValueError):
    """A fault given on the command line that the scenario cannot have; str() is the reason."""


@dataclass(frozen=True)
class EvalFaults:
    """loss: probability that one copy of a feature message to one receiver is lost; copies: copies of each
    message sent (robot_agent's feature_repeats: 1 in lockstep, 2 in real time), the message lost only when
    every copy is; seed: of those draws; kills: {robot id: simulated s from which it stops}; joins: {robot id:
    simulated s at which it starts}."""

    loss: float = 0.0
    seed: int = 0
    copies: int = 1
    kills: dict = field(default_factory=dict)
    joins: dict = field(default_factory=dict)

    @property
    def any(self) -> bool:
        return self.loss > 0 or bool(self.kills) or bool(self.joins)

    def dead(self, t: float) -> set[int]:
        """Robots not acting at simulated time t (s): stopped by then, or not yet joined."""
        return ({robot for robot, at in self.kills.items() if t >= at - 1e-9}
                | {robot for robot, at in self.joins.items() if t < at - 1e-9})

    def check(self, num_robots: int) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise FaultError(f"--loss {self.loss}: expected a probability in [0, 1)")
        if self.copies < 1:
            raise FaultError(f"--copies {self.copies}: expected 1 or more copies of each message")
        for flag, robots in (("--kill", self.kills), ("--join", self.joins)):
            bad = [robot for robot in robots if not 0 <= robot < num_robots]
            if bad:
                raise FaultError(f"{flag} {bad[0]}: the scenario has robots 0..{num_robots - 1}")
        both = sorted(set(self.kills) & set(self.joins))
        if both:
            raise FaultError(f"--kill and --join of robot {both[0]}: a robot may either stop or join")


def parse_kill(text: str, flag: str = "--kill") -> tuple[int, float]:
    """'I:T' -> (robot I, T s), for --kill or --join (`flag`, named in the error)."""
    try:
        robot, at = text.split(":")
        robot, at = int(robot), float(at)
    except ValueError:
        raise FaultError(f"{flag} {text!r}: expected ROBOT:SECONDS, e.g. 3:4.5") from None
    if robot < 0 or not at >= 0:
        raise FaultError(f"{flag} {text!r}: expected a robot id >= 0 and a time >= 0 s")
    return robot, at


class PerRobotControl:
    """The robots of one scenario, each on its own RobotController, feature vectors passed with the faults:
    every round's within the step, or, for a delayed filter, each robot's one message of a step taken at the
    next (RobotController.take_messages); the assignment protocol on the same faults."""

    def __init__(self, policy, robot_radius: float, num_robots: int, faults: EvalFaults):
        self.robots = [RobotController(policy, n, robot_radius) for n in range(num_robots)]
        self.assignment = policy.config.make_assignment(1, num_robots)
        self.faults = faults
        self.random = np.random.default_rng(faults.seed)
        self.messages_lost = 0
        self._last_sent: dict[int, np.ndarray] = {}  # delayed filters: every live robot's message of the last step
        self._last_sent_step = -1

    def new_goals(self, step: int) -> None:
        """A new goal list in force from control step `step`."""
        self.assignment.restart()

    def goals_held(self, goal_count: int) -> np.ndarray | None:
        """[N] the goal each robot holds (-1: none), None without an assignment."""
        held = self.assignment.last_held
        return None if held is None else held[0]

    def report(self) -> dict:
        return self.assignment.report()

    def commands(self, positions: np.ndarray, velocities: np.ndarray, goals: np.ndarray, obstacles: np.ndarray,
                 step: int, dt: float, shield: bool) -> np.ndarray:
        """[N, 2] commands of one control step; positions, velocities [N, 2]; the stopped robots' zero."""
        dead = self.faults.dead(step * dt)
        alive = [n for n in range(len(self.robots)) if n not in dead]
        held = self.assignment.held(positions[None], goals[None])
        for n in alive:
            self.robots[n].begin_step(positions, velocities[n], goals, obstacles, -1 if held is None else held[0, n],
                                      stamp=step * dt, step=step)
        while any(self.robots[n].exchanging for n in alive):
            exchanging = [n for n in alive if self.robots[n].exchanging]
            sent = {n: self.robots[n].outgoing() for n in exchanging}
            for n in exchanging:
                heard = {j: sent[j] for j in self.robots[n].neighbours if j in sent and self._delivered()}
                self.robots[n].absorb(heard)
        if self.robots and self.robots[0].delayed:  # one message a step: each robot takes those of the step before
            last = self._last_sent if self._last_sent_step == step - 1 else {}
            for n in alive:
                self.robots[n].take_messages({j: last[j] for j in self.robots[n].neighbours
                                              if j in last and self._delivered()})
        commands = np.zeros_like(positions)
        for n in alive:
            commands[n] = self.robots[n].finish_step(safe=shield)
        if self.robots and self.robots[0].delayed:
            self._last_sent = {n: self.robots[n].outgoing() for n in alive}
            self._last_sent_step = step
        active = np.ones((1, len(self.robots)), dtype=bool)
        active[0, sorted(dead)] = False
        self.assignment.rounds(positions[None], goals[None], self._deliver, active)
        return commands

    def _delivered(self) -> bool:
        if self.faults.loss <= 0:
            return True
        lost = bool((self.random.random(self.faults.copies) < self.faults.loss).all())
        self.messages_lost += int(lost)
        return not lost

    def _deliver(self, follows: np.ndarray) -> np.ndarray:
        """The assignment messages of a round that arrive: each followed sender's independently lost."""
        if self.faults.loss <= 0:
            return follows
        b, q, n = np.nonzero(follows)
        lost = (self.random.random((len(b), self.faults.copies)) < self.faults.loss).all(-1)
        self.messages_lost += int(lost.sum())
        delivered = follows.copy()
        delivered[b[lost], q[lost], n[lost]] = False
        return delivered
