"""One robot's controller: what `robot_agent` runs each control step, ROS-free.

A step of robot n, given what it senses (the swarm poses, of which it uses
only those within its sensing radius, its own velocity, the goal list and the
obstacles), is ControllerConfig.control_step for one robot, the filter spread
over its exchange rounds:

1. `begin_step`: observation x_n (built from the goal its assignment holds),
   its graph neighbours N(n) and its row of S, and the first exchange round;
   at the first step of a goal list (`settle_at`) the settle steps of the
   assignment come first (gpg_core.assignment.settle): W steps of two rounds
   each, layer `settle_layer`, no vector, on the positions of this step, and
   the observation is built from the goal they leave it;
2. for each round: send `outgoing()` and `outgoing_swap()` to the robots that
   listen to it, hear the vectors of N(n) and the assignment's fields of the
   robots it listens to and `absorb` them (see graph_filter.LocalFilterPass; a
   neighbour not heard by the deadline is left out and counted);
3. `finish_step`: the mean action through the final approach and the safety
   filter -> command (velocity m/s for the single integrator, acceleration
   m/s^2 for the point mass); the assignment's swap of this step.

The assignment is a strategy of its own (gpg_core.assignment.robot: the swap
assignment of goal selection `assigned`, or none for the paper's nearest goals)
that owns what this robot has heard of the others' goals.

With every neighbour heard, the commands equal those of the centralised
`ControllerConfig.control_step` with `Policy.act` of gpg-eval (float64, same
operations per row), which is what makes a lockstep ROS run reproduce the
gpg-eval rollout.

A policy with the delayed exchange (gpg_core.delayed_filter) has no rounds in a
step beyond the settle's: `begin_step`, then `take_messages` with the messages of
the step before (the feature vector and the assignment's fields of each robot it
listens to), then `finish_step`, which absorbs them, runs the delayed filter and
makes this step's one message (`outgoing()`, `outgoing_swap()`). The assignment's
swap step then spans two control steps, one round each (`DELAYED_ROUNDS`), as
the batched SwapAssignment's `steps_per_swap` 2 does.
"""
from __future__ import annotations

import numpy as np

from gpg_core.assignment.auction import starts_among
from gpg_core.assignment.robot import NoRobotAssignment, RobotSwapAssignment, SwapFields
from gpg_core.assignment.settle import settle_steps
from gpg_core.braking import velocities_from_positions
from gpg_core.delayed_filter import DELAYED_STEPS_PER_SWAP, LocalDelayedPass, message_size
from gpg_core.graph_filter import LocalFilterPass
from gpg_core.policy_folder import Policy, PolicyError

DELAYED_ROUNDS = DELAYED_STEPS_PER_SWAP  # the swap step's rounds with a delayed filter, one per control step (layer 0,
# hops 1 and 2)
SKIPPING_SWAP_PERIOD = 2 * DELAYED_ROUNDS  # steps: a robot that skips steps begins swap steps past multiples of this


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
        settle_at: the control step at which the goal list came into force, whose step settles the assignment
            first (0: the run's first step; None: no settling, as robots in real time and robots that join
            a run under way; see reset_assignment).
        skips_steps: the robot may skip control steps (real time: an agent host that falls behind steps on the
            newest poses, all its robots on the same ones). A delayed swap step then begins at the robot's first
            step past each multiple of SKIPPING_SWAP_PERIOD (from the goal list's first step), so robots that step
            on the same steps begin together whatever their history, and its message's hop is 1 + the control
            steps since its swap step began (1 + the round without skips), so a receiver knows which swap step
            and round a message is of (`swap_begun_at`).
    """

    def __init__(self, policy: Policy, robot_id: int, robot_radius: float | None = None,
                 approach_gain: float = 1.0, await_listeners: bool = True, settle_at: int | None = 0,
                 skips_steps: bool = False):
        self.policy = policy
        self.delayed = policy.exchange == "delayed"
        self._inbox: dict[int, tuple] = {}  # delayed: robot -> (vector, SwapFields) of its message of the step before
        self._outbox: tuple | None = None  # delayed: this step's message
        self._swap_round: int | None = None  # delayed: the round of the open swap step this step hears (None: none)
        self._swap_begun = -1  # delayed: the number (swap_clock) of the open swap step
        self._swap_begun_step = -1  # delayed: the control step it began at
        self.skips_steps = bool(skips_steps)
        self._previous_step: int | None = None  # the control step before this one (skips_steps)
        self._outbox_round = 0  # delayed: the swap round this step's message carries
        self._outbox_hop = 1  # delayed: its hop (current_round)
        self._list_start = 0 if settle_at is None else int(settle_at)  # delayed: the goal list's first control step
        self.approach_gain = approach_gain
        self.config = policy.config
        self.robot_id = int(robot_id)
        self.robot_radius = self.config.robot_radius if robot_radius is None else float(robot_radius)
        self.command_hold_s = 0.0  # s the command stays in force (real time: set by the agent; 0: a step)
        self.neighbours: list[int] = []
        self._pass: LocalFilterPass | None = None
        self._state = None
        self._observation = None
        self._previous_poses: tuple[float | None, np.ndarray] | None = None
        self.step = -1
        self.settle_layer = policy.weights.num_layers  # settle rounds: the layer after the filter's last
        self.auction_layer = self.settle_layer + 1  # auction rounds (gpg_core.assignment.auction): the one after
        self._settle_steps = 0  # W of the settle under way (the auction's quiet window)
        self._settle_at = settle_at
        self._settle_left = 0  # settle steps still to come in this step
        self._settle_round = 0  # 0 or 1: the round of the settle step under way
        self._among = False  # while it settles: it heard of a robot starting among the goals (auction.taking_part)
        self._step_inputs = None  # (positions, velocities, goals, obstacles, graph) of this step, kept while it settles
        # (layer, hop) of every step's first exchange round, whose messages carry no swap proposal yet
        first_round = ((0, 1) if self.delayed else
                       LocalFilterPass(policy.weights, np.zeros(policy.weights.input_size), {}).current_round)
        if self.config.observation.goal_selection != "assigned":
            self.assignment = NoRobotAssignment()
            return
        try:
            self.assignment = RobotSwapAssignment(self.config, self.robot_id,
                                                  DELAYED_ROUNDS if self.delayed else self.rounds, first_round,
                                                  await_listeners, self.settle_layer)
        except ValueError as error:
            raise PolicyError(str(error)) from None

    @property
    def rounds(self) -> int:
        """Exchange rounds per control step: sum over layers of taps - 1, or one message (delayed)."""
        return self.policy.messages_per_step

    def reset_assignment(self, settle_at: int | None = None) -> None:
        """A new goal list: robot n holds goal n again, as gpg-eval restarts the assignment at a goal change;
        `settle_at`: the control step it came into force, which settles first if this robot's next step is
        that one (None: no settling)."""
        self.assignment.restart()
        self._settle_at = settle_at
        self._swap_round = None  # a swap step open on the old list is dropped with it
        if settle_at is not None:
            self._list_start = int(settle_at)

    @property
    def message_sizes(self) -> list[int | None]:
        """Vector length of a message per layer: the filter's layers, then the settle rounds' (1: whether the sender
        heard of a robot starting among the goals), then the auction rounds' (None: any, a table of the goals the
        sender tracks)."""
        if self.delayed:  # every message of a step is layer 0's (the settle's and the auction's come after)
            return [message_size(self.policy.weights)] * self.policy.weights.num_layers + [1, None]
        return [int(h.shape[1]) for h in self.policy.weights.taps] + [1, None]

    @property
    def settling(self) -> bool:
        """True while the settle steps or the auction of this step's assignment run (before the filter's rounds)."""
        return self._settle_left > 0 or self.assignment.auctioning

    @property
    def goal(self) -> int:
        """The goal this robot holds in the assignment (-1: none, or no assignment)."""
        return self.assignment.goal

    @property
    def listening(self) -> list[int]:
        """Robots whose messages this robot takes in this step (the graph neighbours, and whom the
        assignment listens to)."""
        return self.assignment.listening

    @property
    def awaited(self) -> list[int]:
        """Robots whose message of the current round this robot needs before it goes on."""
        if self.assignment.auctioning:
            return self.assignment.auction_awaited()
        if self.delayed and not self.settling:
            return []  # nothing is waited for within a delayed step
        if not self.settling and (self._pass is None or self._pass.done):
            return list(self.neighbours)
        return self.assignment.awaited()

    def outgoing_swap(self) -> SwapFields:
        """The assignment's fields sent with this round's vector (gpg_core.assignment.robot.SwapFields)."""
        if self.delayed and not self.settling:
            return self._outbox[1]
        return self.assignment.outgoing()

    def hear(self, sender: int, step: int, round_: tuple[int, int], goal: int, proposal: int, orphans=(),
             taken=()) -> None:
        """The assignment's fields of `sender`'s message of `step`, round (layer, hop), whenever it came
        (late ones too; RobotSwapAssignment.hear). An auction round's fields are not the swaps'."""
        if round_[0] == self.auction_layer:
            return
        if self.delayed and round_[0] != self.settle_layer:  # hop h of control step k: a swap step begun k - h + 1,
            # its first round for h = 1, else its second
            step, round_ = self.swap_clock(self.swap_begun_at(step, round_[1])), (0, min(int(round_[1]), DELAYED_ROUNDS))
        self.assignment.hear(sender, step, round_, goal, proposal, orphans, taken)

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
        self._previous_step = self.step
        self.step = self.step + 1 if step is None else int(step)
        positions = np.asarray(positions, dtype=np.float64)[None]
        velocities = self._sensed_velocities(positions, stamp)
        velocities[0, self.robot_id] = velocity
        goals = np.asarray(goals, dtype=np.float64)[None]
        obstacles = np.zeros((1, 0, 3)) if obstacles is None else np.asarray(obstacles, dtype=np.float64).reshape(1, -1, 3)
        shift = self.config.graph(positions, np.array([self.robot_id]))
        self._step_inputs = (positions, velocities, goals, obstacles, shift)
        valid = shift.weight[0, 0] > 0
        self.neighbours = [int(j) for j in shift.index[0, 0][valid]]
        settle = (settle_steps(goals[0], self.config.comm_radius, self.config.settle_rounds)
                  if self._settle_at == self.step and isinstance(self.assignment, RobotSwapAssignment) else 0)
        if self._settle_at is not None and self.step >= self._settle_at:
            self._settle_at = None  # settled now, or this robot came too late for it (it joined a run under way)
        if settle > 0:
            self._settle_left, self._settle_round, self._settle_steps = settle, 0, settle
            self._among = bool(starts_among(positions[0, self.robot_id][None], goals[0])[0])
            self.assignment.held_against(goals.shape[1])  # robots n >= M hold none (spares), as in the batched form
            self.assignment.begin_step(self.step, positions, goals, self.neighbours, settle_left=settle)
        else:
            self._begin_filter()
        return list(self.neighbours)

    def _begin_filter(self) -> None:
        """The step proper, once settled: observation from the goal held, the filter's first round (delayed: all
        of it comes in finish_step, from the messages of the step before)."""
        if self.delayed:
            return
        positions, _, goals, _, _ = self._step_inputs
        weights = self._observe()
        self._pass = LocalFilterPass(self.policy.weights, self._observation[0, 0], weights)
        self.assignment.begin_step(self.step, positions, goals, self.neighbours)

    def _observe(self) -> dict[int, float]:
        """This step's observation from the goal held (kept, with the state the command needs); returns this
        robot's row of S, {neighbour id: S_nj}."""
        positions, velocities, goals, obstacles, shift = self._step_inputs
        self._observation = self.config.observation_of(positions, velocities, goals, obstacles,
                                                       rows=np.array([self.robot_id]),
                                                       held=self.assignment.held_against(goals.shape[1]))
        self._state = (positions, velocities, obstacles)
        valid = shift.weight[0, 0] > 0
        return {int(j): float(w) for j, w in zip(shift.index[0, 0][valid], shift.weight[0, 0][valid])}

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
        """True while exchange rounds remain in this step (settle rounds first, then the filter's; a delayed
        filter has none)."""
        return self.settling or (not self.delayed and self._pass is not None and not self._pass.done)

    @property
    def wanted(self) -> list[int]:
        """Delayed: the robots whose message of the step before this step takes (`take_messages`): its graph
        neighbours (the filter) and those the assignment listens to."""
        return list(dict.fromkeys(self.neighbours + self.assignment.listening))

    def followed(self, margin: float) -> list[int]:
        """Delayed: the robots whose messages to keep receiving (subscribe to): those `wanted`, and every robot
        that could be a graph neighbour at the next step, so that its message of this step is heard: those within
        r + `margin` (m), r the distance of the k-th nearest robot within the communication radius (the radius
        when fewer are): the next step's k nearest are within r + 4 v_max dt now (each robot moves v_max dt)."""
        positions = self._step_inputs[0][0]
        distance = np.linalg.norm(positions - positions[self.robot_id], axis=-1)
        distance[self.robot_id] = np.inf
        within = np.sort(distance[distance <= self.config.comm_radius])
        k = self.config.graph_k
        reach = within[k - 1] if len(within) >= k else self.config.comm_radius
        near = distance <= min(reach, self.config.comm_radius) + margin
        return list(dict.fromkeys(self.wanted + [int(j) for j in np.flatnonzero(near)]))

    @property
    def delayed_awaited(self) -> list[int]:
        """Delayed, lockstep: the robots whose message of the step before this step waits for (a deadline
        bounds it): those `wanted` that the assignment does not presume gone; none at a run's first step."""
        if self.step <= 0:
            return []
        gone = self.assignment.loss.gone if isinstance(self.assignment, RobotSwapAssignment) else set()
        return [j for j in self.wanted if j not in gone]

    def take_messages(self, messages: dict[int, tuple]) -> None:
        """Delayed: the messages of the step before that came, {robot id: (vector, SwapFields)}, of the robots
        `wanted` (others are ignored); a robot not in it was not heard."""
        wanted = set(self.wanted)
        self._inbox = {int(j): message for j, message in messages.items() if j in wanted}

    def swap_clock(self, step: int) -> int:
        """Delayed: the number of the swap step begun at control step `step` (>= the goal list's first step): swap
        steps begin every DELAYED_ROUNDS steps from the list's first and number on by one, so the assignment's
        step counts (memory, timeouts) count swap steps as they do in the exact exchange."""
        return self._list_start + (int(step) - self._list_start) // DELAYED_ROUNDS

    def _delayed_step(self) -> None:
        """The step proper of a delayed filter: the open swap step hears the round the messages of the step before
        carry (and swaps after its last), then the observation from the goal held, the delayed filter from those
        messages, a new swap step when none is open, and this step's message."""
        positions, _, goals, _, _ = self._step_inputs
        heard, self._inbox = self._inbox, {}
        if self._swap_round is not None:
            swaps = {j: fields for j, (_, fields) in heard.items() if fields is not None}
            round_ = (0, 1 + self._swap_round)
            for j, fields in swaps.items():
                goal, proposal, _, *news = fields[:5]
                self.assignment.hear(j, self._swap_begun, round_, goal, proposal, *news)
            self.assignment.absorb(swaps)
            self._swap_round += 1
            if self._swap_round == DELAYED_ROUNDS:
                self.assignment.finish()
                self._swap_round = None
        weights = self._observe()
        self._pass = LocalDelayedPass(self.policy.weights, self._observation[0, 0], weights,
                                      {j: vector for j, (vector, _) in heard.items()})
        if self._swap_round is None and self._swap_may_begin():
            self._swap_begun = self.swap_clock(self.step)
            self._swap_begun_step = self.step
            self.assignment.begin_step(self._swap_begun, positions, goals, self.neighbours)
            self._swap_round = 0
        self._outbox = (self._pass.message, self.assignment.outgoing())
        self._outbox_round = self._swap_round if self._swap_round is not None else 0
        self._outbox_hop = 1 + (self.step - self._swap_begun_step if self.skips_steps and self._swap_round is not None
                                else self._outbox_round)

    def _swap_may_begin(self) -> bool:
        """Delayed, no swap step open: whether one begins at this control step. Every DELAYED_ROUNDS-th step from the
        goal list's first (lockstep and gpg-eval); with skips_steps, the first step past each multiple of
        SKIPPING_SWAP_PERIOD, a rule of the steps taken alone, so robots stepping on the same steps agree."""
        offset = self.step - self._list_start
        if not self.skips_steps:
            return offset % DELAYED_ROUNDS == 0
        before = -1 if self._previous_step is None else self._previous_step - self._list_start
        return offset // SKIPPING_SWAP_PERIOD > before // SKIPPING_SWAP_PERIOD

    @staticmethod
    def swap_begun_at(step: int, hop: int) -> int:
        """Delayed: the control step at which the swap step of a message of `step` and `hop` began."""
        return int(step) - (int(hop) - 1)

    @property
    def current_round(self) -> tuple[int, int]:
        """(layer, hop) of the next exchange round; a settle round: (settle_layer, 2 x the settle steps left,
        less 1 in the step's second round), so hops count down to 1 (RobotSwapAssignment.swap_step); an auction
        round: (auction_layer, its number from 1)."""
        if self.assignment.auctioning:
            return self.auction_layer, self.assignment.auction.round + 1
        if self.settling:
            return self.settle_layer, 2 * self._settle_left - self._settle_round
        if self.delayed:  # this step's message: layer 0, hop 1 + the control steps since its swap step began
            return 0, self._outbox_hop
        return self._pass.current_round

    def outgoing(self) -> np.ndarray:
        """The vector this robot sends for the current round (in a settle round its one flag, auction.taking_part;
        its table in an auction round; delayed: this step's message, made in finish_step)."""
        if self.assignment.auctioning:
            return self.assignment.auction.outgoing()
        if self.settling:
            return np.array([1.0 if self._among else 0.0])
        if self.delayed:
            return self._outbox[0]
        return self._pass.outgoing()

    def absorb(self, received: dict[int, np.ndarray], swaps: dict[int, tuple] | None = None) -> list[int]:
        """Hear the current round: {neighbour id: vector} and, for goal swaps, {robot id: (goal,
        proposal, neighbours)} as their `outgoing_swap()` gave them (of the robots `listening`);
        returns the graph neighbours that were missed."""
        missed = [j for j in self.neighbours if j not in received]
        if self.assignment.auctioning:
            self.assignment.hear_auction(received)
            if not self.assignment.auctioning:
                self._begin_filter()
            return missed
        swaps = swaps or {}
        for j, fields in swaps.items():
            goal, proposal, _, *news = fields[:5]  # the kept goal (fields[5]) matters within the step only
            self.hear(j, self.step, self.current_round, goal, proposal, *news)
        if self.settling:
            self.assignment.absorb(swaps)  # (the first round of a settle step finds its swap candidates)
            self._among = self._among or any(received[j].size and received[j][0] > 0
                                             for j in self.assignment.candidates if j in received)
            self._next_settle_round()
            return missed
        self._pass.absorb({j: v for j, v in received.items() if j in self._pass.neighbour_weights})
        self.assignment.absorb(swaps)
        return missed

    def _next_settle_round(self) -> None:
        """After a settle round: the second round of the settle step, or its swap and the next settle step,
        or, after the last, the auction (when the policy runs one) or the step proper."""
        if self._settle_round == 0:
            self._settle_round = 1
            return
        self.assignment.finish()
        self._settle_left, self._settle_round = self._settle_left - 1, 0
        positions, _, goals, _, _ = self._step_inputs
        if self._settle_left > 0:
            self.assignment.begin_step(self.step, positions, goals, self.neighbours, settle_left=self._settle_left)
        elif not (self._among and self.assignment.start_auction(positions, goals, self._settle_steps)):
            self._begin_filter()

    def finish_step(self, safe: bool = True, in_flight: np.ndarray | None = None) -> np.ndarray:
        """The command [2] of this step (m/s or m/s^2, see module docstring); `in_flight` [2]: own
        displacement (m) that commands already sent will still make (asynchronous robots: the final
        approach aims from there, gpg_core.docking)."""
        if self.delayed:
            self._delayed_step()
        in_flight = None if in_flight is None else np.asarray(in_flight)[None, None]
        action = self.config.final_approach(self._observation, self._pass.mean_action()[None, None],
                                            self.approach_gain, in_flight)
        positions, velocities, obstacles = self._state
        command = self.config.command(action, positions, velocities, obstacles, rows=np.array([self.robot_id]),
                                      safe=safe, robot_radius=self.robot_radius, hold_s=self.command_hold_s,
                                      approaching=self.config.approaching(self._observation, in_flight))
        if not self.delayed:  # a delayed swap step finishes when its last round is heard (_delayed_step)
            self.assignment.finish()
        self._pass = None
        return command[0, 0]
