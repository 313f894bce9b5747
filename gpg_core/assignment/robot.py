"""One robot's share of the swap assignment, from what it senses and hears (the strategy RobotController runs).

The batched strategy (gpg_core.assignment.batched) steps every robot at once
from every robot's goal; here robot n knows only the goals and proposals its
messages bring, and the same step is spread over its exchange rounds:

1. `begin_step`: its swap neighbours N_s(n) (its `swap_k` nearest within the
   communication radius) and the robots that may list it among theirs;
2. first round: `outgoing()` sends its goal and N_s(n); `absorb` hears the
   goals of its candidates C(n) (N_s(n) and the robots whose list names it) and
   makes its proposal (gpg_core.assignment.swaps.proposals);
3. second round: sends that proposal and hears theirs;
4. `finish`: a mutual pair swaps.

Every message also carries orphan goals it knows of and news of orphans taken
(gpg_core.assignment.loss). A spare (more robots than goals) holds none and takes
a goal handed to it, or an orphan left by a robot presumed gone; it keeps that
orphan out of swaps for CLAIM_STEPS steps and yields it when told of a nearer
spare's claim on it. A lost second-round message can make a swap
one-sided: robot a heard b's proposal and took b's goal, b did not hear a's and
kept its own. Such a swap is completed, never undone (`_resolve_pending_swap`):
each of the two keeps a pending record, listens to its partner (neighbour or not)
and proposes no other swap until the record closes; b closes it when a's proposal
of that step arrives after all (late messages count, `hear`), or when it sees a
hold b's old goal, and then takes a's old goal; a, seeing b still hold it, waits
for that. Goals held twice for other reasons (a record that ran out after
UNDO_STEPS steps unheard) are settled between neighbours: the one nearer the goal
keeps it and the other takes the goal left free: the other goal of a swap with
that rival whose record ran out (each of the two remembers the pair), else, with
more robots than goals, it becomes a spare, or takes the nearest goal it knows to
be free (`_settle_contested_goal`). None of this changes
anything when every message arrives, so lockstep runs equal the batched rollout.
"""
from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from gpg_core.assignment.auction import RobotAuction, runs_auction
from gpg_core.assignment.custody import NO_CUSTODY, initial_custody, keeper_step, pair_outcome
from gpg_core.assignment.loss import GONE_AFTER_STEPS, LossWatch
from gpg_core.assignment.swaps import (NO_GOAL, UNKNOWN, held_goals, keeps_contested_goal, possible_listeners,
                                       proposals, replacement_goal, robot_candidates, swapped)

UNDO_STEPS = 5  # steps an open swap waits for word from its partner, proposing nothing meanwhile (0.5 s: five
# times the late messages seen). With 50 a pair whose answers were both lost stood locked for 5 s (the lab's
# 30-robot ring at 50 % loss: 0.900 covered at 40 s; with 10, covered at 1.69 x CAPT). Since the first round
# replays the last step's proposal, few records need more than a step: gpg-eval --loss 0.3 on the dense N = 100
# scenes, median 1.86 x CAPT with 10 steps, 1.79 with 5; with --copies 2, 1.55 with 10, 1.49 with 5 and with 3
SETTLE_AFTER_STEPS = 5  # steps a goal must stay held twice among neighbours before one holder yields it
GOALS_LEFT_KEPT = 8  # goals a robot remembers having held (the one it yields a goal for is often among them)
RUN_OUT_MEMORY_STEPS = 50  # steps a robot remembers the goals of a swap whose record ran out (UNDO_STEPS + the
# SETTLE_AFTER_STEPS of the contest it may leave, with room for the two to meet again)
CLAIM_STEPS = 3  # steps a spare keeps the orphan it took out of swaps, while the claims of other spares that took it
# may still come (gpg_core.assignment.loss: news spreads two hops a step). Uniform kill scenes, seeds 1-10: 2, 3
# and 4 steps a median 1.84 / 1.75 / 1.84 x CAPT, 2 / 2 / 3 scenes above 2 x; with none, 1.82 x, 3 above
HELD_MEMORY_STEPS = 20  # steps a goal heard held by any robot counts as taken for a yielding robot
HEARD_MEMORY_STEPS = max(UNDO_STEPS, GONE_AFTER_STEPS) + 2  # steps the goals and proposals heard are kept: a robot
# presumed gone is judged by its last swap, up to GONE_AFTER_STEPS (+ a step of listening) after it (kept 10,
# its swap answer was forgotten a step early and the goal it had given away declared free)


LOG = logging.getLogger(__name__)  # every change of the goal held, with its cause, at DEBUG (robot_agent's
# assignment_log writes them to a file per robot: how the goals lost over ROS were traced)


class StepMemory:
    """Values heard per (robot, step), kept by step so that forgetting the old steps costs nothing per entry."""

    def __init__(self):
        self._by_step: dict[int, dict[int, int]] = {}

    def set(self, robot: int, step: int, value: int, keep: bool = False) -> None:
        """Record `value` of `robot` at `step` (keep: only if none is recorded yet)."""
        values = self._by_step.setdefault(step, {})
        if not keep or robot not in values:
            values[robot] = value

    def get(self, robot: int, step: int, default=None):
        return self._by_step.get(step, {}).get(robot, default)

    def forget_before(self, step: int) -> None:
        for old in [s for s in self._by_step if s < step]:
            del self._by_step[old]


class SwapFields(NamedTuple):
    """The assignment's fields of one feature message (gpg_msgs_py.features carries them): the sender's goal
    (-1: none), its swap proposal (-1: none; in a first round, its proposal of the step before), its swap
    neighbours N_s, orphan goals it knows of with the step each one's holder was last heard ((goal, step), ...),
    orphans it knows to be taken with the step each was heard held (both at most loss.NEWS_SLOTS;
    gpg_core.assignment.loss), and the free goal it keeps in custody (-1: none; gpg_core.assignment.custody)."""

    goal: int
    proposal: int
    listed: list
    orphans: tuple = ()
    taken: tuple = ()
    kept: int = -1


class NoRobotAssignment:
    """Goal selection without an assignment (the paper's nearest goals): no fields to carry, no goal held."""

    goal = -1
    held = None
    open_partner = -1
    auctioning = False
    swap_neighbours = possible_listeners = ()

    def restart(self) -> None:
        pass

    def held_against(self, goal_count: int) -> None:
        return None

    def begin_step(self, step: int, positions: np.ndarray, goals: np.ndarray, neighbours: list[int]) -> None:
        self._neighbours = list(neighbours)

    def outgoing(self) -> SwapFields:
        return SwapFields(-1, -1, [])

    @property
    def listening(self) -> list[int]:
        return list(self._neighbours)

    def awaited(self) -> list[int]:
        return list(self._neighbours)

    def hear(self, *message) -> None:
        pass

    def absorb(self, swaps: dict) -> None:
        pass

    def finish(self) -> None:
        pass


class RobotSwapAssignment:
    """Robot `robot_id`'s goal in the swap assignment and everything it has heard about the others'.

    Args:
        config: the policy's ControllerConfig (swap graph, radii).
        robot_id: this robot's index in the swarm poses.
        rounds: exchange rounds per control step (the proposal rides from the second on).
        first_round: (layer, hop) of every step's first round, whose messages carry no proposal.
        await_listeners: wait in the first round for every robot that may list this one (lockstep: the run
            must equal gpg-eval); False in real time, where a listener late for it costs a swap, not the step.
    """

    _unconfirmed: tuple[int, int, int, int, bool, int, tuple[int, int]] | None  # see _finish_swap

    def __init__(self, config, robot_id: int, rounds: int, first_round: tuple[int, int], await_listeners: bool = True,
                 settle_layer: int = -1):
        if rounds < 2:
            raise ValueError(f"goal selection 'assigned' needs at least 2 exchange rounds per step to carry the "
                             f"goal swaps, this policy has {rounds} (a fully connected policy cannot run them)")
        self.config, self.robot_id, self.rounds = config, int(robot_id), rounds
        self._first_round, self.await_listeners = tuple(first_round), await_listeners
        self.settle_layer = settle_layer  # the layer number of settle rounds in messages (RobotController)
        self._step_offset = max(0, int(config.settle_rounds))  # swap step of control step k: k + this, so that
        # the W settle steps before it (k + offset - W ...) number from 0 up, whatever the policy's limit
        self.step = -1
        self.swap_neighbours: list[int] = []  # N_s(n): its own swap partners (swaps.SWAP_NEIGHBOURS)
        self.possible_listeners: list[int] = []  # robots that may list this one in their N_s (not in N(n), N_s(n))
        self._neighbours: list[int] = []
        self._listeners: list[int] = []  # those that do, from their first-round messages
        self._candidates: list[int] = []
        self._round, self._proposal = 0, -1
        self._last_proposal = (-1, -1)  # (step, the proposal this robot made in it): replayed next step
        self._step_begun = -1  # the step of the last begin_step
        self._neighbour_goals: dict[int, int] = {}
        self._neighbour_proposals: dict[int, int] = {}
        self._neighbour_lists: dict[int, list[int]] = {}  # candidate -> its N_s, heard in the first round
        self._occupants: list[int] = []  # sensed robots standing on this robot's goal (_robots_on_goal)
        self._goals_heard_now: dict[int, int] = {}  # every robot heard in this step's first round -> its goal
        self.restart()

    def restart(self) -> None:
        """Forget the goals held and seen (a new goal list): robot n holds goal n again, as gpg-eval restarts
        the assignment at a goal change."""
        self.held = np.array([[self.robot_id]], dtype=np.int64)  # [1, 1]: the goal the observation shows first
        self.kept: int | None = None  # the free goal kept in custody, set at the list's first step (begin_step)
        self._unconfirmed = None
        self._contested: tuple[int, int, int] | None = None  # (goal, step first and step last seen held twice)
        self._adopted = NO_GOAL  # the orphan this robot took as a spare (gpg_core.assignment.loss.adopt)
        self._adopted_at = -1  # the step it took it
        self._latest_goals: dict[int, tuple[tuple, int]] = {}  # robot -> ((step, (layer, hop)), goal)
        self._proposals_heard = StepMemory()  # (robot, step) -> its swap proposal then
        self.loss = LossWatch()  # robots presumed gone, the goals they left (gpg_core.assignment.loss)
        self._goals_heard = StepMemory()  # (robot, step) -> the goal it announced then
        self._my_swaps: dict[int, tuple[int, int]] = {}  # step -> (partner, the goal it took from this robot)
        self._control_step = 0  # the control step under way, numbered as a swap step (begin_step)
        self._run_out: dict[int, tuple[tuple[int, int], int]] = {}  # partner -> ((own goal, partner's goal)
        # before a swap whose record ran out unresolved, the step it did): `_goal_left_by_run_out_swap`
        self._recent_partners: dict[int, int] = {}  # partner -> the control step of the swap (as a swap step,
        # k + settle_rounds: settle steps take no time, so a partner of the settle counts from the list's first step)
        self._goals_left: list[int] = []  # goals this robot held before its present one, the latest last
        self._goal_before: dict[int, int] = {}  # robot -> the goal it announced before its latest one
        self._goal_at_begin = self.robot_id
        self.auction: RobotAuction | None = None
        self._auction_neighbours: list[int] = []

    @property
    def goal(self) -> int:
        """The goal this robot holds (-1: none)."""
        return int(self.held[0, 0])

    def held_against(self, goal_count: int) -> np.ndarray:
        """[1, 1] the goal this robot holds against a list of `goal_count` goals (robot n >= M: none, a spare),
        what its observation shows first."""
        self.held[...] = held_goals(self.held, goal_count)
        return self.held

    def swap_step(self, step: int, round_: tuple[int, int]) -> tuple[int, tuple[int, int]]:
        """(swap step, round) of a message of control step `step`, round (layer, hop). The assignment counts
        its own steps: control step k is swap step k + settle_rounds, and the settle steps that open a goal
        list number down from it: a settle round (layer `settle_layer`) of hop h comes (h + 1) // 2 swap steps
        before k (RobotController.settle_round), its first round when h is even. So every robot numbers a
        message alike without knowing W, and the step counts of the run (memory, timeouts) hold for settle
        steps too."""
        if round_[0] == self.settle_layer:
            hop = int(round_[1])
            first = self._first_round
            return int(step) + self._step_offset - (hop + 1) // 2, (first if hop % 2 == 0 else (first[0], first[1] + 1))
        return int(step) + self._step_offset, tuple(round_)

    def begin_step(self, step: int, positions: np.ndarray, goals: np.ndarray, neighbours: list[int],
                   settle_left: int = 0) -> None:
        """Start control step `step` from positions [1, N, 2] and goals [1, G, 2] (m) with graph neighbours
        N(n); with `settle_left` > 0, the settle step that many swap steps before it (gpg_core.assignment.settle)."""
        self.step = int(step) + self._step_offset - int(settle_left)
        self._positions, self._goals, self._neighbours = positions, goals, list(neighbours)
        if self.kept is None:
            self.kept = int(initial_custody(positions.shape[1], goals.shape[1])[self.robot_id])
        if self.goal != self._goal_at_begin:
            self._goals_left = (self._goals_left + [self._goal_at_begin])[-GOALS_LEFT_KEPT:]
            self._goal_at_begin = self.goal
        self._proposals_heard.forget_before(self.step - HEARD_MEMORY_STEPS)
        self._goals_heard.forget_before(self.step - HEARD_MEMORY_STEPS)
        self._my_swaps = {s: swap for s, swap in self._my_swaps.items() if self.step - s <= HEARD_MEMORY_STEPS}
        self._control_step = int(step) + self._step_offset  # this step's number, also while it settles
        self._run_out = {j: (pair, at) for j, (pair, at) in self._run_out.items()
                         if self.step - at <= RUN_OUT_MEMORY_STEPS}
        self._recent_partners = {j: at for j, at in self._recent_partners.items()
                                 if self._control_step - at <= GONE_AFTER_STEPS + 1}
        swap_graph = self.config.swap_graph(positions, rows=np.array([self.robot_id]))
        self.swap_neighbours = [int(j) for j in swap_graph.index[0, 0][swap_graph.weight[0, 0] > 0]]
        self.possible_listeners = [
            j for j in possible_listeners(self.robot_id, positions[0], self.config.swap_k, self.config.comm_radius,
                                          self.config.observation.sense_radius)
            if j not in self._neighbours and j not in self.swap_neighbours]
        self._occupants = self._robots_on_goal()
        self._listeners, self._candidates = [], []
        if self._round > 0:  # the last step's proposal, replayed in this step's first round
            self._last_proposal = (self._step_begun, self._proposal)
        self._step_begun = self.step
        self._round, self._proposal = 0, -1
        self._neighbour_goals, self._neighbour_proposals, self._neighbour_lists = {}, {}, {}
        self._neighbour_kept: dict[int, int] = {}

    def _robots_on_goal(self) -> list[int]:
        """Sensed robots that stand within hold_radius of this robot's goal: listened to, so that a goal
        held twice is settled with the robot on it even when that one is no swap candidate (in a crowd,
        1.4 m apart and outside each other's N_s, two holders of one goal never heard each other, and the
        second stood short of the goal for good: uniform-100-s1 at 30 % loss, 0.97 covered)."""
        goal = self.goal
        if not 0 <= goal < self._goals.shape[1]:
            return []
        positions = self._positions[0]
        near = np.linalg.norm(positions - self._goals[0, goal], axis=-1) <= self.config.observation.hold_radius
        near &= np.linalg.norm(positions - positions[self.robot_id], axis=-1) <= self.config.observation.sense_radius
        near[self.robot_id] = False
        return [int(j) for j in np.flatnonzero(near)]

    def outgoing(self) -> SwapFields:
        """The fields of this round's message. N_s(n) tells the robots it lists that they are its swap
        candidates (swaps.swap_candidates); the orphan spreads a gone robot's goal (gpg_core.assignment.loss)."""
        orphans, taken = self.loss.told(self.step * self.rounds + self._round, self.step)
        return SwapFields(self.goal, self._proposal if self._round >= 1 else self._replayed_proposal(),
                          list(self.swap_neighbours), orphans, taken,
                          NO_CUSTODY if self.kept is None else self.kept)

    def _replayed_proposal(self) -> int:
        """What the first round carries in the proposal field: this robot's proposal of the step before (-1:
        none, or it made none then). A partner that lost the second-round message learns from it whether
        the two swapped (`_resolve_pending_swap`): without it, a robot whose answer was lost waited UNDO_STEPS
        steps for a partner that had proposed another (uniform-100-s1, 9 % of messages lost: 12 % of
        robot-steps locked, 2.63 x CAPT against 1.44 x without loss)."""
        step, proposal = self._last_proposal
        return proposal if step == self.step - 1 else -1

    @property
    def open_partner(self) -> int:
        """The partner of a swap this robot has not seen completed (-1: none)."""
        return self._unconfirmed[0] if self._unconfirmed is not None else -1

    def _neighbours_and_partner(self) -> list[int]:
        partner = self.open_partner
        return self._neighbours + ([partner] if partner >= 0 and partner not in self._neighbours else [])

    @property
    def listening(self) -> list[int]:
        """Robots whose messages this robot takes in this step: the graph neighbours, its swap neighbours,
        the robots that may list it as one, an open swap's partner, and the partners of its swaps of the
        last GONE_AFTER_STEPS + 1 steps: a partner that dies right after a swap leaves the goal it took,
        which only this robot can name (the others did not hear both proposals); had it stopped listening
        when the two drove apart, no one would have freed that goal (110 robots / 100 goals, uniform seed
        2, 10 stopped: 0.99 covered)."""
        awaited = self._awaited_listening()
        recent = sorted(self._recent_partners, key=lambda j: (self._recent_partners[j], j))
        return awaited + [j for j in recent if j not in awaited]

    def _awaited_listening(self) -> list[int]:
        """`listening` less the recent partners: those are heard when their messages come, never waited for."""
        partner = self._neighbours_and_partner()[len(self._neighbours):]
        others = ([j for j in self.swap_neighbours if j not in self._neighbours] + self.possible_listeners + partner
                  + self._occupants)
        return self._neighbours + list(dict.fromkeys(others))

    def awaited(self) -> list[int]:
        """Robots whose message of the current round this robot needs: its graph neighbours; in the first
        round also the robots that may list it (their goals, and whether they do) and the partner of an
        open swap that is no neighbour now (its goal closes the swap); in the second the robot it proposed
        (its answer), neighbour or not. Never one presumed gone."""
        if self._round == 0:
            wanted = self._awaited_listening() if self.await_listeners else self._neighbours_and_partner()
        elif self._round == 1 and self._proposal >= 0 and self._proposal not in self._neighbours:
            wanted = self._neighbours + [self._proposal]
        else:
            wanted = list(self._neighbours)
        return [j for j in wanted if j not in self.loss.gone]

    def hear(self, sender: int, step: int, round_: tuple[int, int], goal: int, proposal: int, orphans=(),
             taken=()) -> None:
        """The swap fields of `sender`'s message of `step`, round (layer, hop), whenever that message
        came: late ones too, and those of robots that are no graph neighbour now. An open swap is
        closed from them (`_resolve_pending_swap`), so a late message is not lost: the partner's
        proposal of the swap's step, or its newest goal."""
        step, round_ = self.swap_step(step, round_)
        self.loss.heard(int(sender), int(step), int(goal), orphans, taken)
        self._goals_heard.set(int(sender), int(step), int(goal))
        order = (int(step), tuple(round_))
        latest_order, latest_goal = self._latest_goals.get(sender, ((-1, ()), -1))
        if order > latest_order:
            if latest_order[0] >= 0 and int(goal) != latest_goal:
                self._goal_before[int(sender)] = latest_goal
            self._latest_goals[sender] = (order, int(goal))
        if not 0 <= self.step - step <= HEARD_MEMORY_STEPS:
            return
        if tuple(round_) != self._first_round:
            self._proposals_heard.set(int(sender), int(step), int(proposal))
        else:  # a first round replays the sender's proposal of the step before
            self._proposals_heard.set(int(sender), int(step) - 1, int(proposal), keep=True)

    def absorb(self, swaps: dict) -> None:
        """This round's fields {robot id: SwapFields} of the robots `listening` that were heard (each also
        passed to `hear`)."""
        self._hear_swaps(swaps)
        self._round += 1

    def finish(self) -> None:
        """End of the step: the swap, if the two proposed each other."""
        self._finish_swap()

    @property
    def candidates(self) -> list[int]:
        """The swap candidates C(n) of the swap step under way (known from its first round on)."""
        return list(self._candidates)

    def start_auction(self, positions: np.ndarray, goals: np.ndarray, quiet_rounds: int) -> bool:
        """After the last settle step: open the auction (gpg_core.assignment.auction) on positions [1, N, 2] and
        goals [1, G, 2] (m) among the swap candidates of that step; False when it runs none (runs_auction)."""
        if not runs_auction(self.config.auction_rounds, goals.shape[1]):
            return False
        self.auction = RobotAuction(self.robot_id, positions[0, self.robot_id], goals[0], self.goal,
                                    NO_CUSTODY if self.kept is None else self.kept, self.config.comm_radius,
                                    positions.shape[1], quiet_rounds, self.config.auction_rounds)
        self._auction_neighbours = [j for j in self._candidates if j not in self.loss.gone]
        return True

    @property
    def auctioning(self) -> bool:
        """True while the auction runs (its rounds come before the step's filter rounds)."""
        return self.auction is not None

    def auction_awaited(self) -> list[int]:
        """The robots whose auction message of the round this robot needs: its auction neighbours."""
        return list(self._auction_neighbours)

    def hear_auction(self, received: dict) -> None:
        """One auction round from the messages heard in it ({robot id: vector}); the last closes the auction
        with the goals it leaves: held, and the free goal kept (auction.AuctionTables.custody_after)."""
        self.auction.hear([received[j] for j in self._auction_neighbours if j in received])
        if self.auction.done:
            goal, self.kept = self.auction.result()
            before, self.held[0, 0] = self.goal, goal
            self.auction = None
            self._log_change("won in the auction", before)

    def _log_change(self, cause: str, before: int, *cause_args) -> None:
        """Log a change of the goal held from `before` (LOG, DEBUG): its cause (`cause % cause_args`), and what
        this robot knows then of open swaps and lost robots; the record's `robot` is this robot's id."""
        if self.goal != before and LOG.isEnabledFor(logging.DEBUG):
            LOG.debug("step %d robot %d: goal %d -> %d: " + cause + " (open swap %s, gone %s, orphans %s)", self.step,
                      self.robot_id, before, self.goal, *cause_args, self._unconfirmed, sorted(self.loss.gone),
                      dict(self.loss.orphans), extra={"robot": self.robot_id})

    def _hear_swaps(self, swaps: dict[int, tuple]) -> None:
        """First round: the candidates C(n) (swap neighbours, and the robots whose list names this one), their
        goals, this robot's proposal; second round: the candidates' proposals."""
        goal_count = self._goals.shape[1]
        if self._round == 0:
            self._listeners = [j for j, fields in swaps.items()
                               if j not in self.swap_neighbours and self.robot_id in fields[2]]
            self._candidates = robot_candidates(self.robot_id, self._positions[0], self.swap_neighbours,
                                                self._listeners)
            self._neighbour_goals = {j: int(swaps[j][0]) for j in self._candidates
                                     if j in swaps and NO_GOAL <= swaps[j][0] < goal_count}
            self._neighbour_lists = {j: [int(k) for k in swaps[j][2]] for j in self._neighbour_goals}
            self._neighbour_kept = {j: int(swaps[j][5]) if len(swaps[j]) > 5 else NO_CUSTODY
                                    for j in self._neighbour_goals}
            self._goals_heard_now = {j: int(fields[0]) for j, fields in swaps.items() if 0 <= fields[0] < goal_count}
            announced = self.goal
            self.loss.listen(self.step, self.listening, self._goal_left_by)
            before = self.goal
            locked = self._resolve_pending_swap()
            self._log_change("completed a one-sided swap", before)
            if self.goal == self._adopted >= 0 and not locked and self.loss.outclaimed(self.goal):
                self.held[0, 0] = NO_GOAL  # a nearer spare took this orphan too: it holds it, this one stands by
                self._log_change("yielded an orphan to a nearer spare", before)
                before = NO_GOAL
            if before == NO_GOAL:  # a spare takes a goal whose holder is gone; not while a swap of its own is
                # open: the holder it proposed to may have handed it that goal (a spare that took an orphan first
                # dropped the swap, and the goal handed over had no holder for good)
                self._adopted = NO_GOAL
                if self.goal == NO_GOAL and not locked:
                    spares = [j for j, g in self._neighbour_goals.items() if g == NO_GOAL and j not in self.loss.gone]
                    self.held[0, 0] = self.loss.adopt(self._positions[0, self.robot_id], self._goals[0], self.step,
                                                      self._positions[0, spares], self.robot_id)
                    self._adopted = self.goal
                    self._adopted_at = self.step
                    self._log_change("adopted an orphan", NO_GOAL)
            before = self.goal
            contested = self._settle_contested_goal()
            self._log_change("yielded a goal held twice", before)
            claiming = self.goal == self._adopted >= 0 and self.step - self._adopted_at < CLAIM_STEPS
            if self.goal != announced or locked or contested or claiming:  # neighbours heard the old goal, a
                # swap is still open, the goal is held twice, or it is an orphan just taken whose claims may still
                # come: it stays where it is until settled (traded on, it wandered from robot to robot, and no
                # holder heard the rival for SETTLE_AFTER_STEPS steps in a row)
                self._proposal = -1
                return
            self._proposal = self._best_proposal()
        elif self._round == 1:
            self._neighbour_proposals = {j: int(fields[1]) for j, fields in swaps.items() if j in self._candidates}

    def _best_proposal(self) -> int:
        """The candidate this robot would trade goals with, from the goals and swap neighbour lists heard this
        step (-1: none): its partner in the greedy matching of the swaps among its candidates
        (swaps.proposals)."""
        if not self._candidates:
            return -1
        num_robots = self._positions.shape[1]
        held = np.full((1, num_robots), UNKNOWN, dtype=np.int64)
        for j, g in self._neighbour_goals.items():
            held[0, j] = g
        held[0, self.robot_id] = held_goals(np.array(self.goal), self._goals.shape[1])
        kept = np.full((1, num_robots), NO_CUSTODY, dtype=np.int64)
        for j, g in self._neighbour_kept.items():
            kept[0, j] = g
        kept[0, self.robot_id] = self.kept
        lists = dict(self._neighbour_lists)
        lists[self.robot_id] = self.swap_neighbours
        width = max(1, max(len(names) for names in lists.values()))
        listed = np.zeros((1, num_robots, width), dtype=np.int64)
        listed_valid = np.zeros((1, num_robots, width), dtype=bool)
        for j, names in lists.items():
            listed[0, j, :len(names)], listed_valid[0, j, :len(names)] = names, True
        candidates = np.array(self._candidates, dtype=np.int64)[None, None]
        return int(proposals(self._positions, self._goals, held, candidates, np.ones_like(candidates, dtype=bool),
                             listed, listed_valid, rows=np.array([self.robot_id]),
                             min_gain=self.config.swap_min_gain, kept=kept)[0, 0])

    def _resolve_pending_swap(self) -> bool:
        """Close the swap of an earlier step that may be one-sided, from the partner's goal heard now.
        Returns True while it stays open (no new proposal then: a robot that traded the goal on
        before its partner completed would leave that goal with two holders). The partner is
        listened to (`listening`, `awaited`) until the swap closes, neighbour or not.

        What this robot heard of the partner comes from any message (`hear`: this step's first round,
        or a late or early one): its proposal of the swap's step, or else its newest goal announced
        after that step.

        Record (partner, own goal before, partner's goal before, steps waited, swapped, step, outcome: the
        goal and the kept goal this robot has once the swap is mutual):
        - swapped (this robot took the partner's goal): done once the partner holds another goal
          than that one; while it still holds it, the partner has yet to complete: wait;
        - not swapped (proposed, partner's answer not heard in time): the answer arriving late
          decides as it would have on time (the partner decides from the same two proposals):
          it proposed this robot, so complete (take the outcome), or it did not: done.
          Without it, the partner holding this robot's old goal means it swapped, so complete;
          the partner still holding its own means nothing yet (it may itself be waiting for this
          robot's proposal, and complete once that arrives): wait.
        Without a decision the record waits UNDO_STEPS steps, then closes as it stands."""
        if self._unconfirmed is None:
            return False
        partner, before, partner_before, waited, took, made, outcome = self._unconfirmed
        answer = self._proposals_heard.get(partner, made)
        if not took and answer is not None:  # the partner's proposal of that step came after all: the two
            if answer == self.robot_id and self.goal == before:  # proposals decide the swap on both sides
                self.held[0, 0], self.kept = outcome  # taken: now wait, as a robot that swapped does, until
                self._unconfirmed = (partner, before, partner_before, 0, True, made, outcome)  # the partner leaves it
                return True  # (trading it on at once left the partner, still waiting, holding it too)
            self._unconfirmed = None
            return False
        (announced_step, _), heard = self._latest_goals.get(partner, ((-1, ()), None))
        # the partner heard holding this robot's old goal at any step since: it swapped (this robot held that
        # goal all along, so no one else could have handed it on)
        took_mine = any(self._goals_heard.get(partner, s) == before for s in range(made + 1, self.step + 1))
        if announced_step <= made:
            heard = None  # nothing the partner said after the swap's step yet
        waiting = (partner, before, partner_before, waited + 1, took, made, outcome) if waited + 1 < UNDO_STEPS else None
        if heard is None:
            return self._wait_for_partner(waiting, partner, (before, partner_before))
        if took:
            if heard == partner_before and self.goal == partner_before:
                return self._wait_for_partner(waiting, partner, (before, partner_before))
        elif (heard == before or took_mine) and self.goal == before:
            self.held[0, 0], self.kept = outcome
        elif self.goal == before:  # the partner still holds its own goal: it may be waiting for this
            return self._wait_for_partner(waiting, partner, (before, partner_before))  # robot's proposal
        self._unconfirmed = None
        return False

    def _wait_for_partner(self, waiting, partner: int, pair: tuple[int, int]) -> bool:
        """Keep the open swap's record `waiting`, or, None, close it as it stands (UNDO_STEPS without a
        decision), remembering the swap's two goals `pair` in `_run_out` (the partner may yet have swapped:
        then one of them is held twice and the other by no one). True while it stays open."""
        if waiting is None:
            self._run_out[partner] = (pair, self.step)
        self._unconfirmed = waiting
        return waiting is not None

    def _settle_contested_goal(self) -> bool:
        """Robots heard holding this robot's goal too (after lost messages, past an open swap's record; or two
        spares that took one orphan) for SETTLE_AFTER_STEPS steps (a swap left one-sided by a late
        message is completed sooner, and settling it instead moved the second holder to a goal held by a
        robot it had not heard: 64 steps with a goal held twice where completion takes 1-3; a step in which
        the rival is not heard does not restart the count, SETTLE_AFTER_STEPS such steps do): the one nearest
        the goal keeps it (gpg_core.assignment.swaps.keeps_contested_goal); the others, with more robots than
        goals, become spares; with more goals, one that keeps a free goal takes it (gpg_core.assignment.custody);
        else they take the nearest of the goals they or the rivals held before that no robot is heard holding
        or keeping (the free one a one-sided swap leaves), or failing that the nearest goal they know to be free
        (no robot heard in the last HELD_MEMORY_STEPS steps holds it, no candidate keeps it). Before kept goals
        counted, a robot yielding a goal took a kept one, whose keeper took it back later, and a goal held twice
        wandered from goal to goal (100 robots / 120 goals, gaussian seed 51, gpg-eval --loss 0.3: the last goal
        covered at 8.1 x CAPT). Settled at once instead by a spare that took an orphan (`_adopted`) and hears it
        held already (no swap of its own made it a second holder), and on links that have lost nothing
        (LossWatch.links_clean: no swap can be one-sided, so two spares that took one orphan are the cause).
        Every robot heard counts as a rival, not only swap candidates: two holders of one orphan, each some way
        from it, were neither's candidates and traded it on from robot to robot (110 robots / 100 goals,
        uniform seed 4, ten stopped: held twice for 0.8 s). A robot heard on another goal since its first-round
        message (in real time a later round's message may come first) is no rival: it left the goal, and
        yielding to it left the goal with no holder (33 robots / 30 goals over ROS: the rival had completed a
        swap off it in that round). Returns True while this robot holds a goal it
        hears held twice and keeps it for now: it proposes no swap then (`_hear_swaps`), so that the goal
        stays with the two that settle it."""
        goal = self.goal
        open_partner = self._unconfirmed[0] if self._unconfirmed is not None else -1
        rivals = [j for j, g in self._goals_heard_now.items() if g == goal and j != open_partner
                  and self._latest_goals.get(j, ((-1, ()), g))[1] == goal]  # not since heard on another goal
        if self._contested is not None and (self._contested[0] != goal
                                            or self.step - self._contested[2] > SETTLE_AFTER_STEPS):
            self._contested = None  # another goal now, or no rival heard on it for SETTLE_AFTER_STEPS steps
        if goal < 0 or not rivals:
            return False
        first = self._contested[1] if self._contested is not None else self.step
        self._contested = (goal, first, self.step)
        if self.step - first < SETTLE_AFTER_STEPS and goal != self._adopted and not self.loss.links_clean:
            return True
        self._contested = None
        positions, goals = self._positions[0], self._goals[0]
        own_xy = positions[self.robot_id]
        if keeps_contested_goal(self.robot_id, own_xy, rivals, positions[rivals], goals[goal]):
            return True
        held = (set(self._neighbour_goals.values()) | set(self._neighbour_kept.values())
                | {g for (order, g) in self._latest_goals.values() if self.step - order[0] <= HELD_MEMORY_STEPS})
        if len(positions) > len(goals):  # robots to spare: the yielding one becomes a spare, unless the goal is
            self.held[0, 0] = self._goal_left_by_run_out_swap(goal, rivals, held)  # held twice after a swap
            return False  # with a rival that ran out unresolved: then it takes the swap's other goal
        if self.kept is not None and self.kept >= 0:  # goals to spare: take the free goal it keeps
            self.held[0, 0], self.kept = self.kept, NO_CUSTODY
            return False
        sensed = np.linalg.norm(positions - own_xy, axis=-1) <= self.config.observation.sense_radius
        sensed[self.robot_id] = False
        left = [g for g in self._goals_left + [self._goal_before.get(j, -1) for j in rivals]
                if 0 <= g < len(goals) and g != goal and g not in held and len(goals) == len(positions)]
        if left:  # a goal held twice leaves one free, most likely one of those the two held before (a swap
            # left one-sided: the goal the taker gave up): take the nearest such. The nearest goal not heard
            # held instead was often held by a robot out of earshot, and the duplicate wandered from goal to
            # goal (clusters-100-s0 at 30 % loss: 0.99 covered in 60 s)
            self.held[0, 0] = self._nearest_goal(left)
            return False
        self.held[0, 0] = replacement_goal(own_xy, goals, held, positions[sensed],
                                                      self.config.observation.hold_radius)
        return False

    def _unresolved_swap_goals(self, robot: int) -> tuple[int, int] | None:
        """(own goal, partner's goal) before a swap with `robot` not known to be complete on both sides: an
        open record's, or one that ran out (`_run_out`); None without one. A partner announcing this
        robot's present goal when last heard after such a swap either never took the goal this robot gave it
        (this robot swapped alone) or took this robot's and left its own (it swapped alone): either way the
        pair's other goal has no holder, and once the partner is presumed gone that goal is the orphan
        (`_goal_left_by`)."""
        if self._unconfirmed is not None and self._unconfirmed[0] == robot:
            return self._unconfirmed[1], self._unconfirmed[2]
        return self._run_out[robot][0] if robot in self._run_out else None

    def _goal_left_by_run_out_swap(self, goal: int, rivals: list[int], held: set[int]) -> int:
        """The goal a robot yielding `goal` takes with robots to spare: of the swaps with `rivals` whose
        records ran out unresolved (`_run_out`), the nearest goal other than `goal` that no robot is heard
        holding (`held`); NO_GOAL, a spare, without one. Such a swap made one-sided leaves one of its two goals
        held twice and the other by no one, and both its robots know the pair: whichever yields takes the
        other, and no goal is left without a holder (33 robots / 30 goals over ROS, 3 stopped: an agent whose
        step took 1.4 s swapped after its partner had given up waiting; the partner, yielding the goal both
        then held, stood by as a spare, and the swap's other goal stayed uncovered to the end in 2 runs of 3)."""
        pairs = [self._unresolved_swap_goals(j) for j in rivals]  # an open record's partner is no rival: run-outs
        free = {g for pair in pairs if pair is not None for g in pair
                if 0 <= g < self._goals.shape[1] and g != goal and g not in held}
        return self._nearest_goal(free) if free else NO_GOAL

    def _nearest_goal(self, candidates) -> int:
        """Of the goal indices `candidates`, the one nearest to this robot (ties: the lower index)."""
        goals, own_xy = self._goals[0], self._positions[0, self.robot_id]
        return min(candidates, key=lambda g: (float(np.linalg.norm(goals[g] - own_xy)), g))

    def _goal_left_by(self, robot: int) -> tuple[int, int] | None:
        """(goal robot `robot` held after the last step it was heard in, that step; (robot, -1) for one never
        heard, which holds its starting goal), or None where its swap of that step is not known: it kept the
        goal it announced unless it proposed a robot that proposed it (then it took that robot's goal); only
        the partner may know an answer this robot did not hear."""
        (step, _), goal = self._latest_goals.get(robot, ((-1, ()), -1))
        if step < 0:  # never heard: it holds the goal it started with (robot n: goal n), unless it is a spare
            return (robot, -1) if robot < self._goals.shape[1] else None
        pair = self._unresolved_swap_goals(robot)
        if pair is not None and goal == self.goal and goal in pair:  # a swap with it left one-sided: it last
            return (pair[1] if goal == pair[0] else pair[0]), step  # held this robot's goal, so it left the other
        proposal = self._proposals_heard.get(robot, step, -1)
        if proposal < 0:
            return goal, step
        if proposal == self.robot_id:  # this robot's partner: it knows whether the two swapped
            partner, taken = self._my_swaps.get(step, (-1, -1))
            return (taken, step) if partner == robot else (goal, step)
        answer = self._proposals_heard.get(proposal, step)
        if answer is None:
            return None
        return (self._goals_heard.get(proposal, step, -1), step) if answer == robot else (goal, step)

    def _finish_swap(self) -> None:
        """Swap with the partner when the two proposed each other. A swap not known to be mutual on
        both sides (this robot swapped, or proposed without hearing its partner's answer) stays open:
        (partner, own goal before, partner's goal before, steps waited, swapped, step, (goal, kept) this robot
        has if the swap is mutual)."""
        partner = self._proposal
        partner_goal = self._neighbour_goals.get(partner, UNKNOWN)
        if partner < 0 or partner_goal == UNKNOWN:
            self._keeper_step()
            return
        answered = partner in self._neighbour_proposals
        before = self.goal
        outcome, partner_takes = self._swap_outcome(partner, partner_goal)
        if swapped(before, self.robot_id, partner, partner_goal, self._neighbour_proposals.get(partner, -1)) != before:
            self.held[0, 0], self.kept = outcome  # mutual (a pool's outcome may leave this robot its goal)
        self._log_change("swapped with robot %d", before, partner)
        if self.goal != before:
            self._my_swaps[self.step] = (partner, before if partner_takes is None else partner_takes)
            self._recent_partners.pop(partner, None)
            self._recent_partners[partner] = self._control_step
        if self.goal != before or not answered:
            self._unconfirmed = (partner, before, partner_goal, 0, self.goal != before, self.step, outcome)
        if answered:
            self._keeper_step()

    def _swap_outcome(self, partner: int, partner_goal: int) -> tuple[tuple[int, int], int | None]:
        """((goal, kept) this robot has after a mutual swap with `partner`, the goal the partner takes then, or
        None for a plain trade of held goals): both holding goals and one keeping a free goal, the pair's pool
        decides (gpg_core.assignment.custody.pair_outcome), else the two trade what they hold."""
        partner_kept = self._neighbour_kept.get(partner, NO_CUSTODY)
        if self.goal < 0 or partner_goal < 0 or (self.kept < 0 and partner_kept < 0):
            return (partner_goal, self.kept), None
        positions = self._positions[0]
        goal, partner_takes, kept, _ = pair_outcome(
            np.array([self.robot_id]), np.array([partner]), positions[[self.robot_id]], positions[[partner]],
            self._goals, np.array([self.goal]), np.array([partner_goal]), np.array([self.kept]),
            np.array([partner_kept]), self.config.swap_min_gain)
        return (int(goal[0]), int(kept[0])), int(partner_takes[0])

    def _keeper_step(self) -> None:
        """After the step's swap: trade the held goal for the one kept when that is nearer
        (gpg_core.assignment.custody.keeper_step)."""
        if self.kept is None or self.kept < 0:
            return
        held, kept = keeper_step(self._positions[0, [self.robot_id]], self._goals[0], self.held[0], np.array([self.kept]),
                                 self.config.swap_min_gain)
        self.held[0, 0], self.kept = int(held[0]), int(kept[0])
