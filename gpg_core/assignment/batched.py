"""The assignment of every robot of B scenes at once, with every round's time counted (gpg-eval, training).

A control step k of dt sees the goals the robots hold then (`held`: the plan's,
or the provisional goal before a robot's first plan), acts, and then the
protocol runs its rounds at times k dt + r round_time_s, r = 0 .. R - 1
(R = dt / round_time_s), on the poses of step k, before step k + 1 sees the
result. So a goal list that comes into force at step k is acted on with
provisional goals at that step, and each round costs simulated time, as it
costs wall time in real time. A message of round r is heard at round r + 1 by
the robots that follow its sender (its links and the robots its links name);
`delivery` may lose some and `active` stop robots (gpg_core.faults).
"""
from __future__ import annotations

import numpy as np

from gpg_core.assignment.plan import PlanCache, plan_quiet_rows, provisional_goals
from gpg_core.assignment.protocol import Messages, ProtocolState, goal_list_id, protocol_round
from gpg_core.assignment.links import links_of
from gpg_core.assignment.spares import held_goals


class Assignment:
    """The protocol's state for robots [B, N] and the plan cache they share.

    Args:
        config: the policy's ControllerConfig (its `assignment` ProtocolSpec, dt, radii).
        batch, num_robots: B scenes of N robots.
    """

    def __init__(self, config, batch: int, num_robots: int):
        self.config, self.spec = config, config.assignment
        self.batch, self.num_robots = batch, num_robots
        self.rounds_per_step = self.spec.rounds_per_step(config.dynamics.dt)
        ids = np.broadcast_to(np.arange(num_robots), (batch, num_robots))
        self.state = ProtocolState.empty(ids, num_robots)
        self.outbox = Messages.none(batch, num_robots, self.spec)
        self.cache = PlanCache()
        self.provisional_cache = PlanCache()
        self.round_index = 0  # rounds run so far; round r happens at r round_time_s
        self.steps = 0
        self._epochs: np.ndarray | None = None  # the goal list id each scene's robots are in
        self.last_held: np.ndarray | None = None  # [B, N] what `held` gave last
        self._targets: np.ndarray | None = None  # [B, N, 2] the positions of those goals (nan: none), m

    def restart(self) -> None:
        """A new goal list from the next step on: every robot joins it at its next round."""
        self._epochs = None

    def held(self, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """[B, N] the goal each robot holds at this step (-1: none): its plan's, else its provisional goal.
        positions [B, N, 2], goals [B, M, 2], m."""
        self._join(goals)
        state = self.state
        heading = state.heading_provisional
        provisional = provisional_goals(state, positions, goals, self.config.observation.sense_radius, heading,
                                        self.provisional_cache)
        self.last_held = held_goals(np.where(heading, provisional, state.plan_goal), goals.shape[1])
        self._targets = np.where((self.last_held >= 0)[..., None],
                                 np.take_along_axis(goals, np.maximum(self.last_held, 0)[..., None], 1), np.nan)
        return self.last_held

    def _join(self, goals: np.ndarray) -> None:
        if self._epochs is None:
            self._epochs = np.array([goal_list_id(g) for g in goals], dtype=np.int64)
            self.state.begin_epoch(self._epochs)

    def links(self, positions: np.ndarray) -> np.ndarray:
        """[B, N, k + GOAL_LINKS] every robot's links at positions [B, N, 2] (m), with the goals held as targets."""
        return links_of(positions, self.state.ids, self.spec.links, self.config.comm_radius, self._targets)

    def follows(self, positions: np.ndarray, links: np.ndarray | None = None) -> np.ndarray:
        """[B, N, N] whether robot q receives robot n's messages now: n among q's links, or q among those n's
        last message named."""
        links = self.links(positions) if links is None else links
        follows = np.zeros((self.batch, self.num_robots, self.num_robots), dtype=bool)
        b, q, s = np.nonzero(links >= 0)
        follows[b, q, links[b, q, s]] = True
        b, n, s = np.nonzero(self.outbox.listed >= 0)
        follows[b, self.outbox.listed[b, n, s], n] = True
        return follows

    def rounds(self, positions: np.ndarray, goals: np.ndarray, delivery=None, active: np.ndarray | None = None) -> None:
        """The rounds of this control step (see module docstring) on positions [B, N, 2] and goals [B, M, 2] (m).
        delivery(follows [B, N, N]) -> delivered [B, N, N] drops messages (default: none lost); active [B, N]:
        the robots that take part (default all)."""
        self._join(goals)
        links = self.links(positions)  # the positions and the goals held stay for the step's rounds
        for _ in range(self.rounds_per_step):
            now = self.round_index * self.spec.round_time_s
            follows = self.follows(positions, links)
            delivered = follows if delivery is None else delivery(follows)
            self.outbox = protocol_round(self.spec, self.state, self.outbox, delivered, positions, now,
                                         self.config.comm_radius, active, self._targets, goals,
                                         self.config.dynamics.v_max, links)
            plan_quiet_rows(self.spec, self.state, goals, self.cache, active)
            self.round_index += 1
        self.steps += 1

    def report(self) -> dict:
        """What the protocol did: rounds run, plans solved, rows planned, whether they all hold one table."""
        state = self.state
        return {"assignment_rounds": int(self.round_index), "plans_solved": int(self.cache.solved),
                "robots_planned": int(state.planned.sum()),
                "tables": int(len(np.unique(np.stack([np.repeat(np.arange(self.batch), self.num_robots),
                                                      state.digest.ravel()], -1), axis=0)))}


class NoAssignment:
    """Goal selection without an assignment (the paper's nearest goals)."""

    last_held = None

    def restart(self) -> None:
        pass

    def held(self, positions: np.ndarray, goals: np.ndarray) -> None:
        return None

    def rounds(self, positions: np.ndarray, goals: np.ndarray, delivery=None, active=None) -> None:
        pass

    def report(self) -> dict:
        return {}


def make_assignment(config, batch: int, num_robots: int) -> Assignment | NoAssignment:
    """The batched assignment of a policy's goal selection."""
    if config.observation.goal_selection == "assigned":
        return Assignment(config, batch, num_robots)
    return NoAssignment()
