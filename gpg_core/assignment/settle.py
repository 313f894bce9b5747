"""Settling the assignment before the robots move: swap steps on the unmoved positions.

At the start of a goal list every robot holds a goal of the list's order (robot
n: goal n), which on a dense scene sends it across the field. Driving towards it
while the swaps sort the goals out cost most of the time on such scenes: the
robots went the wrong way first. So the first control step of a goal list
begins with W settle steps: swap steps exactly as during the run (the same
candidates, proposals and mutual swaps, gpg_core.assignment.swaps) on the
positions where the robots stand, before any of them acts. Each is two exchange
rounds of the assignment's fields alone, no filter vector (over ROS: rounds of
layer `settle_layer`, gpg_msgs_py.features); they take no simulated time, as
CAPT's own assignment takes none, and in a lockstep ROS run the simulator waits
for them as it waits for any round.

A goal moves at most one communication radius per swap, so handing goals across
the goal list takes about D / R swaps (D the diagonal of the goal list's
bounding box, R the communication radius). Every robot knows both, so all of
them settle for the same

    W = min(limit, ceil(ROUNDS_PER_HOP * D / R))

steps (ROUNDS_PER_HOP = 6: twice what static settling took, for lost messages).
Settled that way (the previous single-integrator weights, gpg-eval, N =
1000 robots): uniform 1.86 -> 1.06 x CAPT, clusters 1.59 -> 1.47, two lines
2.40 -> 1.00 (506 steps until no pair would swap; 200 steps gave 1.51, 400
1.04); 100 robots, the 40 dense scenes of seeds 0-2 and 40-44: median 1.24 ->
1.03 x CAPT, the worst 2.21 -> 1.97. The batched form stops at the first step in
which no pair swaps: the positions do not change, so every later step would
repeat it. A robot on its own cannot know that the swarm has settled, so it
takes all W steps.

The settle's messages also tell whether any robot heard of starts within the
goal list's bounding box (every robot knows the list and its own position; the
flag spreads by OR, one hop a round, over the swap candidates, 2 W rounds).
Robots that hear of no such robot face the goals from one side: there the
settle's pairwise swaps already match the shapes, within 1.0003-1.004 x CAPT's
summed squares on the 54 formations of scenarios/n100, n110x100, n100x120 and
n100_obstacles, where the auction (gpg_core.assignment.auction) had run out
of its 2000 rounds on every one: its prices must climb through the spread of
squared distances across the goal list, about 300 m^2 on F2-ring-100 at
0.05 m^2 a raise, which over ROS was 5 minutes of rounds before the first
step. So they take no part in it (auction.taking_part). The 20- and 50-robot
formations, where it had stopped, lose 0.12 % and 0.17 % of summed squares.

Robots in real time (robot_agent without lockstep) do not settle: they start
their first step at different moments and would wait for each other's settle
rounds; they swap as they go, as before.
"""
from __future__ import annotations

import math

import numpy as np

ROUNDS_PER_HOP = 6.0  # settle steps per communication radius of the goal list's diagonal. Static settling
# (positions fixed, the swaps of the run) stopped swapping after 1.5-3 times D / R: 100 robots, uniform 7.5 hops,
# <= 23 steps; 1000 robots, uniform 24 hops, 71 steps; two lines 333 hops, 506 steps. Lost messages slow it down:
# gpg-eval --loss 0.3 on scenarios/dense_n100 (the previous weights), 3 per hop left two lines at 1.51 / 1.30 /
# 1.76 x CAPT and uniform at 2.06 / 1.61 / 1.55, 6 per hop at 1.04 / 1.00 / 1.00 and 1.72 / 1.23 / 1.26. Without
# loss the batched form stops well before W anyway; a robot on its own takes all W (twice the rounds of 3)
SETTLE_LIMIT = 600  # the most settle steps, whatever the goal list (two lines of 1000 robots need 506)


def settle_steps(goals: np.ndarray, comm_radius: float, limit: int) -> int:
    """W, the settle steps at the start of goal list `goals` [M, 2] (m): ROUNDS_PER_HOP times the diagonal of its
    bounding box in communication radii (m), rounded up, at most `limit` (0: no settling)."""
    goals = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    if limit <= 0 or len(goals) < 2 or comm_radius <= 0:
        return 0
    diagonal = float(np.linalg.norm(goals.max(axis=0) - goals.min(axis=0)))
    return int(min(limit, math.ceil(ROUNDS_PER_HOP * diagonal / comm_radius - 1e-9)))

