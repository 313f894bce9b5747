"""The swap assignment of every robot of B scenes at once: the strategy gpg-eval and training step.

Each step, from every robot's goal: the swap candidates C(n) on the swap graph
N_s (its `swap_k` nearest within the communication radius), every robot's
proposal, and the swaps of mutual pairs (gpg_core.assignment.swaps). The new
goals apply from the next step, as they do for each robot of a ROS run, which
hears its candidates' proposals only at the end of the step. RobotSwapAssignment
(gpg_core.assignment.robot) is the same step for one robot from its messages.
"""
from __future__ import annotations

import numpy as np

from gpg_core.assignment.swaps import apply_swaps, held_goals, initial_goals, proposals, swap_candidates
from gpg_core.graph import GraphShift


class SwapAssignment:
    """held [B, N]: the goal each robot holds (-1: none, a spare; ids past the goal list's end mean none too).

    Args:
        config: the policy's ControllerConfig (swap graph k, communication radius, least gain).
        batch, num_robots: B scenes of N robots.
    """

    def __init__(self, config, batch: int, num_robots: int):
        self.config, self.batch, self.num_robots = config, batch, num_robots
        self.restart()

    def restart(self) -> None:
        """A new goal list: robot n holds goal n."""
        self.held = np.broadcast_to(initial_goals(np.arange(self.num_robots)), (self.batch, self.num_robots)).copy()

    def held_against(self, goal_count: int) -> np.ndarray:
        """[B, N] the goals held against a list of `goal_count` goals (robot n >= M: none), what the
        observation shows first."""
        self.held = held_goals(self.held, goal_count)
        return self.held

    def step(self, positions: np.ndarray, goals: np.ndarray, shift: GraphShift) -> None:
        """One swap step from positions [B, N, 2] and goals [B, G, 2] (m). `shift` is the filter's graph of
        this step (the swap graph too when swap_k is graph_k)."""
        held = self.held_against(goals.shape[1])
        config = self.config
        swap_graph = shift if config.swap_k == config.graph_k else config.swap_graph(positions)
        listed, listed_valid = swap_graph.index, swap_graph.weight > 0
        candidates = swap_candidates(positions, listed, listed_valid)
        self.held = apply_swaps(held, proposals(positions, goals, held, *candidates, listed, listed_valid,
                                                min_gain=config.swap_min_gain))


class NoAssignment:
    """Goal selection without an assignment (the paper's nearest goals)."""

    held = None

    def restart(self) -> None:
        pass

    def held_against(self, goal_count: int) -> None:
        return None

    def step(self, positions: np.ndarray, goals: np.ndarray, shift: GraphShift) -> None:
        pass


def make_assignment(config, batch: int, num_robots: int) -> SwapAssignment | NoAssignment:
    """The batched assignment strategy of a policy's goal selection."""
    if config.observation.goal_selection == "assigned":
        return SwapAssignment(config, batch, num_robots)
    return NoAssignment()
