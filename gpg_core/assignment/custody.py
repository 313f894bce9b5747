"""Custody of free goals: how goals beyond the robots' count (M > N) enter the swaps.

With more goals than robots, robot n starts holding goal n and goals N..M-1 are
free. Free goals that no robot ever names never enter a swap, so a robot far
from its goal never learns of a free goal beside it (100 robots / 120 goals,
uniform: 1.55 x the rectangular CAPT). So every free goal has a *custodian*,
a robot that carries it besides the goal it holds: robot n keeps goal N + n
(one custody per robot; with M > 2N, goals 2N.. have none and stay free for
good, `unkept_goals_note`: K slots per robot, every free goal kept, were tried
and did worse where robots are sparse, 10 robots for 50 goals 4.25 x against
2.70 x, since a robot hears only the goals its few candidates hold and keep).
Its messages name it, and a pair of swap candidates a, b weighs the
*pool* of their goals, held and kept, P = {g_a, g_b, f_a, f_b}:

- **held**: the pair's best choice of two distinct goals of P for a and b, by
  the summed squared distance |x_a - h_a|^2 + |x_b - h_b|^2 (m^2), taken when
  it gains more than the least swap gain over what they hold now; else each
  keeps its own;
- **kept**: the goals of P left over are kept by the robot nearer them (two
  left: the pairing of smaller summed squared distance; ties: the lower id), so
  that custody drifts towards the free goal, to the robots that pass by it.

A pair whose held goals gain nothing may still trade custody when that moves a
kept goal nearer its keeper by more than the least swap gain: such an edge
ranks below every swap that gains (its weight, CUSTODY_MOVE_WEIGHT times its
gain, stays below the least swap gain), so custody moves only between robots
no better swap wants. Without these moves a free goal stayed with the robot
it started with, anywhere on the field (100 robots / 120 goals, uniform seeds
0 and 1, gaussian seeds 0 and 1: 1.69 / 1.51 / 1.58 / 1.29 x CAPT; with them
1.19 / 0.98 / 1.10 / 1.12). After the swaps of a step a robot that keeps a goal
nearer than the one it holds, by the least swap gain, trades the two itself
(`keeper_step`); one holding none takes it.

Both robots of a pair compute the outcome from the same fields (`pair_outcome`,
the lower id's view), so every goal keeps one holder or one keeper. Pairs in
which a robot holds no goal (a spare) trade as before and keep their custody:
custody arises only with more goals than robots, spares only with fewer.
"""
from __future__ import annotations

import numpy as np

NO_CUSTODY = -1
CUSTODY_MOVE_WEIGHT = 1e-6  # rank of a custody-only edge: its gain (m^2) times this, below every swap that gains

# (slot of a's new goal, slot of b's) in the pool [g_a, g_b, f_a, f_b]; the status quo first, so that ties keep it
PAIR_OPTIONS = np.array([(0, 1)] + [(i, j) for i in range(4) for j in range(4) if i != j and (i, j) != (0, 1)])


def initial_custody(num_robots: int, goal_count: int) -> np.ndarray:
    """[N] the free goal robot n keeps at the start of a goal list: N + n where that is a goal, else none."""
    kept = np.arange(num_robots) + num_robots
    return np.where(kept < goal_count, kept, NO_CUSTODY)


def _squared(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((a - b) ** 2).sum(-1)


def _pool_costs(own_xy, their_xy, pool_xy, pool_valid) -> np.ndarray:
    """[..., O] summed squared distance (m^2) of every option of PAIR_OPTIONS, inf where a slot is empty."""
    own = _squared(own_xy[..., None, :], pool_xy)  # [..., 4]
    their = _squared(their_xy[..., None, :], pool_xy)
    first, second = PAIR_OPTIONS[:, 0], PAIR_OPTIONS[:, 1]
    valid = pool_valid[..., first] & pool_valid[..., second]
    return np.where(valid, own[..., first] + their[..., second], np.inf)


def _pool(own_goal_xy, their_goal_xy, own_kept_xy, their_kept_xy, own_keeps, their_keeps):
    """(pool_xy [..., 4, 2], pool_valid [..., 4]) of pairs in which both hold a goal."""
    xys = np.broadcast_arrays(own_goal_xy, their_goal_xy, own_kept_xy, their_kept_xy)
    own_keeps, their_keeps = np.broadcast_arrays(own_keeps, their_keeps)
    held = np.ones_like(own_keeps)
    return np.stack(xys, -2), np.stack([held, held, own_keeps, their_keeps], -1)


def custody_pair_gain(own_xy, their_xy, own_goal_xy, their_goal_xy, own_kept_xy, their_kept_xy, own_keeps,
                      their_keeps) -> np.ndarray:
    """Gain (m^2) of the pair's best choice of held goals from its pool over what both hold now, elementwise
    (both hold a goal; `own_keeps`, `their_keeps`: whether each keeps one). The same bits for (a, b) and (b, a)."""
    pool_xy, pool_valid = _pool(own_goal_xy, their_goal_xy, own_kept_xy, their_kept_xy, own_keeps, their_keeps)
    own_xy, their_xy = np.broadcast_arrays(own_xy, their_xy)
    now = _squared(own_xy, pool_xy[..., 0, :]) + _squared(their_xy, pool_xy[..., 1, :])
    return now - _pool_costs(own_xy, their_xy, pool_xy, pool_valid).min(-1)


def custody_move_gain(own_xy, their_xy, own_kept_xy, their_kept_xy, own_keeps, their_keeps) -> np.ndarray:
    """How much nearer (m^2, summed squares) the kept goals come to their keepers when the pair hands them by
    the nearer-keeper rule and holds on to its goals, elementwise. The same bits for (a, b) and (b, a)."""
    own_xy, their_xy, own_kept_xy, their_kept_xy = np.broadcast_arrays(own_xy, their_xy, own_kept_xy, their_kept_xy)
    own_keeps, their_keeps = np.broadcast_arrays(own_keeps, their_keeps)
    own_own, their_their = _squared(own_xy, own_kept_xy), _squared(their_xy, their_kept_xy)
    own_their, their_own = _squared(own_xy, their_kept_xy), _squared(their_xy, own_kept_xy)
    now = np.where(own_keeps, own_own, 0.0) + np.where(their_keeps, their_their, 0.0)
    after = np.where(own_keeps & their_keeps, np.minimum(now, own_their + their_own),
                     np.where(own_keeps, np.minimum(own_own, their_own), np.minimum(own_their, their_their)))
    return now - np.where(own_keeps | their_keeps, after, 0.0)


def pair_outcome(own_id, their_id, own_xy, their_xy, goals, own_goal, their_goal, own_kept, their_kept,
                 min_gain: float):
    """(own goal, their goal, own kept, their kept) after a mutual swap of two robots that both hold a goal and
    of which at least one keeps one, elementwise over pairs ([P] ids and goal ids, [P, 2] positions in m, the
    pairs' goal lists [P, M, 2]). Computed from the lower id's side, so both robots of a pair get the same answer."""
    own_id, their_id = np.asarray(own_id), np.asarray(their_id)
    flip = own_id > their_id
    first_xy = np.where(flip[:, None], their_xy, own_xy)
    second_xy = np.where(flip[:, None], own_xy, their_xy)
    ids = np.stack([np.where(flip, their_goal, own_goal), np.where(flip, own_goal, their_goal),
                    np.where(flip, their_kept, own_kept), np.where(flip, own_kept, their_kept)], -1)  # [P, 4]
    valid = ids >= 0
    pool_xy = np.take_along_axis(goals, np.maximum(ids, 0)[..., None], 1)  # [P, 4, 2]
    costs = _pool_costs(first_xy, second_xy, pool_xy, valid)
    choice = np.where(costs[:, 0] - costs.min(-1) > min_gain, costs.argmin(-1), 0)
    held = PAIR_OPTIONS[choice]  # [P, 2] slots
    rows = np.arange(len(ids))
    left = valid.copy()
    left[rows, held[:, 0]] = left[rows, held[:, 1]] = False
    # the slots left over, at most two: the first and the last of them
    first_left = np.where(left.any(-1), left.argmax(-1), -1)
    last_left = np.where(left.any(-1), 3 - left[:, ::-1].argmax(-1), -1)
    two = left.sum(-1) == 2
    a_first = _squared(first_xy, pool_xy[rows, np.maximum(first_left, 0)])
    b_first = _squared(second_xy, pool_xy[rows, np.maximum(first_left, 0)])
    a_last = _squared(first_xy, pool_xy[rows, np.maximum(last_left, 0)])
    b_last = _squared(second_xy, pool_xy[rows, np.maximum(last_left, 0)])
    straight = a_first + b_last <= a_last + b_first
    first_kept = np.where(two, np.where(straight, first_left, last_left),
                          np.where((first_left >= 0) & (a_first <= b_first), first_left, -1))
    second_kept = np.where(two, np.where(straight, last_left, first_left),
                           np.where((first_left >= 0) & (a_first > b_first), first_left, -1))

    def goal_of(slot):
        return np.where(slot >= 0, ids[rows, np.maximum(slot, 0)], NO_CUSTODY)

    first = (goal_of(held[:, 0]), goal_of(first_kept))
    second = (goal_of(held[:, 1]), goal_of(second_kept))
    own, their = [np.where(flip, s, f) for f, s in zip(first, second)], [np.where(flip, f, s) for f, s in zip(first, second)]
    return own[0], their[0], own[1], their[1]


def keeper_step(positions: np.ndarray, goals: np.ndarray, held: np.ndarray, kept: np.ndarray,
                min_gain: float) -> tuple[np.ndarray, np.ndarray]:
    """(held, kept) after every robot that keeps a goal nearer than the one it holds by more than `min_gain`
    (m^2, squared distances) trades the two, and every robot holding none takes the goal it keeps; elementwise
    over [..., N] goal ids with positions [..., N, 2] and goals [..., M, 2]."""
    keeps, holds = kept >= 0, held >= 0
    held_xy = np.take_along_axis(goals, np.maximum(held, 0)[..., None], -2)
    kept_xy = np.take_along_axis(goals, np.maximum(kept, 0)[..., None], -2)
    nearer = _squared(positions, held_xy) - _squared(positions, kept_xy) > min_gain
    trade = keeps & (~holds | nearer)
    return np.where(trade, kept, held), np.where(trade, np.where(holds, held, NO_CUSTODY), kept)


def pooled_swaps(positions: np.ndarray, goals: np.ndarray, held: np.ndarray, kept: np.ndarray, partner: np.ndarray,
                 mutual: np.ndarray, traded: np.ndarray, min_gain: float) -> tuple[np.ndarray, np.ndarray]:
    """(held, kept) [B, N] after a step's swaps: `traded` [B, N] are the goals after the plain trades of every
    mutual pair (`partner`, `mutual` [B, N]: swaps.mutual_partners; swaps.apply_swaps); the pairs of holders of which one keeps a goal take
    their pool's outcome instead (`pair_outcome`), and then every robot makes its `keeper_step`.
    positions [B, N, 2], goals [B, M, 2], m; held, kept: [B, N] before the step."""
    partner_held, partner_kept = np.take_along_axis(held, partner, 1), np.take_along_axis(kept, partner, 1)
    pooled = mutual & (held >= 0) & (partner_held >= 0) & ((kept >= 0) | (partner_kept >= 0))
    new_held, new_kept = traded.copy(), kept.copy()
    b, n = np.nonzero(pooled)
    if len(b):
        j = partner[b, n]
        goal, _, keep, _ = pair_outcome(n, j, positions[b, n], positions[b, j], goals[b], held[b, n], held[b, j],
                                        kept[b, n], kept[b, j], min_gain)
        new_held[b, n], new_kept[b, n] = goal, keep
    return keeper_step(positions, goals, new_held, new_kept, min_gain)


def unkept_goals_note(config, num_robots: int, goal_count: int) -> str | None:
    """One line for the user when a policy (ControllerConfig `config`) with the swap assignment meets a goal
    list with goals no robot will ever keep (M > 2N), else None."""
    if config.observation.goal_selection != "assigned" or goal_count <= 2 * num_robots:
        return None
    return (f"{goal_count} goals for {num_robots} robots: a robot keeps one free goal, so goals {2 * num_robots}.."
            f"{goal_count - 1} never enter the assignment")
