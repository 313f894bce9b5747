"""One robot's controller: what `robot_agent` runs each control step, ROS-free.

A step of robot n, given what it senses (the swarm poses, of which it uses
only those within its sensing radius, its own velocity, the goal list and the
obstacles) and the goal it holds in the assignment (gpg_core.assignment, which
runs beside it on messages of its own), is ControllerConfig.control_step for
one robot, the filter spread over its exchange rounds:

1. `begin_step`: observation x_n (built from the goal held), its graph
   neighbours N(n) and its row of S;
2. for each round: send `outgoing()` to the robots that listen to it, hear the
   vectors of N(n) and `absorb` them (see graph_filter.LocalFilterPass; a
   neighbour not heard by the deadline is left out and counted);
3. `finish_step`: the mean action through the final approach and the safety
   filter -> command (velocity m/s for the single integrator, acceleration
   m/s^2 for the point mass).

With every neighbour heard, the commands equal those of the centralised
`ControllerConfig.control_step` with `Policy.act` of gpg-eval (float64, same
operations per row), which is what makes a lockstep ROS run reproduce the
gpg-eval rollout.

A policy with the delayed exchange (gpg_core.delayed_filter) has no rounds in a
step: `begin_step`, then `take_messages` with the neighbours' messages of the
step before, then `finish_step`, which runs the delayed filter from them and
makes this step's one message (`outgoing()`). A policy without neighbour terms
(the fully connected VPG baseline) has no rounds, and a hand-written controller
(gpg_core.straight_controller) no filter: its action is computed at once.
"""
from __future__ import annotations

import numpy as np

from gpg_core.braking import velocities_from_positions
from gpg_core.delayed_filter import LocalDelayedPass, message_size
from gpg_core.graph_filter import LocalFilterPass
from gpg_core.policy_folder import Policy


class RobotController:
    """Robot `robot_id`'s share of the policy and of the safety filter.

    Args:
        policy: the trained policy (or any object with `config`, `weights`, `exchange`).
        robot_id: this robot's index in the swarm poses.
        robot_radius: radius the safety filter protects, m (default the policy's).
        approach_gain: share of the gap the final approach closes per step (gpg_core.docking); 1, as
            in gpg-eval, unless the robot acts on positions a step old (asynchronous runs: 0.5).
    """

    def __init__(self, policy: Policy, robot_id: int, robot_radius: float | None = None,
                 approach_gain: float = 1.0):
        self.policy = policy
        self.filtered = getattr(policy, "weights", None) is not None  # False: a hand-written controller, no filter
        self.delayed = self.filtered and policy.exchange == "delayed"
        self.config = policy.config
        self.robot_id = int(robot_id)
        self.robot_radius = self.config.robot_radius if robot_radius is None else float(robot_radius)
        self.approach_gain = approach_gain
        self.command_hold_s = 0.0  # s the command stays in force (real time: set by the agent; 0: a step)
        self.neighbours: list[int] = []
        self.goal = -1  # the goal held at this step (-1: none)
        self.step = -1
        self._pass: LocalFilterPass | LocalDelayedPass | None = None
        self._inbox: dict[int, np.ndarray] = {}  # delayed: robot -> its message of the step before
        self._message: np.ndarray | None = None  # delayed: this step's message
        self._step_inputs = None
        self._previous_poses: tuple[float | None, np.ndarray] | None = None
        self._previous_velocities = None

    @property
    def rounds(self) -> int:
        """Exchange rounds per control step: sum over layers of taps - 1, or one message (delayed), none without a
        filter."""
        return self.policy.messages_per_step if self.filtered else 0

    @property
    def message_sizes(self) -> list[int]:
        """Vector length of a message per layer (a delayed message: every layer's hop values, as layer 0's)."""
        if not self.filtered:
            return []
        if self.delayed:
            return [message_size(self.policy.weights)] * self.policy.weights.num_layers
        return [int(h.shape[1]) for h in self.policy.weights.taps]

    def begin_step(self, positions: np.ndarray, velocity: np.ndarray, goals: np.ndarray,
                   obstacles: np.ndarray | None = None, held: int = -1, stamp: float | None = None,
                   step: int | None = None) -> list[int]:
        """Start a control step; returns the neighbour ids N(n) whose vectors this robot needs.

        Args:
            positions: [N, 2] swarm positions, m, row `robot_id` = this robot.
            velocity: [2] own velocity, m/s.
            goals: [G, 2] goal list, m.
            obstacles: [M, 3] disks (x, y, r), m, or None.
            held: the goal this robot holds in the assignment (-1: none; ignored by goal selection `nearest`).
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
        obstacles = np.zeros((1, 0, 3)) if obstacles is None else np.asarray(obstacles, dtype=np.float64).reshape(1, -1, 3)
        self.goal = int(held)
        shift = self.config.graph(positions, np.array([self.robot_id]))
        valid = shift.weight[0, 0] > 0
        self.neighbours = [int(j) for j in shift.index[0, 0][valid]]
        row = {int(j): float(w) for j, w in zip(shift.index[0, 0][valid], shift.weight[0, 0][valid])}
        held_row = np.array([[self.goal]], dtype=np.int64)
        self._observation = self.config.observation_of(positions, velocities, goals, obstacles,
                                                       rows=np.array([self.robot_id]), held=held_row)
        self._step_inputs = (positions, velocities, obstacles, row)
        if not self.filtered:
            self._pass = _Computed(self.policy.act(self._observation, None)[0, 0])
        elif not self.delayed:
            self._pass = LocalFilterPass(self.policy.weights, self._observation[0, 0], row)
        return list(self.neighbours)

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
        """True while exchange rounds remain in this step (a delayed filter has none)."""
        return not self.delayed and self._pass is not None and not self._pass.done

    @property
    def current_round(self) -> tuple[int, int]:
        """(layer, hop) of the next exchange round; a delayed message: (0, 1)."""
        return (0, 1) if self.delayed else self._pass.current_round

    def outgoing(self) -> np.ndarray:
        """The vector this robot sends for the current round (delayed: this step's message, made in
        finish_step)."""
        return self._message if self.delayed else self._pass.outgoing()

    def absorb(self, received: dict[int, np.ndarray]) -> list[int]:
        """Hear the current round, {neighbour id: vector}; returns the graph neighbours that were missed."""
        missed = [j for j in self.neighbours if j not in received]
        self._pass.absorb({j: v for j, v in received.items() if j in self._pass.neighbour_weights})
        return missed

    def followed(self, margin: float) -> list[int]:
        """Delayed: the robots whose messages to keep receiving: the graph neighbours and every robot that
        could be one at the next step, those within r + `margin` (m), r the distance of the k-th nearest robot
        within the communication radius (the radius when fewer are): the next step's k nearest are within
        r + 2 v_max dt now (each robot moves v_max dt)."""
        positions = self._step_inputs[0][0]
        distance = np.linalg.norm(positions - positions[self.robot_id], axis=-1)
        distance[self.robot_id] = np.inf
        within = np.sort(distance[distance <= self.config.comm_radius])
        k = self.config.graph_k
        reach = within[k - 1] if len(within) >= k else self.config.comm_radius
        near = distance <= min(reach, self.config.comm_radius) + margin
        return list(dict.fromkeys(self.neighbours + [int(j) for j in np.flatnonzero(near)]))

    def take_messages(self, messages: dict[int, np.ndarray]) -> None:
        """Delayed: the neighbours' messages of the step before that came, {robot id: vector} (others are
        ignored); a neighbour not in it was not heard."""
        self._inbox = {int(j): vector for j, vector in messages.items() if j in self._step_inputs[3]}

    def finish_step(self, safe: bool = True, in_flight: np.ndarray | None = None) -> np.ndarray:
        """The command [2] of this step (m/s or m/s^2, see module docstring); `in_flight` [2]: own
        displacement (m) that commands already sent will still make (asynchronous robots: the final
        approach aims from there, gpg_core.docking)."""
        positions, velocities, obstacles, row = self._step_inputs
        if self.delayed:
            self._pass = LocalDelayedPass(self.policy.weights, self._observation[0, 0], row, self._inbox)
            self._inbox = {}
            self._message = self._pass.message
        in_flight = None if in_flight is None else np.asarray(in_flight)[None, None]
        action = self.config.final_approach(self._observation, self._pass.mean_action()[None, None],
                                            self.approach_gain, in_flight)
        command = self.config.command(action, positions, velocities, obstacles, rows=np.array([self.robot_id]),
                                      safe=safe, robot_radius=self.robot_radius, hold_s=self.command_hold_s,
                                      approaching=self.config.approaching(self._observation, in_flight))
        if not self.delayed:
            self._pass = None
        return command[0, 0]


class _Computed:
    """A step's action computed at once (a controller without a filter): a pass with no rounds."""

    done = True

    def __init__(self, mean: np.ndarray):
        self._mean = mean

    def mean_action(self) -> np.ndarray:
        return self._mean
