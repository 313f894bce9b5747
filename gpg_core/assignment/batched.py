"""The swap assignment of every robot of B scenes at once: the strategy gpg-eval and training step.

Each step, from every robot's goal: the swap candidates C(n) on the swap graph
N_s (its `swap_k` nearest within the communication radius), every robot's
proposal, and the swaps of mutual pairs (gpg_core.assignment.swaps). The new
goals apply from the next step, as they do for each robot of a ROS run, which
hears its candidates' proposals only at the end of the step. RobotSwapAssignment
(gpg_core.assignment.robot) is the same step for one robot from its messages.
At the first step of a goal list the swap steps run on the unmoved positions
first until they settle (gpg_core.assignment.settle), then the robots holding
goals trade them in an auction (gpg_core.assignment.auction).

With a delayed filter (one message per robot per control step, gpg_core.delayed_filter)
the swap step's two rounds ride on two consecutive messages: a swap step begun at
control step t takes its proposals from the positions of t, and its swaps apply
from step t + 2, when the next begins (`steps_per_swap` 2).
"""
from __future__ import annotations

import numpy as np

from gpg_core.assignment.auction import candidate_lists, runs_auction, settle_auctions, taking_part
from gpg_core.assignment.custody import initial_custody, pooled_swaps
from gpg_core.assignment.settle import settle_steps
from gpg_core.assignment.swaps import (apply_swaps, held_goals, initial_goals, mutual_partners, proposals,
                                       swap_candidates)
from gpg_core.graph import GraphShift


class SwapAssignment:
    """held [B, N]: the goal each robot holds (-1: none, a spare; ids past the goal list's end mean none too);
    kept [B, N]: the free goal each robot keeps in custody (-1: none; gpg_core.assignment.custody).

    Args:
        config: the policy's ControllerConfig (swap graph k, communication radius, least gain).
        batch, num_robots: B scenes of N robots.
        steps_per_swap: control steps a swap step spans: 1 (its two rounds within the step) or 2 (one round a
            step: a delayed filter's one message per step).
    """

    def __init__(self, config, batch: int, num_robots: int, steps_per_swap: int = 1):
        if steps_per_swap not in (1, 2):
            raise ValueError(f"steps_per_swap {steps_per_swap}, expected 1 or 2")
        self.config, self.batch, self.num_robots, self.steps_per_swap = config, batch, num_robots, steps_per_swap
        self.restart()

    def restart(self) -> None:
        """A new goal list: robot n holds goal n, and the next step settles first."""
        self.held = np.broadcast_to(initial_goals(np.arange(self.num_robots)), (self.batch, self.num_robots)).copy()
        self.kept = None  # set against the goal list's length at the first step (held_against)
        self.settling = True
        self.settled_after = np.zeros(self.batch, dtype=np.int64)  # per scene: settle steps until no pair swapped
        self.auction_rounds = np.zeros(self.batch, dtype=np.int64)  # per scene: auction rounds until all stopped
        self._steps = 0  # control steps of this goal list so far
        self._pending: tuple[np.ndarray, np.ndarray] | None = None  # (held, kept) a swap step spanning two
        # control steps leaves, from the step after its second

    def settle(self, positions: np.ndarray, goals: np.ndarray) -> None:
        """At the first step of a goal list (else nothing): up to W swap steps (gpg_core.assignment.settle, W per
        scene from its goal list) on positions [B, N, 2] before anyone moves, until a step swaps no pair and
        hands on no custody; then the auction (gpg_core.assignment.auction.runs_auction)."""
        if not self.settling:
            return
        self.settling = False
        config = self.config
        limits = np.array([settle_steps(goals[b], config.comm_radius, config.settle_rounds)
                           for b in range(self.batch)])
        if not limits.any():
            return
        swap_graph = config.swap_graph(positions)  # the positions stay: one swap graph for every settle step
        for settle_step in range(int(limits.max())):
            before, kept_before = self.held_against(goals.shape[1]).copy(), self.kept.copy()
            self._swap_step(positions, goals, swap_graph)
            settling = (settle_step < limits)[:, None]
            self.held = np.where(settling, self.held, before)
            self.kept = np.where(settling, self.kept, kept_before)
            changed = (self.held != before).any(axis=1) | (self.kept != kept_before).any(axis=1)
            self.settled_after[changed] = settle_step + 1
            if not changed.any():
                break
        if runs_auction(config.auction_rounds, goals.shape[1]):
            self._auction(positions, goals, swap_graph, limits)

    def _auction(self, positions: np.ndarray, goals: np.ndarray, swap_graph: GraphShift, limits: np.ndarray) -> None:
        """The auction after the settle in every scene that settled (gpg_core.assignment.auction), between swap
        candidates, its quiet window the scene's settle steps W, among the robots taking part
        (auction.taking_part)."""
        candidates, valid = swap_candidates(positions, swap_graph.index, swap_graph.weight > 0)
        held = self.held_against(goals.shape[1])
        scenes = np.flatnonzero(limits > 0)
        neighbours = {b: candidate_lists(candidates[b], valid[b]) for b in scenes}
        taking = {b: taking_part(positions[b], goals[b], neighbours[b], limits[b]) for b in scenes}
        scenes = np.array([b for b in scenes if taking[b].any()], dtype=np.int64)  # the others keep their goals
        if not len(scenes):
            return
        held_after, kept_after, rounds = settle_auctions(positions[scenes], goals[scenes], held[scenes],
                                                         self.kept[scenes], [neighbours[b] for b in scenes],
                                                         self.config.comm_radius, limits[scenes],
                                                         self.config.auction_rounds,
                                                         np.stack([taking[b] for b in scenes]))
        self.held[scenes], self.kept[scenes], self.auction_rounds[scenes] = held_after, kept_after, rounds

    def held_against(self, goal_count: int) -> np.ndarray:
        """[B, N] the goals held against a list of `goal_count` goals (robot n >= M: none), what the
        observation shows first."""
        self.held = held_goals(self.held, goal_count)
        if self.kept is None:
            self.kept = np.broadcast_to(initial_custody(self.num_robots, goal_count), self.held.shape).copy()
        return self.held

    def step(self, positions: np.ndarray, goals: np.ndarray, shift: GraphShift) -> None:
        """One swap step from positions [B, N, 2] and goals [B, G, 2] (m). `shift` is the filter's graph of
        this step (the swap graph too when swap_k is graph_k)."""
        config = self.config
        first_of_two, self._steps = self._steps % self.steps_per_swap == 0, self._steps + 1
        if not first_of_two:  # the second step of a swap step: its swaps, heard now, apply from the next
            self.held, self.kept = self._pending
            return
        before = self.held_against(goals.shape[1]).copy(), self.kept.copy()
        self._swap_step(positions, goals, shift if config.swap_k == config.graph_k else config.swap_graph(positions))
        if self.steps_per_swap == 2:
            self._pending, (self.held, self.kept) = (self.held, self.kept), before

    def _swap_step(self, positions: np.ndarray, goals: np.ndarray, swap_graph: GraphShift) -> None:
        held = self.held_against(goals.shape[1])
        listed, listed_valid = swap_graph.index, swap_graph.weight > 0
        candidates = swap_candidates(positions, listed, listed_valid)
        min_gain = self.config.swap_min_gain
        proposal = proposals(positions, goals, held, *candidates, listed, listed_valid, min_gain=min_gain,
                             kept=self.kept)
        self.held = apply_swaps(held, proposal)
        if (self.kept >= 0).any():
            self.held, self.kept = pooled_swaps(positions, goals, held, self.kept, *mutual_partners(proposal),
                                                self.held, min_gain)


class NoAssignment:
    """Goal selection without an assignment (the paper's nearest goals)."""

    held = None

    def restart(self) -> None:
        pass

    def settle(self, positions: np.ndarray, goals: np.ndarray) -> None:
        pass

    def held_against(self, goal_count: int) -> None:
        return None

    def step(self, positions: np.ndarray, goals: np.ndarray, shift: GraphShift) -> None:
        pass


def make_assignment(config, batch: int, num_robots: int, steps_per_swap: int = 1) -> SwapAssignment | NoAssignment:
    """The batched assignment strategy of a policy's goal selection (steps_per_swap: see SwapAssignment)."""
    if config.observation.goal_selection == "assigned":
        return SwapAssignment(config, batch, num_robots, steps_per_swap)
    return NoAssignment()
