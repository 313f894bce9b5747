"""An auction after the settle: the robots holding goals trade them by prices spread over messages.

The settle's swaps (gpg_core.assignment.settle) stop in a pairwise local
optimum: no two swap candidates would gain by trading, yet a chain of three or
more would. On dense scenes that left robots a long way to go (110 robots /
100 goals, uniform seeds 60-64: 1.00-1.43 x CAPT, where CAPT's own assignment
as the start took 0.99-1.04 x; benchmarks/settle_quality.py). An auction
(Bertsekas) finds those chains: prices rise on goals many robots want, and a
robot outbid for its goal moves on to its next best.

Every robot that holds a goal after the settle bids; spares only pass messages
on. Robot n keeps a table over the goals it tracks (those within its reach
limit, d0_n + REACH_LIMIT or as far as the goals it holds and keeps, + the
communication radius, d0_n its distance to its nearest goal): per goal g a
price p_g (m^2) and an owner (-1: none); and the set of goals it knows to be
held or kept in its component (M bits). Each round, one
message to and from its auction neighbours, the swap candidates C(n):

1. merge: per goal the greatest (p_g, owner) of its own table and those heard
   (max-consensus, one hop a round); the known goals of all of them (OR);
2. outbid: a robot whose goal now has another owner holds none and reaches
   REACH_GROWTH further (at most its reach limit);
3. bid: a robot holding none takes its best known goal within its reach r_n
   (from d0_n + REACH_START), value v_g = -|x_n - g|^2 - p_g, raising p_g by
   (best - second best value) + epsilon and naming itself the owner; one with
   no known goal within reach reaches further.

Robots facing the goals from outside take no part (`taking_part`: none of the
robots they heard of in the settle starts within the goal list's bounding box,
gpg_core.assignment.settle); they keep the settle's goals and send nothing, and the robots
that do take part do not hear them.

Only goals held or kept in a robot's own component are bid for, so robots that
cannot hear each other (an isolated start, clusters apart) never both take one
goal: each component trades the goals it holds. With M <= N epsilon-scaling:
epsilon starts at EPSILON_START and falls 4-fold every PHASE_ROUNDS rounds (all
count the same rounds) to EPSILON, each phase dropping every owner and keeping
the prices. With M > N epsilon is EPSILON throughout: phases left prices on goals
the next phase left free, 1.2-1.7 x CAPT's summed squares (100 robots / 120
goals, 6 scenes) against 1.000 without.

Stop. Every robot tracks the latest round in which any robot it has heard of
changed anything (its table, known goals, goal or reach; a bidder without a
goal counts as a change every round) and passes it on (max-consensus). It
stops once that round is 2 W rounds old in the last phase (W the settle steps:
6 per communication radius of the goal list's diagonal, more than the hops
across it). A round without any change in a component is a fixed point, so the
robots of a component stop in the same round, 2 W after its last change; or
none of them stops within `auction_rounds` and all keep the settle's goals. A
robot that stopped holds its auction goal; the goals its component knew and no
one won (M > N) are kept in custody by the holders of the won goals nearest to
them (AuctionTables.custody_after), for the swaps of the run. Goal lists longer
than MAX_GOALS are not auctioned (at 1000 it never stopped).

Both forms run `auction_round` on arrays of table entries (robot, goal):
`settle_auctions` every robot of B scenes at once (gpg-eval, training), rounds
without any change replayed as the news of changes alone; `RobotAuction` one
robot from the messages it hears (RobotController), equal to it when every
message arrives.
"""
from __future__ import annotations

import math

import numpy as np

REACH_START = 4.0  # m beyond its nearest goal a robot first bids: a fixed 4 m fell into price wars among goals
# with too few robots within reach; growing it REACH_GROWTH per outbid settled them
REACH_GROWTH = 0.5  # m a robot's reach grows each time it is outbid
REACH_LIMIT = 12.0  # m beyond its nearest goal, the most a robot's reach grows
EPSILON = 0.05  # m^2: the last phase's least raise; the auction ends within M x EPSILON of the least summed squares
EPSILON_START = 3.2  # m^2: the first phase's least raise (epsilon-scaling, M <= N)
PHASE_ROUNDS = 100  # rounds per epsilon phase. 100 robots, uniform, seeds 60-64: 329-433 rounds in all (50 per
# phase: 179-534; none: 1082-3683)
AUCTION_ROUNDS = 2000  # rounds a robot takes in all
MAX_GOALS = 150  # the longest goal list auctioned: connected scenes of 100-120 goals stopped in 330-1,830 rounds. At N = M = 300
# (uniform and gaussian seed 0) it had not stopped after 2,000 rounds (one robot without a goal, prices still rising, 42-59
# s of batched rounds for nothing; 4,000 rounds with epsilon 0.2 neither); at N = M = 1000 neither: uniform, prices rising
# after 2,500 rounds (75 ms a round batched, the swaps' goals kept after 150 s); the F2 grid, every goal tracked by
# every robot, had not ended 2,000 rounds after 8 minutes


def runs_auction(auction_rounds: int, goal_count: int) -> bool:
    """True when a goal list of `goal_count` goals is auctioned after its settle."""
    return auction_rounds > 0 and goal_count <= MAX_GOALS


class AuctionTables:
    """The tables of R robots as entries (robot, goal), sorted by robot then goal, with the auction's state.

    Over entries: robot (row 0..R-1), goal, cost |x - g|^2 (m^2), price (m^2), owner (swarm id, -1: none).
    Over robots: ids (swarm ids), known (bit g % 8 of byte g // 8: goal g of its scene is held or kept in the
    robot's component), d0 (m), reach (m), reach_limit (m), held (-1: none), bidder, settled (its goal after the
    settle), last_change (the latest round of a change it knows of), stopped, passed (it takes no part and
    keeps the settle's goals). Over goals: goal_xy (m), every scene's goals one after the other."""

    def __init__(self, ids: np.ndarray, robot: np.ndarray, goal: np.ndarray, cost: np.ndarray, d0: np.ndarray,
                 settled: np.ndarray, known: np.ndarray, goal_count: int, scene_goals: int,
                 reach_limit: np.ndarray, goal_xy: np.ndarray):
        self.ids = np.asarray(ids, dtype=np.int64)
        self.robot, self.goal, self.cost = robot.astype(np.int64), goal.astype(np.int64), cost
        self.key = self.robot * goal_count + self.goal  # sorted: entries ordered by robot, then goal
        self.goal_count = goal_count
        self.price = np.zeros(len(goal))
        self.owner = np.full(len(goal), -1, dtype=np.int64)
        self.known = np.packbits(np.asarray(known, dtype=bool), axis=1, bitorder="little")  # [R, ceil(M / 8)]
        self.d0 = d0
        self.reach_limit = reach_limit  # m: see reach_limits
        self.reach = np.minimum(d0 + REACH_START, self.reach_limit)
        self.goal_xy = goal_xy  # [goal_count, 2] m, every scene's goals one after the other (custody_after)
        self.settled = np.asarray(settled, dtype=np.int64)
        self.bidder = self.settled >= 0
        self.held = np.full(len(d0), -1, dtype=np.int64)
        self.last_change = np.zeros(len(d0), dtype=np.int64)
        self.stopped = np.zeros(len(d0), dtype=bool)
        self.passed = np.zeros(len(d0), dtype=bool)
        self.scene_goals = scene_goals  # M of one scene: goal b M + g is goal g of scene b

    @classmethod
    def of(cls, ids, positions: np.ndarray, goals: np.ndarray, settled: np.ndarray, kept: np.ndarray,
           comm_radius: float) -> "AuctionTables":
        """The first tables of B scenes: robots at positions [B, N, 2] (m) over goals [B, M, 2], holding
        `settled` [B, N] and keeping `kept` [B, N] (-1: none), swarm ids `ids` [B * N]. Robot n of scene b is
        table row b N + n and goal g of its list goal b M + g; each robot knows the goals it holds and keeps."""
        scenes, robots, goal_count = positions.shape[0], positions.shape[1], goals.shape[1]
        parts, costs_all, limits = [], [], []
        for b in range(scenes):
            costs = ((positions[b][:, None, :] - goals[b][None, :, :]) ** 2).sum(-1)
            limit = reach_limits(costs, settled[b], kept[b])
            robot, goal = np.nonzero(np.sqrt(costs) <= (limit + comm_radius)[:, None])
            parts.append((robot + b * robots, goal + b * goal_count, costs[robot, goal]))
            costs_all.append(costs)
            limits.append(limit)
        robot, goal, cost = (np.concatenate([part[i] for part in parts]) for i in range(3))
        d0 = np.concatenate([np.sqrt(costs.min(axis=1)) for costs in costs_all])
        flat_settled = np.where(settled >= 0, settled + goal_count * np.arange(scenes)[:, None], -1).ravel()
        rows = np.arange(scenes * robots)
        known = np.zeros((scenes * robots, goal_count), dtype=bool)  # over its own scene's goals
        for goal_of in (settled.ravel(), kept.ravel()):
            known[rows[goal_of >= 0], goal_of[goal_of >= 0]] = True
        return cls(ids, robot, goal, cost, d0, flat_settled, known, scenes * goal_count, goal_count,
                   np.concatenate(limits), np.asarray(goals, dtype=np.float64).reshape(-1, 2))

    def entries_of(self, goal: np.ndarray) -> np.ndarray:
        """[R] the entry of each robot's `goal` [R] in its table (-1: goal -1 or untracked)."""
        key = np.arange(len(goal)) * self.goal_count + goal
        if not len(self.key):
            return np.full(len(goal), -1)
        at = np.minimum(np.searchsorted(self.key, key), len(self.key) - 1)
        return np.where((goal >= 0) & (self.key[at] == key), at, -1)

    def entry_known(self) -> np.ndarray:
        """[E] whether each entry's goal is known to its robot."""
        goal = self.goal % self.scene_goals
        return (self.known[self.robot, goal >> 3] >> (goal & 7).astype(np.uint8)) & 1 > 0

    def state(self) -> tuple:
        """What a round may change, but the change round and the stop."""
        return self.price.copy(), self.owner.copy(), self.known.copy(), self.held.copy(), self.reach.copy()

    def result(self, kept: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(held [R], table goal ids; kept [R], goal ids of the robot's own scene) after the last round. A robot
        that stopped holds its auction goal and keeps the free goal `custody_after` gives it (custody from before
        the auction would be stale: a free goal may have been taken by a robot whose bid never reached its
        keeper). One that ran out
        of rounds, or took no part, holds and keeps its settled goals, and so does its whole component: they stop
        together or not at all (module docstring)."""
        held = np.where(self.stopped & self.bidder, self.held, self.settled)
        return held, np.where(self.stopped, self.custody_after(), np.asarray(kept, dtype=np.int64))

    def custody_after(self) -> np.ndarray:
        """[R] the free goal each robot keeps in custody once the auction stopped (-1: none; goal ids of its
        scene). Goals known in a component that no robot won (M > N) stay free; each is kept by the robot
        holding the won goal nearest to it in the keeper's table (ties: the lower goal id), one goal a keeper,
        the nearest to its own. (Keeping the custody from before the auction where that goal was still free
        did worse: 100 robots / 120 goals, gaussian seeds 50-52 and 70-74, two scenes above 1.3 x CAPT, 1.65
        and 1.38, against one, 1.65.) The swaps of the run then trade held goals for kept ones that are nearer
        (gpg_core.assignment.custody). Dropped instead, a free goal was forgotten for good: a robot alone at
        the start, 0.58 m from a free goal its neighbours' auction had known, drove 3.65 m to another (100 robots
        / 120 goals, uniform seed 51). Robots whose tables lack a nearer holder may both keep one goal; two
        holders of it meet and settle it as any goal held twice (gpg_core.assignment.robot)."""
        kept = np.full(len(self.held), -1, dtype=np.int64)
        free = self.entry_known() & (self.owner < 0)
        if not free.any():
            return kept
        won = self.owner >= 0
        for row in np.unique(self.robot[free]):
            held = self.held[row]
            if held < 0:  # a spare (no bidder) or a robot left without a goal keeps nothing
                continue
            entries = np.flatnonzero(self.robot == row)
            owned, open_ = entries[won[entries]], entries[free[entries]]
            open_xy, owned_xy = self.goal_xy[self.goal[open_]], self.goal_xy[self.goal[owned]]
            gap = np.linalg.norm(open_xy[:, None] - owned_xy[None], axis=-1)
            mine = open_[self.goal[owned][gap.argmin(axis=1)] == held]  # entries sorted by goal: ties to the lower id
            if len(mine):
                near = np.linalg.norm(self.goal_xy[self.goal[mine]] - self.goal_xy[held], axis=-1)
                kept[row] = self.goal[mine[near.argmin()]] % self.scene_goals
        return kept


def reach_limits(costs: np.ndarray, settled: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """[R] the farthest each robot ever bids (m): d0 + REACH_LIMIT, or as far as the goals it holds and keeps
    after the settle (`settled`, `kept` [R], -1: none), from its squared distances to the goals `costs` [R, M]
    (m^2). It tracks the goals within that + the communication radius. A robot alone in a gaussian tail held a
    goal 13.7 m away, beyond d0 + 12 m: it could bid for nothing it knew, sought for the whole 2,000 rounds and
    kept its component from stopping (100 robots / 120 goals, gaussian seed 50)."""
    distance = np.sqrt(costs)
    limit = distance.min(axis=1) + REACH_LIMIT
    rows = np.arange(len(costs))
    for own in (np.asarray(settled), np.asarray(kept)):
        limit = np.where(own >= 0, np.maximum(limit, distance[rows, np.maximum(own, 0)] + 1e-9), limit)  # the
        # margin: reach^2 >= cost despite rounding
    return limit


def last_phase() -> int:
    """The phase (from 0) in which epsilon reaches EPSILON: 3 for 3.2 -> 0.8 -> 0.2 -> 0.05 m^2."""
    return max(0, math.ceil(math.log(EPSILON_START / EPSILON, 4) - 1e-9))


def epsilon_at(local, goal_count: int, robot_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Per robot, at bidding round `local` [R] (from 1; rounds before the bidding opens are 0 and below): the
    least raise (m^2), and True where a new phase starts, dropping the robot's owners and held goal.
    Epsilon-scaling with M <= N only (module docstring)."""
    local = np.asarray(local)
    if goal_count > robot_count:
        return np.full(local.shape, EPSILON), np.zeros(local.shape, dtype=bool)
    phase = np.clip((local - 1) // PHASE_ROUNDS, 0, last_phase())
    return np.maximum(EPSILON, EPSILON_START / 4.0 ** phase), (phase > 0) & (local - 1 == phase * PHASE_ROUNDS)


def final_round(local, goal_count: int, robot_count: int):
    """True from the first bidding round of the last phase on (epsilon EPSILON, no phase starts any more)."""
    return (goal_count > robot_count) | (np.asarray(local) > last_phase() * PHASE_ROUNDS)


def scheduled(local, goal_count: int, robot_count: int) -> np.ndarray:
    """True where round `local` [R] opens the bidding or a phase: something changes though nothing was heard."""
    return (np.asarray(local) == 1) | epsilon_at(local, goal_count, robot_count)[1]


def auction_round(tables: AuctionTables, round_: int, robot_count: int, quiet_rounds, source: np.ndarray,
                  heard_price: np.ndarray, heard_owner: np.ndarray, heard_known: np.ndarray,
                  heard_change: np.ndarray) -> None:
    """Round `round_` (from 1) of the auction on `tables`, from what was heard: heard_price, heard_owner over the
    entries of the tables sent in the round before and `source` [E, H] the heard entries of the same goal for
    each entry of `tables` (-1: none); heard_known [R, bytes] the known goals its neighbours told of (OR);
    `heard_change` [R] the latest change round they told of (0: none). The first W = `quiet_rounds` rounds
    ([R] or one for all) only spread the known goals; then merge, outbid, bid (module docstring), and the stop:
    a robot stops once the latest change it knows of is 2 W rounds old, in the last phase."""
    quiet_rounds = np.broadcast_to(np.asarray(quiet_rounds), tables.held.shape)
    local = round_ - quiet_rounds  # the bidding round
    epsilon, new_phase = epsilon_at(local, tables.scene_goals, robot_count)
    before = (tables.price, tables.owner.copy(), tables.known, tables.held.copy())
    forget = new_phase[tables.robot]  # entries of robots starting a phase: owners dropped, heard ones too
    tables.owner[forget] = -1
    tables.held[new_phase] = -1
    tables.price, tables.owner = merge(tables.price, tables.owner, source, heard_price, heard_owner, forget)
    tables.known = tables.known | heard_known
    _outbid(tables)
    _bid(tables, epsilon, (local >= 1) & ~tables.passed)
    entry_changed = (tables.price != before[0]) | (tables.owner != before[1])
    changed = ((tables.held != before[3]) | (tables.known != before[2]).any(axis=1)
               | (np.bincount(tables.robot, entry_changed, len(tables.held)) > 0)
               | (tables.bidder & (tables.held < 0)))  # a bidder without a goal keeps its component from stopping
    _spread_news(tables, round_, changed, heard_change, quiet_rounds, robot_count)


def _spread_news(tables: AuctionTables, round_: int, changed: np.ndarray, heard_change: np.ndarray,
                 quiet_rounds: np.ndarray, robot_count: int) -> None:
    """The latest change round each robot knows of (this round where it `changed`, else the newest it or its
    neighbours knew), then the stop: a robot stops once that round is 2 W rounds old and the last phase had begun
    by then."""
    tables.last_change = np.where(changed, round_, np.maximum(tables.last_change, heard_change))
    settled_since = round_ - 2 * quiet_rounds
    last = final_round(settled_since - quiet_rounds, tables.scene_goals, robot_count)
    tables.stopped |= (settled_since >= 1) & last & (tables.last_change <= settled_since) & ~tables.passed


def merge(price: np.ndarray, owner: np.ndarray, source: np.ndarray, heard_price: np.ndarray,
          heard_owner: np.ndarray, forget: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max-consensus: per entry the greatest (price, owner) of its own and of the heard entries `source` [E, H]
    points at (-1: none); the heard owners of entries `forget` [E] count as none."""
    valid = source >= 0
    at = np.maximum(source, 0)
    if not heard_price.size:
        return price, owner
    their_price = np.where(valid, heard_price[at], -np.inf)
    best = np.maximum(price, their_price.max(axis=1, initial=-np.inf))
    their_owner = np.where(valid & (their_price == best[:, None]) & ~forget[:, None], heard_owner[at], -1)
    return best, np.maximum(np.where(price == best, owner, -1), their_owner.max(axis=1, initial=-1))


def _outbid(tables: AuctionTables) -> None:
    """A robot whose goal has another owner now holds none and reaches REACH_GROWTH further."""
    entry = tables.entries_of(tables.held)
    outbid = (tables.held >= 0) & ((entry < 0) | (tables.owner[np.maximum(entry, 0)] != tables.ids))
    tables.reach = np.where(outbid, np.minimum(tables.reach_limit, tables.reach + REACH_GROWTH), tables.reach)
    tables.held = np.where(outbid, -1, tables.held)


def _bid(tables: AuctionTables, epsilon: np.ndarray, open_: np.ndarray) -> None:
    """Every bidder holding none takes its best known goal within reach, raising its price by the margin over
    the second best + epsilon (none: reach^2; ties: the lower goal id); one with no known goal within reach
    reaches REACH_GROWTH further. epsilon [R], m^2; only robots `open_` [R] bid."""
    robot = tables.robot
    bidding = tables.bidder & open_
    market = (bidding[robot] & (tables.held[robot] < 0) & tables.entry_known()
              & (tables.cost <= tables.reach[robot] ** 2))
    entries = np.flatnonzero(market)
    seeking = bidding & (tables.held < 0)
    empty = seeking & (np.bincount(robot[entries], minlength=len(tables.held)) == 0)
    tables.reach = np.where(empty, np.minimum(tables.reach_limit, tables.reach + REACH_GROWTH), tables.reach)
    if not len(entries):
        return
    value = -tables.cost[entries] - tables.price[entries]
    order = np.lexsort((tables.goal[entries], -value, robot[entries]))
    entries, value = entries[order], value[order]
    bidders = robot[entries]
    first = np.flatnonzero(np.r_[True, bidders[1:] != bidders[:-1]])
    has_second = np.diff(np.r_[first, len(entries)]) > 1
    best = value[first]
    second = np.where(has_second, value[np.minimum(first + 1, len(value) - 1)], best - tables.reach[bidders[first]] ** 2)
    won = entries[first]
    tables.price[won] += best - second + epsilon[bidders[first]]
    tables.owner[won] = tables.ids[bidders[first]]
    tables.held[bidders[first]] = tables.goal[won]


def candidate_lists(candidates: np.ndarray, valid: np.ndarray) -> list[np.ndarray]:
    """Per robot its auction neighbours, the swap candidates C(n) ([N, C] ids and valid mask of
    gpg_core.assignment.swaps.swap_candidates, one scene)."""
    return [np.unique(row[ok]) for row, ok in zip(candidates, valid)]


def settle_auctions(positions: np.ndarray, goals: np.ndarray, settled: np.ndarray, kept: np.ndarray,
                    neighbours: list[list[np.ndarray]], comm_radius: float, quiet_rounds: np.ndarray,
                    rounds: int = AUCTION_ROUNDS, taking_part: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The auctions of B scenes, every robot at once, as RobotAuction for each: (held [B, N], kept [B, N], per
    scene the round its last robot stopped in, or `rounds`). positions [B, N, 2], goals [B, M, 2] (m);
    settled, kept [B, N]: the goals after the settle; neighbours[b][n]: robot n's auction neighbours (swap
    candidates) in scene b; quiet_rounds [B]: each scene's quiet window; taking_part [B, N] (None: all): the
    others keep their settled goals and are not heard."""
    scenes, num_robots, goal_count = positions.shape[0], positions.shape[1], goals.shape[1]
    tables = AuctionTables.of(np.arange(scenes * num_robots), positions, goals, settled, kept, comm_radius)
    heard_from = _padded([row + b * num_robots for b in range(scenes) for row in neighbours[b]])
    if taking_part is not None:
        tables.passed = ~np.asarray(taking_part, dtype=bool).ravel()
        heard_from = np.where((heard_from >= 0) & tables.passed[np.maximum(heard_from, 0)], -1, heard_from)
    source = _batched_sources(tables, heard_from)
    quiet_rounds = np.repeat(np.asarray(quiet_rounds, dtype=np.int64), num_robots)
    stopped_in = np.full(scenes * num_robots, rounds)
    idle = False  # the last round changed no table: until a phase starts, every round would repeat it
    for round_ in range(1, rounds + 1):
        heard_change = np.where(heard_from >= 0, tables.last_change[np.maximum(heard_from, 0)], 0).max(axis=1)
        if idle and not scheduled(round_ - quiet_rounds, goal_count, num_robots).any():  # only news spreads
            _spread_news(tables, round_, tables.bidder & (tables.held < 0), heard_change, quiet_rounds, num_robots)
        else:
            before = tables.state()
            heard_known = np.bitwise_or.reduce(np.where((heard_from >= 0)[..., None],
                                                        tables.known[np.maximum(heard_from, 0)], 0), axis=1)
            auction_round(tables, round_, num_robots, quiet_rounds, source, before[0], before[1],
                          heard_known.astype(np.uint8), heard_change)
            idle = all(np.array_equal(x, y) for x, y in zip(before, tables.state()))
        ended = tables.stopped | tables.passed
        stopped_in = np.where(ended & (stopped_in == rounds), round_, stopped_in)
        if ended.all():
            break
    held, kept = tables.result(kept.ravel())
    offset = goal_count * np.arange(scenes)[:, None]
    held = held.reshape(scenes, num_robots)
    held = np.where(held >= 0, held - offset, -1)
    return held, kept.reshape(scenes, num_robots), stopped_in.reshape(scenes, num_robots).max(axis=1)


def settle_auction(positions: np.ndarray, goals: np.ndarray, settled: np.ndarray, kept: np.ndarray,
                   neighbours: list[np.ndarray], comm_radius: float, quiet_rounds: int,
                   rounds: int = AUCTION_ROUNDS) -> tuple[np.ndarray, np.ndarray, int]:
    """`settle_auctions` of one scene: (held [N], kept [N], the round its last robot stopped in)."""
    held, kept, stopped_in = settle_auctions(positions[None], goals[None], settled[None], kept[None], [neighbours],
                                             comm_radius, np.array([quiet_rounds]), rounds)
    return held[0], kept[0], int(stopped_in[0])


def starts_among(positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """[N] True where a robot at positions [N, 2] stands within the bounding box of goals [M, 2] (m), edges
    included."""
    low, high = goals.min(axis=0), goals.max(axis=0)
    return ((np.asarray(positions) >= low) & (np.asarray(positions) <= high)).all(axis=1)


def taking_part(positions: np.ndarray, goals: np.ndarray, neighbours: list[np.ndarray], settle_steps: int) -> np.ndarray:
    """[N] which robots of one scene take part in the auction: those that heard, in the 2 W settle rounds (W =
    `settle_steps`), of a robot starting among the goals (`starts_among`), over `neighbours` [N] (each robot's
    swap candidates: whom it hears), as each robot's OR of its own flag and the flags heard (RobotController;
    gpg_core.assignment.settle)."""
    flag = starts_among(positions, goals)
    heard = _padded(neighbours)
    for _ in range(2 * int(settle_steps)):
        spread = flag | np.where(heard >= 0, flag[np.maximum(heard, 0)], False).any(axis=1)
        if np.array_equal(spread, flag):
            break  # a fixed point: the later rounds would repeat it
        flag = spread
    return flag


def _padded(neighbours: list[np.ndarray]) -> np.ndarray:
    """[R, H] each robot's neighbour ids, padded with -1."""
    padded = np.full((len(neighbours), max([len(j) for j in neighbours] + [1])), -1, dtype=np.int64)
    for n, row in enumerate(neighbours):
        padded[n, :len(row)] = row
    return padded


def _batched_sources(tables: AuctionTables, heard_from: np.ndarray) -> np.ndarray:
    """[E, H] for each entry (n, g) the entries (j, g) of n's neighbours j (`heard_from` [R, H], -1 padded) that
    track g (-1: none)."""
    their = heard_from[tables.robot]  # [E, H]
    key = their * tables.goal_count + tables.goal[:, None]
    at = np.minimum(np.searchsorted(tables.key, key), max(len(tables.key) - 1, 0))
    return np.where((their >= 0) & (tables.key[at] == key), at, -1)


class RobotAuction:
    """One robot's auction: its table, the tables it hears each round, the same `auction_round`.

    Args:
        robot_id: this robot's swarm id.
        position: [2] m; goals: [M, 2] m; settled, kept: its goals after the settle (-1: none).
        robot_count: N of the swarm (epsilon-scaling with M <= N).
    """

    def __init__(self, robot_id: int, position: np.ndarray, goals: np.ndarray, settled: int, kept: int,
                 comm_radius: float, robot_count: int, quiet_rounds: int, rounds: int = AUCTION_ROUNDS):
        self.tables = AuctionTables.of(np.array([robot_id]), np.asarray(position, dtype=np.float64)[None, None],
                                       np.asarray(goals, dtype=np.float64)[None], np.array([[settled]]),
                                       np.array([[kept]]), comm_radius)
        self.kept_before = int(kept)
        self.robot_count = int(robot_count)
        self.quiet_rounds, self.rounds = int(quiet_rounds), int(rounds)
        self.round = 0

    @property
    def done(self) -> bool:
        """True once this robot stopped, or ran out of rounds."""
        return bool(self.tables.stopped[0]) or self.round >= self.rounds

    def outgoing(self) -> np.ndarray:
        """What it sends, flattened: the latest change round it knows of; the known goals, one byte a value
        (bit g % 8 of value g // 8); its table as rows (goal, price m^2, owner)."""
        t = self.tables
        rows = np.stack([t.goal.astype(np.float64), t.price, t.owner.astype(np.float64)], axis=1)
        return np.concatenate([[float(t.last_change[0])], t.known[0].astype(np.float64), rows.ravel()])

    def hear(self, messages: list[np.ndarray]) -> None:
        """The next round from what its auction neighbours sent in it (`outgoing` vectors)."""
        width = self.tables.known.shape[1]
        messages = [np.asarray(v, dtype=np.float64) for v in messages]
        messages = [v for v in messages if v.size >= 1 + width and (v.size - 1 - width) % 3 == 0]
        heard_change = max([int(v[0]) for v in messages] + [0])
        heard_known = np.zeros((1, width), dtype=np.uint8)
        for v in messages:
            heard_known |= v[1:1 + width].astype(np.uint8)
        rows = [v[1 + width:].reshape(-1, 3) for v in messages]
        heard = np.concatenate(rows) if rows else np.zeros((0, 3))
        source = np.full((len(self.tables.goal), max(len(rows), 1)), -1, dtype=np.int64)
        offset = 0
        for column, row in enumerate(rows):
            goals = row[:, 0].astype(np.int64)
            if len(goals):
                at = np.minimum(np.searchsorted(goals, self.tables.goal), len(goals) - 1)
                source[:, column] = np.where(goals[at] == self.tables.goal, offset + at, -1)
            offset += len(row)
        self.round += 1
        auction_round(self.tables, self.round, self.robot_count, self.quiet_rounds, source, heard[:, 1],
                      heard[:, 2].astype(np.int64), heard_known, np.array([heard_change]))

    def result(self) -> tuple[int, int]:
        """(goal held, goal kept) after the last round."""
        held, kept = self.tables.result(np.array([self.kept_before]))
        return int(held[0]), int(kept[0])
