"""One robot's controller: what `robot_agent` runs each control step, ROS-free.

A step of robot n, given what it senses (the swarm poses, of which it uses
only those within its sensing radius, its own velocity, the goal list and the
obstacles):

1. `begin_step`: observation x_n (with its goal memory), its graph
   neighbours N(n) and its row of S, and the first exchange round;
2. for each round: send `outgoing()` to the robots that listen to it, hear
   the vectors of N(n) and `absorb` them (see graph_filter.LocalFilterPass;
   a neighbour not heard by the deadline is left out and counted);
3. `finish_step`: the mean action through the safety filter -> command
   (velocity m/s for the single integrator, acceleration m/s^2 for the
   point mass).

With goal selection `assigned` (gpg_core.goal_swap) every message also
carries the sender's goal, its swap neighbours N_s, an orphan goal it knows of
(gpg_core.robot_loss) and, from the second round on, its swap proposal
(`outgoing_swap()`): the first round tells this robot the goals of its swap
candidates C(n) (its swap neighbours and the robots that list it), from which it
makes its own proposal; the second brings theirs, and a mutual pair swaps in
`finish_step`. A spare (more robots than goals) holds none and takes a goal
handed to it, or an orphan left by a robot presumed gone. A lost second-round message can make a swap
one-sided: robot a heard b's proposal and took b's goal, b did not hear a's and
kept its own. Such a swap is completed, never undone (`_resolve_pending_swap`):
each of the two keeps a pending record, listens to its partner (neighbour or
not) and proposes no other swap until the record closes; b closes it when a's
proposal of that step arrives after all (late messages count, `hear`), or when
it sees a hold b's old goal, and then takes a's old goal; a, seeing b still
hold it, waits for that. Goals held twice for other
reasons (a record that ran out after UNDO_STEPS steps unheard) are settled
between neighbours: the one nearer the goal keeps it and the other becomes a
spare (more robots than goals) or takes the nearest goal it knows to be free
(`_settle_contested_goal`). None of this
changes anything when every message arrives, so lockstep runs equal the
batched rollout.

With every neighbour heard, the commands equal those of the centralised
`ControllerConfig.control_step` with `Policy.act` of gpg-eval (float64, same
operations per row), which is what makes a lockstep ROS run reproduce the
gpg-eval rollout.
"""
from __future__ import annotations

import numpy as np

from gpg_core.braking import velocities_from_positions
from gpg_core.goal_swap import (NO_GOAL, UNKNOWN, held_goals, keeps_contested_goal, possible_listeners, proposals,
                                replacement_goal, robot_candidates, swapped)
from gpg_core.graph_filter import LocalFilterPass
from gpg_core.observation import empty_goal_memory
from gpg_core.policy_folder import Policy, PolicyError
from gpg_core.robot_loss import GONE_AFTER_STEPS, LossWatch


UNDO_STEPS = 10  # steps an open swap waits for word from its partner, proposing nothing meanwhile (1 s: ten
# times the late messages seen; with 50 a pair whose answers were both lost stood locked for 5 s; the lab's
# 30-robot ring at 50 % loss, one run each: 50 steps, 0.900 covered at 40 s; 10 steps, covered at 1.69 x CAPT)
SETTLE_AFTER_STEPS = 5  # steps a goal must stay held twice among neighbours before one holder yields it
HELD_MEMORY_STEPS = 20  # steps a goal heard held by any robot counts as taken for a yielding robot
HEARD_MEMORY_STEPS = max(UNDO_STEPS, GONE_AFTER_STEPS) + 2  # steps the goals and proposals heard are kept: a robot
# presumed gone is judged by its last swap, up to GONE_AFTER_STEPS (+ a step of listening) after it (kept 10,
# its swap answer was forgotten a step early and the goal it had given away declared free)


class RobotController:
    """Robot `robot_id`'s share of the policy and of the safety filter.

    Args:
        policy: the trained policy.
        robot_id: this robot's index in the swarm poses.
        robot_radius: radius the safety filter protects, m (default the policy's).
        approach_gain: share of the gap the final approach closes per step (gpg_core.docking); 1, as
            in gpg-eval, unless the robot acts on positions a step old (asynchronous runs: 0.5).
        await_listeners: wait in the first round for every robot that may list this one (lockstep: all
            messages come, and the run must equal gpg-eval); False in real time, where a round waits for
            the graph neighbours only and a listener's message late for it costs a swap, not the step.
    """

    _unconfirmed: tuple[int, int, int, int, bool, int] | None  # see _finish_swap

    def __init__(self, policy: Policy, robot_id: int, robot_radius: float | None = None,
                 approach_gain: float = 1.0, await_listeners: bool = True):
        self.policy = policy
        self.await_listeners = await_listeners
        self.approach_gain = approach_gain
        self.config = policy.config
        self.robot_id = int(robot_id)
        self.robot_radius = self.config.robot_radius if robot_radius is None else float(robot_radius)
        self.reset_assignment()
        self.swaps_goals = self.config.observation.goal_selection == "assigned"
        if self.swaps_goals and self.rounds < 2:
            raise PolicyError(f"goal selection 'assigned' needs at least 2 exchange rounds per step to carry the "
                              f"goal swaps, this policy has {self.rounds} (a fully connected policy cannot run them)")
        self.neighbours: list[int] = []
        self.swap_neighbours: list[int] = []  # N_s(n): its own swap partners (goal_swap.SWAP_NEIGHBOURS)
        self.possible_listeners: list[int] = []  # robots that may list this one in their N_s (not in N(n), N_s(n))
        self._listeners: list[int] = []  # those that do, from their first-round messages
        self._round = 0
        self._proposal = -1
        self._neighbour_goals: dict[int, int] = {}
        self._neighbour_proposals: dict[int, int] = {}
        self._pass: LocalFilterPass | None = None
        self._state = None
        self._observation = None
        self._previous_poses: tuple[float | None, np.ndarray] | None = None
        self.step = -1
        # (layer, hop) of every step's first exchange round, whose messages carry no swap proposal yet
        self._first_round = LocalFilterPass(policy.weights, np.zeros(policy.weights.input_size), {}).current_round

    def reset_assignment(self) -> None:
        """Forget the goals held and seen (a new goal list): robot n holds goal n again, as gpg-eval
        restarts the assignment at a goal change."""
        self.memory = empty_goal_memory(self.config.observation, 1, 1, rows=np.array([self.robot_id]))
        self._unconfirmed = None
        self._contested: tuple[int, int] | None = None  # (goal, step it was first seen held twice)
        self._latest_goals: dict[int, tuple[tuple, int]] = {}  # robot -> ((step, (layer, hop)), goal)
        self._proposals_heard: dict[tuple[int, int], int] = {}  # (robot, step) -> its swap proposal then
        self.loss = LossWatch()  # robots presumed gone, the goals they left (gpg_core.robot_loss)
        self._goals_heard: dict[tuple[int, int], int] = {}  # (robot, step) -> the goal it announced then
        self._my_swaps: dict[int, tuple[int, int]] = {}  # step -> (partner, the goal it took from this robot)

    @property
    def rounds(self) -> int:
        """Exchange rounds per control step (sum over layers of taps - 1)."""
        return self.policy.weights.exchange_rounds

    def begin_step(self, positions: np.ndarray, velocity: np.ndarray, goals: np.ndarray,
                   obstacles: np.ndarray | None = None, stamp: float | None = None,
                   step: int | None = None) -> list[int]:
        """Start a control step; returns the neighbour ids N(n) whose vectors this robot needs.

        Args:
            positions: [N, 2] swarm positions, m, row `robot_id` = this robot.
            velocity: [2] own velocity, m/s.
            goals: [G, 2] goal list, m.
            obstacles: [M, 3] disks (x, y, r), m, or None.
            stamp: time of `positions`, s. The point mass's safety filter needs the
                other robots' velocities: they are the differences of consecutive
                poses (zero until two have been seen).
            step: the step number k all robots acting on these poses share (default: the last + 1).
        """
        self.step = self.step + 1 if step is None else int(step)
        positions = np.asarray(positions, dtype=np.float64)[None]
        velocities = self._sensed_velocities(positions, stamp)
        velocities[0, self.robot_id] = velocity
        goals = np.asarray(goals, dtype=np.float64)[None]
        self.memory.assigned[...] = held_goals(self.memory.assigned, goals.shape[1])  # robot n >= M: a spare
        obstacles = np.zeros((1, 0, 3)) if obstacles is None else np.asarray(obstacles, dtype=np.float64).reshape(1, -1, 3)
        rows = np.array([self.robot_id])
        observation, shift = self.config.observe(positions, velocities, goals, obstacles, rows=rows, memory=self.memory)
        valid = shift.weight[0, 0] > 0
        self.neighbours = [int(j) for j in shift.index[0, 0][valid]]
        weights = {int(j): float(w) for j, w in zip(shift.index[0, 0][valid], shift.weight[0, 0][valid])}
        self._pass = LocalFilterPass(self.policy.weights, observation[0, 0], weights)
        self._proposals_heard = {key: p for key, p in self._proposals_heard.items()
                                 if self.step - key[1] <= HEARD_MEMORY_STEPS}
        self._goals_heard = {key: g for key, g in self._goals_heard.items()
                             if self.step - key[1] <= HEARD_MEMORY_STEPS}
        self._my_swaps = {s: swap for s, swap in self._my_swaps.items() if self.step - s <= HEARD_MEMORY_STEPS}
        self._observation = observation
        self._state = (positions, velocities, obstacles)
        self._goals = goals
        self.swap_neighbours, self.possible_listeners = [], []
        if self.swaps_goals:
            swap_graph = self.config.swap_graph(positions, rows=rows)
            self.swap_neighbours = [int(j) for j in swap_graph.index[0, 0][swap_graph.weight[0, 0] > 0]]
            self.possible_listeners = [
                j for j in possible_listeners(self.robot_id, positions[0], self.config.swap_k, self.config.comm_radius,
                                              self.config.observation.sense_radius)
                if j not in weights and j not in self.swap_neighbours]
        self._listeners, self._candidates = [], []
        self._round, self._proposal = 0, -1
        self._neighbour_goals, self._neighbour_proposals = {}, {}
        return list(self.neighbours)

    @property
    def goal(self) -> int:
        """The goal this robot holds in the swap assignment (-1: none, or not goal selection `assigned`)."""
        return int(self.memory.assigned[0, 0]) if self.swaps_goals else -1

    def outgoing_swap(self) -> tuple[int, int, list[int], int, int]:
        """(own goal, swap proposal, own swap neighbours N_s(n), an orphan goal, the step its holder was last
        heard) sent with this round's vector; -1 for none / not yet known. N_s(n) tells the robots it lists
        that they are its swap candidates (goal_swap.swap_candidates); the orphan spreads a gone robot's goal
        (gpg_core.robot_loss)."""
        orphan, since = self.loss.told(self.step * self.rounds + self._round)  # a message count: each round's its own
        return self.goal, (self._proposal if self._round >= 1 else -1), list(self.swap_neighbours), orphan, since

    def _sensed_velocities(self, positions: np.ndarray, stamp: float | None) -> np.ndarray:
        """[1, N, 2] velocities of the other robots from the last two poses, m/s (only the
        point mass's safety filter uses them; zeros otherwise or until two poses are known). The
        same poses again (a step on the newest poses when a frame was lost) keep the last estimate."""
        previous = self._previous_poses
        if previous is not None and stamp is not None and previous[0] == stamp and previous[1].shape == positions.shape:
            return self._previous_velocities.copy()
        self._previous_poses = (stamp, positions)
        known = (self.config.dynamics.kind == "double_integrator" and previous is not None and stamp is not None
                 and previous[0] is not None and previous[1].shape == positions.shape and stamp > previous[0])
        velocities = (velocities_from_positions(previous[1], positions, stamp - previous[0]) if known
                      else np.zeros_like(positions))
        self._previous_velocities = velocities
        return velocities.copy()

    @property
    def exchanging(self) -> bool:
        """True while exchange rounds remain in this step."""
        return self._pass is not None and not self._pass.done

    @property
    def current_round(self) -> tuple[int, int]:
        """(layer, hop) of the next exchange round."""
        return self._pass.current_round

    def outgoing(self) -> np.ndarray:
        """The vector this robot sends for the current round."""
        return self._pass.outgoing()

    @property
    def open_partner(self) -> int:
        """The partner of a swap this robot has not seen completed (-1: none)."""
        return self._unconfirmed[0] if self._unconfirmed is not None else -1

    @property
    def awaited(self) -> list[int]:
        """Robots whose message of the current round this robot needs: its graph neighbours; in the first
        round also the robots that may list it (their goals, and whether they do) and the partner of an
        open swap that is no neighbour now (its goal closes the swap); in the second the robot it proposed
        (its answer), neighbour or not."""
        if self._pass is None or self._pass.done:
            return list(self.neighbours)
        if self._round == 0:
            wanted = self.listening if self.await_listeners else self._neighbours_and_partner()
        elif self._round == 1 and self._proposal >= 0 and self._proposal not in self.neighbours:
            wanted = self.neighbours + [self._proposal]
        else:
            wanted = list(self.neighbours)
        return [j for j in wanted if j not in self.loss.gone]  # no wait for a robot presumed gone

    def _neighbours_and_partner(self) -> list[int]:
        partner = self.open_partner
        return self.neighbours + ([partner] if partner >= 0 and partner not in self.neighbours else [])

    @property
    def listening(self) -> list[int]:
        """Robots whose messages this robot takes in this step: the graph neighbours, its swap neighbours,
        the robots that may list it as one and an open swap's partner."""
        partner = self._neighbours_and_partner()[len(self.neighbours):]
        others = [j for j in self.swap_neighbours if j not in self.neighbours] + self.possible_listeners + partner
        return self.neighbours + list(dict.fromkeys(others))

    def absorb(self, received: dict[int, np.ndarray], swaps: dict[int, tuple] | None = None) -> list[int]:
        """Hear the current round: {neighbour id: vector} and, for goal swaps, {robot id: (goal,
        proposal, neighbours)} as their `outgoing_swap()` gave them (of the robots `listening`);
        returns the graph neighbours that were missed."""
        missed = [j for j in self.neighbours if j not in received]
        swaps = swaps or {}
        for j, (goal, proposal, _, orphan, since) in swaps.items():
            self.hear(j, self.step, self.current_round, goal, proposal, orphan, since)
        self._pass.absorb({j: v for j, v in received.items() if j in self._pass.neighbour_weights})
        if self.swaps_goals:
            self._hear_swaps(swaps)
        self._round += 1
        return missed

    def hear(self, sender: int, step: int, round_: tuple[int, int], goal: int, proposal: int, orphan: int = -1,
             orphan_since: int = -1) -> None:
        """The swap fields of `sender`'s message of `step`, round (layer, hop), whenever that message
        came: late ones too, and those of robots that are no graph neighbour now. An open swap is
        closed from them (`_resolve_pending_swap`), so a late message is not lost: the partner's
        proposal of the swap's step, or its newest goal."""
        self.loss.heard(int(sender), int(step), int(goal), int(orphan), int(orphan_since))
        self._goals_heard[(int(sender), int(step))] = int(goal)
        order = (int(step), tuple(round_))
        if order > self._latest_goals.get(sender, ((-1, ()), -1))[0]:
            self._latest_goals[sender] = (order, int(goal))
        if tuple(round_) != self._first_round and 0 <= self.step - step <= HEARD_MEMORY_STEPS:
            self._proposals_heard[(int(sender), int(step))] = int(proposal)  # first rounds carry none

    def _hear_swaps(self, swaps: dict[int, tuple]) -> None:
        """First round: the candidates C(n) (swap neighbours, and the robots whose list names this one), their
        goals, this robot's proposal; second round: the candidates' proposals."""
        goal_count = self._goals.shape[1]
        if self._round == 0:
            self._listeners = [j for j, fields in swaps.items()
                               if j not in self.swap_neighbours and self.robot_id in fields[2]]
            self._candidates = robot_candidates(self.robot_id, self._state[0][0], self.swap_neighbours,
                                                self._listeners)
            self._neighbour_goals = {j: int(swaps[j][0]) for j in self._candidates
                                     if j in swaps and NO_GOAL <= swaps[j][0] < goal_count}
            announced = self.goal
            self.loss.listen(self.step, self.listening, self._goal_left_by)
            if self.goal == NO_GOAL:  # a spare takes a goal whose holder is gone
                spares = [j for j, g in self._neighbour_goals.items() if g == NO_GOAL and j not in self.loss.gone]
                self.memory.assigned[0, 0] = self.loss.adopt(self._state[0][0, self.robot_id], self._goals[0], self.step,
                                                             self._state[0][0, spares])
            locked = self._resolve_pending_swap()
            self._settle_contested_goal()
            if self.goal != announced or locked:  # neighbours heard the old goal, or a swap is still open
                self._proposal = -1
                return
            self._proposal = self._best_proposal()
        elif self._round == 1:
            self._neighbour_proposals = {j: int(fields[1]) for j, fields in swaps.items() if j in self._candidates}

    def _best_proposal(self) -> int:
        """The candidate this robot would trade goals with, from the goals heard this step (-1: none)."""
        if not self._candidates:
            return -1
        held = np.full((1, self._state[0].shape[1]), UNKNOWN, dtype=np.int64)
        for j, g in self._neighbour_goals.items():
            held[0, j] = g
        held[0, self.robot_id] = held_goals(np.array(self.goal), self._goals.shape[1])
        candidates = np.array(self._candidates, dtype=np.int64)[None, None]
        return int(proposals(self._state[0], self._goals, held, candidates, np.ones_like(candidates, dtype=bool),
                             rows=np.array([self.robot_id]), min_gain=self.config.swap_min_gain)[0, 0])

    def _resolve_pending_swap(self) -> bool:
        """Close the swap of an earlier step that may be one-sided, from the partner's goal heard now.
        Returns True while it stays open (no new proposal then: a robot that traded the goal on
        before its partner completed would leave that goal with two holders). The partner is
        listened to (`listening`, `awaited`) until the swap closes, neighbour or not.

        What this robot heard of the partner comes from any message (`hear`: this step's first round,
        or a late or early one): its proposal of the swap's step, or else its newest goal announced
        after that step.

        Record (partner, own goal before, partner's goal before, steps waited, swapped, step):
        - swapped (this robot took the partner's goal): done once the partner holds another goal
          than that one; while it still holds it, the partner has yet to complete: wait;
        - not swapped (proposed, partner's answer not heard in time): the answer arriving late
          decides as it would have on time (the partner decides from the same two proposals):
          it proposed this robot, so complete (take the partner's old goal), or it did not: done.
          Without it, the partner holding this robot's old goal means it swapped, so complete;
          the partner still holding its own means nothing yet (it may itself be waiting for this
          robot's proposal, and complete once that arrives): wait.
        Without a decision the record waits UNDO_STEPS steps, then closes as it stands."""
        if self._unconfirmed is None:
            return False
        partner, before, partner_before, waited, took, made = self._unconfirmed
        answer = self._proposals_heard.get((partner, made))
        if not took and answer is not None:  # the partner's proposal of that step came after all: the two
            if answer == self.robot_id and self.goal == before:  # proposals decide the swap on both sides
                self.memory.assigned[0, 0] = partner_before
            self._unconfirmed = None
            return False
        (announced_step, _), heard = self._latest_goals.get(partner, ((-1, ()), None))
        if announced_step <= made:
            heard = None  # nothing the partner said after the swap's step yet
        waiting = (partner, before, partner_before, waited + 1, took, made) if waited + 1 < UNDO_STEPS else None
        if heard is None:
            self._unconfirmed = waiting
            return waiting is not None
        if took:
            if heard == partner_before and self.goal == partner_before:
                self._unconfirmed = waiting
                return waiting is not None
        elif heard == before and self.goal == before:
            self.memory.assigned[0, 0] = partner_before
        elif self.goal == before:  # the partner still holds its own goal: it may be waiting for this
            self._unconfirmed = waiting  # robot's proposal as this robot waits for its answer
            return waiting is not None
        self._unconfirmed = None
        return False

    def _settle_contested_goal(self) -> None:
        """Neighbours that hold this robot's goal too (only after lost messages, past an open swap's
        record) for SETTLE_AFTER_STEPS steps in a row (a swap left one-sided by a late message is
        completed sooner, and settling it instead moved the second holder to a goal held by a robot it
        had not heard: 64 steps with a goal held twice where completion takes 1-3): the one nearest
        the goal keeps it (gpg_core.goal_swap.keeps_contested_goal); the others, with more robots than
        goals, become spares; else they take the nearest goal they know to be free (no robot heard in the
        last HELD_MEMORY_STEPS steps holds it)."""
        goal = self.goal
        open_partner = self._unconfirmed[0] if self._unconfirmed is not None else -1
        rivals = [j for j, g in self._neighbour_goals.items() if g == goal and j != open_partner]
        if goal < 0 or not rivals:
            self._contested = None
            return
        if self._contested is None or self._contested[0] != goal:
            self._contested = (goal, self.step)
        if self.step - self._contested[1] < SETTLE_AFTER_STEPS:
            return
        self._contested = None
        positions, goals = self._state[0][0], self._goals[0]
        own_xy = positions[self.robot_id]
        if keeps_contested_goal(self.robot_id, own_xy, rivals, positions[rivals], goals[goal]):
            return
        if len(positions) > len(goals):  # robots to spare: the yielding one becomes a spare
            self.memory.assigned[0, 0] = NO_GOAL
            return
        sensed = np.linalg.norm(positions - own_xy, axis=-1) <= self.config.observation.sense_radius
        sensed[self.robot_id] = False
        held = set(self._neighbour_goals.values()) | {g for (order, g) in self._latest_goals.values()
                                                       if self.step - order[0] <= HELD_MEMORY_STEPS}
        self.memory.assigned[0, 0] = replacement_goal(own_xy, goals, held, positions[sensed],
                                                      self.config.observation.hold_radius)

    def _goal_left_by(self, robot: int) -> tuple[int, int] | None:
        """(goal robot `robot` held after the last step it was heard in, that step; (robot, -1) for one never
        heard, which holds its starting goal), or None where its swap of that step is not known: it kept the
        goal it announced unless it proposed a robot that proposed it (then it took that robot's goal); only
        the partner may know an answer this robot did not hear."""
        (step, _), goal = self._latest_goals.get(robot, ((-1, ()), -1))
        if step < 0:  # never heard: it holds the goal it started with (robot n: goal n), unless it is a spare
            return (robot, -1) if robot < self._goals.shape[1] else None
        proposal = self._proposals_heard.get((robot, step), -1)
        if proposal < 0:
            return goal, step
        if proposal == self.robot_id:  # this robot's partner: it knows whether the two swapped
            partner, taken = self._my_swaps.get(step, (-1, -1))
            return (taken, step) if partner == robot else (goal, step)
        answer = self._proposals_heard.get((proposal, step))
        if answer is None:
            return None
        return (self._goals_heard.get((proposal, step), -1), step) if answer == robot else (goal, step)

    def _finish_swap(self) -> None:
        """Swap with the partner when the two proposed each other. A swap not known to be mutual on
        both sides (this robot swapped, or proposed without hearing its partner's answer) stays open:
        (partner, own goal before, partner's goal before, steps waited, swapped, step)."""
        partner = self._proposal
        partner_goal = self._neighbour_goals.get(partner, UNKNOWN)
        if partner < 0 or partner_goal == UNKNOWN:
            return
        answered = partner in self._neighbour_proposals
        before = self.goal
        self.memory.assigned[0, 0] = swapped(before, self.robot_id, partner, partner_goal,
                                             self._neighbour_proposals.get(partner, -1))
        if self.goal != before:
            self._my_swaps[self.step] = (partner, before)
        if self.goal != before or not answered:
            self._unconfirmed = (partner, before, partner_goal, 0, self.goal != before, self.step)

    def finish_step(self, safe: bool = True, in_flight: np.ndarray | None = None) -> np.ndarray:
        """The command [2] of this step (m/s or m/s^2, see module docstring); `in_flight` [2]: own
        displacement (m) that commands already sent will still make (asynchronous robots: the final
        approach aims from there, gpg_core.docking)."""
        action = self.config.final_approach(self._observation, self._pass.mean_action()[None, None],
                                            self.approach_gain,
                                            None if in_flight is None else np.asarray(in_flight)[None, None])
        positions, velocities, obstacles = self._state
        command = self.config.command(action, positions, velocities, obstacles, rows=np.array([self.robot_id]),
                                      safe=safe, robot_radius=self.robot_radius)
        if self.swaps_goals:
            self._finish_swap()
        self._pass = None
        return command[0, 0]
