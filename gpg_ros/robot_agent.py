"""robot_agent: one robot's decentralized GPG controller as an rclpy node.

    ros2 run gpg_ros robot_agent --ros-args -r __ns:=/robot_3 -p policy:=/path/to/policies/single_integrator

Each control step the node reads its own odometry, the goal list and the
swarm poses (it uses only the robots within its sensing radius: see
gpg_core.observation), computes its observation and graph neighbours, runs
its row of the graph filter hop by hop, exchanging intermediate vectors with
its graph neighbours only, applies the safety filter and publishes its
velocity command. Every computation is gpg_core.robot_controller; this module
is plumbing.

Steps are numbered by the stamp of the swarm poses, k = round(t / dt), so all
robots that act on the same poses agree on k. In lockstep (`lockstep:=true`)
a step starts when the poses and the robot's odometry of the same stamp have
both arrived; in real time each new poses message starts a step with the
newest odometry (at most `control_rate` per second), a neighbour's vector of
the next step stands in for one of this step, and the safety filter keeps
an extra `safety_margin` because a command acts on poses up to a step old:
by default v_max dt / 2 (a full v_max dt would guarantee it, but robots then
too fat to pass between two robots standing on goals 1 m apart) plus half of
v_max times the age of the poses when the command leaves (gpg_ros.pose_age;
the neighbours' possible motion since) and of the displacement its own
commands in flight still make (`stale_margin`), at most v_max MAX_POSE_AGE_S;
it grows when agents fall behind or the network is slow.
Its final approach aims from where the commands it has already sent will
still take it (gpg_core.docking.commands_in_flight), not from its odometry,
which is older than the step its command will act in.
A neighbour that has not been heard `hop_deadline` seconds
after a round began is left out of that round (its row of S is reweighted
over those heard) and counted in the diagnostics; the node never blocks.

A policy with the delayed exchange (gpg_core.delayed_filter) has no rounds in
a step: the step takes the neighbours' messages of the step before, computes
its command at once and publishes its one message of the step before the
command. In lockstep it first waits for those messages of every neighbour (at
most hop_deadline); in real time it uses whatever has come: of a robot whose
message of the step before is missing (it skipped that step, or the message is
late), its newest up to MAX_FEATURE_AGE_S old. It subscribes to every robot
within FOLLOW_MARGIN_M of its k-th nearest neighbour's distance, so that a
robot that becomes a neighbour was heard the step before. A policy without
neighbour terms (the fully connected VPG baseline) and the hand-written
controller (`controller:=straight`, gpg_core.straight_controller) exchange no
vectors at all.

The assignment (gpg_core.assignment) runs beside the filter on messages of its
own (`gpg/assignment`, gpg_msgs_py.assignment), scheduled by
gpg_core.assignment.schedule: in real time a round every round_time_s of the
node clock, in lockstep the step's dt / round_time_s rounds after its command,
each awaiting the robots it follows (at most hop_deadline). Each control step
takes the goal the assignment holds then.

Topics (relative names, placed by the namespace): subscribes `odom`
(nav_msgs/Odometry), `/swarm/poses`, `/goals` (geometry_msgs/PoseArray),
`/obstacles` (std_msgs/Float64MultiArray), and `/robot_<j>/gpg/features` and
`/robot_<j>/gpg/assignment` of each robot j it follows (one reader per topic
for all the agents of a process, gpg_ros.topic_bus); publishes `cmd_vel`
(Twist, or TwistStamped with `twist_stamped:=true`), `gpg/features`,
`gpg/assignment` and `gpg/diagnostics` (std_msgs/String, one JSON object per
step: step, neighbours, goal (held in the assignment at the step, -1 without
it), planned (the goal is the assignment's plan, not yet its provisional one),
generation, known (robots in its table), assignment_rounds, heard (vectors
used), received (feature messages of the step that arrived from its
neighbours), from_others (those that came from a robot it no longer follows),
rounds, hops_late, latency_s, pose_age_s (how old the poses were when the
command left), rejected, assignment_cpu_s (CPU s this agent has spent in its
assignment so far: rounds, plans, provisional goals, its messages' encoding
and reading, not DDS's delivery; gpg_core.cpu_meter)).

Time: every control timing (rate limit, hop deadlines, pose ages, receive
delays) is on the node clock, which is simulated time under `use_sim_time`
(gpg-swarm's asynchronous runs, at any `--rate`) and the system clock
otherwise; wall time is only measured (latency_s), never acted on. In
asynchronous runs poses and odometry are taken best effort, keep last 1
(topics.SENSOR): always the newest, never a queue of stale ones.

Faults and safety: `/swarm/estop` (std_msgs/Bool, latched) true makes the
robot command zero at once and at every control period until it is false (a
step under way is abandoned; the point mass brakes). On exit (SIGINT, SIGTERM)
the node commands zero before it goes. `receive_delay` +- `receive_jitter`
(s of the node clock) holds every poses, odometry and feature message before it
is used (gpg_ros.delay_line: the latency the kernels here cannot add);
`drop_features` loses each feature and assignment message with that
probability, seeded by `drop_seed` (unit tests). `max_speed` and `shield` can be set while the node
runs (`ros2 param set`); every other parameter is read-only.

`/diagnostics` (diagnostic_msgs/DiagnosticArray, once per second of the node
clock): one status `robot_<i>: agent`, OK, WARN (e-stop held; more than
LATE_WARNING of the period's rounds short of a neighbour; its process more than
LAG_WARNING_S behind; poses older than two steps) or ERROR (no poses or no goals
for a second), with the period's steps, neighbours heard, rounds late, pose
age, process lag (the longest wall time between two of its process's ticks),
goal and e-stop as values.

A new goal list (a different `/goals` message) starts a new epoch of the
assignment, as gpg-eval does at a scenario's goal change (in lockstep at the step
of its stamp).

Bad input never stops the node: NaN odometry, malformed poses, an empty goal
list or a rejected feature message are logged in one line (each kind once per
few seconds) and the robot holds still or leaves the message out.
"""
from __future__ import annotations

import collections
import dataclasses
import json
import math
import re
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclpyClock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool, Float64MultiArray, String

from gpg_core.assignment.protocol import round_of
from gpg_core.assignment.robot import RobotAssignment, warm_up
from gpg_core.assignment.schedule import AssignmentSchedule
from gpg_core.cpu_meter import CpuMeter
from gpg_core.docking import commands_in_flight
from gpg_core.drive import Frame2D, body_from_world, lookahead_point, unicycle_from_planar
from gpg_core.dynamics import clip_norm, velocity_from_command
from gpg_core.policy_folder import Policy, PolicyError, load_policy
from gpg_core.robot_controller import RobotController
from gpg_core.straight_controller import StraightController
from gpg_msgs_py import assignment as assignment_wire
from gpg_msgs_py import cdr, runtime
from gpg_msgs_py import features as wire
from gpg_msgs_py import signed_state, state, topics
from gpg_msgs_py.diagnostics import ERROR, OK, WARN, diagnostic_array, diagnostic_status
from gpg_msgs_py.fleet_key import FleetKey, FleetKeyError
from gpg_ros import agent_parameters
from gpg_ros.alarms import Alarms
from gpg_ros.delay_line import DelayLine, SeededDrop
from gpg_ros.topic_bus import TopicBus, assignment_bus, feature_bus
from gpg_ros.pose_age import PoseAge

LOG_EVERY_S = 5.0  # one line per kind of bad input per this many seconds
MAX_POSE_AGE_S = 0.5  # s: the safety margin grows with the poses' age up to this (v_max x 0.5 s)
DIAGNOSTICS_PERIOD_S = 1.0  # s of the node clock between /diagnostics arrays
LATE_WARNING = 0.2  # share of a period's rounds short of a neighbour above which the agent reports WARN
LAG_WARNING_S = 0.25  # wall s between two ticks of the agent's process (start_ticks) above which it reports WARN
SILENT_ERROR_S = 1.0  # s without poses (or goals) after which the agent reports ERROR
EXIT_ACK_TIMEOUT_S = 0.5  # wall s an exiting agent waits for its zero command to be acknowledged
STALE_STEP_AFTER = 0.75  # real time: steps of dt after a step is due at which it starts on the newest poses it has
MAX_FEATURE_AGE_S = 0.5  # s: a delayed step in real time takes a robot's newest message up to this old
HOLD_WINDOW = 5  # real time: own steps whose longest interval is how long a command is taken to stay in force
MAX_HOLD_S = 0.5  # s: at most (a robot base's cmd_vel watchdog stops it by then; the simulator's after 0.25 s)
COMMAND_LOG = 32  # commands remembered for the in-flight displacement (3 s at 10 Hz)
FOLLOW_MARGIN_M = 1.0  # delayed filters: subscribed to every robot within the k-th nearest's distance + this (m),
# so that a robot that becomes a neighbour has been heard the step before (the next step's k nearest are within
# that distance + 4 v_max dt = 0.4 m; the rest leaves a new subscription some steps to be matched)



def stale_margin(v_max: float, age: float, in_flight: np.ndarray) -> float:
    """m added to the robot's radius in the safety filter for a command on poses `age` s old (real time).

    The filter keeps this robot 2 (r + margin) from each neighbour's position in the poses. Since the poses
    were taken the neighbour may have moved v_max age, and this robot as far as the commands it has sent
    still take it, |in_flight| (from its odometry to the step its new command first acts,
    gpg_core.docking.commands_in_flight: a bound its own commands set, where v_max (age + the odometry's lag
    behind the poses) was assumed before): the pair's distance
    may be v_max age + |in_flight| short, half of it this robot's share. A robot crawling between
    neighbours on their goals, |in_flight| ~ 0, is then v_max age / 2 wider rather than v_max age: at poses
    0.1 s old that is what lets it pass between two robots standing 1 m apart. At most v_max MAX_POSE_AGE_S."""
    own = math.sqrt(float(in_flight[0]) ** 2 + float(in_flight[1]) ** 2)
    return min(0.5 * (v_max * age + own), v_max * MAX_POSE_AGE_S)


def _configured_policy(policy: Policy, sense_radius: float, comm_radius: float, neighbours: int) -> Policy:
    """The policy with the node's radius / neighbour overrides (0 keeps the policy's value)."""
    config = policy.config
    observation = config.observation
    if sense_radius > 0:
        observation = dataclasses.replace(observation, sense_radius=sense_radius)
    # replace() keeps every other field of the policy (a field-by-field copy once dropped dock_radius).
    config = dataclasses.replace(config, observation=observation,
                                 graph_k=neighbours if neighbours > 0 else config.graph_k,
                                 comm_radius=comm_radius if comm_radius > 0 else config.comm_radius)
    return dataclasses.replace(policy, config=config)  # the weights, the training record and the exchange kept


class RobotAgent(Node):
    """The node; see the module docstring."""

    def __init__(self, node_name: str = "robot_agent", namespace: str | None = None, parameter_overrides=None,
                 context=None, buses: tuple[TopicBus, TopicBus] | None = None, own_ticks: bool = True):
        """`buses`: the (feature, assignment) subscriptions shared with the other agents of this process
        (gpg_ros.topic_bus; None: buses of its own). `own_ticks`: False where the agent host ticks the alarms
        and assignment rounds of all its agents from one timer (`start_ticks`)."""
        super().__init__(node_name, namespace=namespace, parameter_overrides=parameter_overrides or [],
                         context=context)
        unknown = agent_parameters.unknown_names(self._parameter_overrides)
        if unknown:
            raise ValueError(agent_parameters.unknown_name_error(unknown[0]))
        for parameter in agent_parameters.TABLE:
            self.declare_parameter(parameter.name, parameter.default, parameter.descriptor())
        p = agent_parameters.checked({parameter.name: self.get_parameter(parameter.name).value
                                      for parameter in agent_parameters.TABLE}, given=self._parameter_overrides)
        policy_path = p["policy"]
        if not policy_path:
            raise PolicyError("no policy folder given: set the parameter policy:=/path/to/policy")
        policy = _configured_policy(load_policy(policy_path), p["sense_radius"], p["comm_radius"], p["neighbours"])
        robot_id = p["robot_id"] if p["robot_id"] >= 0 else topics.robot_id_from_name(self.get_namespace())
        self.params = p
        self.robot_id = robot_id
        self.dt = policy.config.dynamics.dt
        self.dynamics = policy.config.dynamics
        self.v_max = self._speed_limit(p["max_speed"])
        self.adaptive_margin = p["safety_margin"] < 0 and not p["lockstep"]
        margin = p["safety_margin"] if p["safety_margin"] >= 0 else (0.0 if p["lockstep"] else 0.5 * self.v_max * self.dt)
        self.protected_radius = (p["robot_radius"] or policy.config.robot_radius) + margin
        approach_gain = p["approach_gain"] if p["approach_gain"] > 0 else (1.0 if p["lockstep"] else 0.5)
        acting = StraightController(policy) if p["controller"] == "straight" else policy
        self.controller = RobotController(acting, robot_id, self.protected_radius, approach_gain=approach_gain)
        self.config = policy.config
        self.assigned = policy.config.observation.goal_selection == "assigned"
        self.schedule: AssignmentSchedule | None = None  # made at the first poses, when the swarm's size is known
        self.pending_goals: tuple[int | None, np.ndarray] | None = None  # (step it comes in force, goals)
        self.pose_age = PoseAge()
        self.vector_sizes = self.controller.message_sizes
        self.odom_frame = Frame2D(*[float(v) for v in p["world_from_odom"]])

        self.goals: np.ndarray | None = None
        self.obstacles = np.zeros((0, 3))
        self.poses: tuple[int, np.ndarray, Time] | None = None  # (step, [N, 2], stamp)
        self.swarm_size: int | None = None  # robots in the first swarm poses; poses of another count are refused
        self.odom: tuple[int, np.ndarray, float, np.ndarray] | None = None  # (step, position, yaw, velocity)
        self.step: int | None = None  # the step being computed
        self.last_step = -1
        self.round_started = 0.0
        self.step_started = -math.inf  # node clock, s
        self.step_intervals = collections.deque(maxlen=HOLD_WINDOW)  # s between this robot's last steps
        self.step_wall_started = 0.0
        self.inbox: dict[tuple[int, int, int], dict[int, wire.FeatureMessage]] = {}
        self.last_sent: tuple[int, int, int] | None = None  # (step, layer, hop) of this robot's last feature message
        self.step_window = (0,) if p["lockstep"] else (0, 1)
        # delayed, real time: steps back a robot's newest message may come from (_previous_messages); lockstep: 1
        self.oldest_delayed = 1 if p["lockstep"] else max(1, int(round(MAX_FEATURE_AGE_S / self.dt)))
        self.stats = {"hops_late": 0, "rejected": 0, "steps_cut": 0}
        self.refused = collections.Counter()  # keyed fleet: messages refused, by cause (gpg_msgs_py.fleet_key)
        self.assignment_cpu = CpuMeter()  # this agent's CPU s in its assignment (the gpg/diagnostics field)
        self.period = {"steps": 0, "rounds": 0, "late_rounds": 0, "heard": 0, "expected": 0, "pose_age_s": 0.0,
                       "tick_gap_s": 0.0}
        self.estop = False
        self.zero_sent_at: float | None = None  # wall s the exit's zero command went out (begin_close)
        self.last_poses_at: float | None = None  # node clock, s
        self.delay_line = DelayLine(p["receive_delay"], p["receive_jitter"], p["drop_seed"])
        self.feature_drop = SeededDrop(p["drop_features"], p["drop_seed"])
        self.feature_repeats = p["feature_repeats"] if p["feature_repeats"] > 0 else (1 if p["lockstep"] else 2)
        self.arrivals_by_step: dict[int, dict[int, int]] = {}  # step -> sender -> feature messages that arrived
        self.sent_commands = collections.deque(maxlen=COMMAND_LOG)  # (node clock s, world velocity m/s)
        self._last_log: dict[str, float] = {}

        feature_qos = (topics.FEATURES_LOCKSTEP if p["lockstep"] else topics.FEATURES_REALTIME_DELAYED
                       if self.controller.delayed else topics.FEATURES_REALTIME)
        self.feature_qos = feature_qos
        self.feature_pub = self.create_publisher(Float64MultiArray, topics.FEATURES, feature_qos)
        assignment_qos = topics.ASSIGNMENT_LOCKSTEP if p["lockstep"] else topics.ASSIGNMENT_REALTIME
        self.assignment_pub = self.create_publisher(Float64MultiArray, topics.ASSIGNMENT, assignment_qos)
        self.fleet_key = FleetKey.load_optional(p["fleet_key"])
        if self.fleet_key is None:
            _warn_open_fleet(self.get_logger())
        self.feature_bus, self.assignment_bus = buses if buses is not None else (
            feature_bus(self, self.vector_sizes, feature_qos, self.fleet_key),
            assignment_bus(self, policy.config.assignment, None, assignment_qos, self.fleet_key))
        self.cmd_type = TwistStamped if p["twist_stamped"] else Twist
        self.cmd_template = state.command_template(p["twist_stamped"], f"{topics.robot_namespace(robot_id)}/base_link")
        self.cmd_pub = self.create_publisher(self.cmd_type, p["cmd_vel_topic"], topics.STATE)
        self.diag_pub = self.create_publisher(String, topics.DIAGNOSTICS, topics.STATE)
        self.ros_diag_pub = self.create_publisher(DiagnosticArray, topics.ROS_DIAGNOSTICS, topics.STATE)
        sensed = topics.STATE if p["lockstep"] else topics.SENSOR  # asynchronous: the newest, not a queue
        self.create_subscription(Odometry, p["odom_topic"], self._delayed(self._on_odom), sensed, raw=True)
        if self.fleet_key is None:
            self.create_subscription(PoseArray, p["poses_topic"], self._delayed(self._on_poses), sensed, raw=True)
            self.create_subscription(PoseArray, p["goals_topic"], self._on_goals, topics.LATCHED)
            self.create_subscription(Bool, topics.ESTOP, self._on_estop, topics.LATCHED)
            self.create_subscription(Float64MultiArray, p["obstacles_topic"], self._on_obstacles, topics.LATCHED)
        else:  # a keyed fleet acts on its signed poses, goals, e-stop and obstacles only (gpg_msgs_py.signed_state): the
            # standard topics (which its own nodes publish too, for tools) are not even read
            self.newer_stamps = signed_state.NewerStamps()
            signed_sensed = topics.STATE if p["lockstep"] else topics.SIGNED_SENSOR  # a queue: topics.py says why
            self.create_subscription(Float64MultiArray, signed_state.POSES_SIGNED,
                                     self._delayed(self._on_signed_poses), signed_sensed, raw=True)
            self.create_subscription(Float64MultiArray, signed_state.GOALS_SIGNED, self._on_signed_goals,
                                     topics.SIGNED_LATCHED, raw=True)
            self.create_subscription(Float64MultiArray, signed_state.ESTOP_SIGNED, self._on_signed_estop,
                                     topics.SIGNED_LATCHED, raw=True)
            self.create_subscription(Float64MultiArray, signed_state.OBSTACLES_SIGNED, self._on_signed_obstacles,
                                     topics.SIGNED_LATCHED, raw=True)
        self.receive_features = self._delayed(self._on_features)  # what the buses hand a message to
        self.receive_assignment = self._delayed(self._on_assignment)
        self.alarms = Alarms(self._now)  # every timer of the node clock (gpg_ros.alarms: none of rclpy's)
        if self.delay_line.active:
            self.alarms.create(self.dt / 10, lambda: self.delay_line.release(self._now()))
        self.alarms.create(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if p["hop_deadline"] < 0:
            p["hop_deadline"] = 0.5 if p["lockstep"] else self.dt / 4
        # Timers run only while they have something to do (periodic checks took 50 idle real-time agents 0.27
        # cores). A round's deadline: checked every half deadline while a step waits (it waits 1-1.5 deadlines)
        self.deadline_timer = self.alarms.create(max(0.005, p["hop_deadline"] / 2), self._check_deadline,
                                                 autostart=False)
        self._pumping = False
        self.round_deadline = self.alarms.create(max(0.005, p["hop_deadline"] / 2), self._check_round_deadline,
                                                 autostart=False)  # lockstep: the wait of an assignment round
        rate = p["control_rate"] if p["control_rate"] > 0 else 1.0 / self.dt
        self.min_period = 0.0 if p["lockstep"] else 0.9 / rate  # real time: at most control_rate steps per s
        self.alarms.create(1.0, self._try_begin_step)  # only warns while nothing has arrived
        self.stale_timer = None  # real time: a one-shot at the next step's stale moment (_arm_stale_step)
        if not p["lockstep"]:
            self.stale_timer = self.alarms.create(self.dt, self._step_on_time, autostart=False, periodic=False)
            self._arm_stale_step()
        self.ticks = start_ticks(self, [self]) if own_ticks else None  # else the agent host ticks it
        if self.assigned:
            warm_up(self.config)  # the compiled round loaded now, not in the first steps
        self.get_logger().info(f"robot_{robot_id}: policy {policy_path}, {self.controller.rounds} exchange rounds "
                               f"per step, {'lockstep' if p['lockstep'] else 'real time'}")

    # ----- time, parameters -----
    def _now(self) -> float:
        """The node clock, s: simulated time under use_sim_time. All control timing uses it. (Read from the
        clock's handle, as Clock.now() does, without building a Time: a tenth of the cost, read ~10 times a step.)"""
        clock = self.get_clock().handle
        with clock:
            return clock.get_now().nanoseconds * 1e-9

    def _speed_limit(self, max_speed: float) -> float:
        """m/s: `max_speed` when set (> 0) and below the policy's v_max, else v_max."""
        return min(max_speed, self.dynamics.v_max) if max_speed > 0 else self.dynamics.v_max

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """max_speed (m/s, >= 0; 0: the policy's) and shield, while the node runs: checked by the rule they were
        started with (gpg_ros.agent_parameters); rclpy refuses the read-only rest."""
        values = {}
        for parameter in parameters:
            if parameter.name not in agent_parameters.BY_NAME:
                continue
            try:
                values[parameter.name] = agent_parameters.BY_NAME[parameter.name].check(parameter.value)
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
        for name, value in values.items():
            if name == "max_speed":
                self.params["max_speed"] = value
                self.v_max = self._speed_limit(value)
                self.get_logger().info(f"max_speed now {self.v_max:g} m/s")
            elif name == "shield":
                self.params["shield"] = value
                self.get_logger().info(f"safety filter {'on' if value else 'OFF'}")
        return SetParametersResult(successful=True)

    def _delayed(self, callback):
        """`callback`, or `callback` behind the receive delay line when one is set."""
        if not self.delay_line.active:
            return callback
        return lambda message: self.delay_line.push(self._now(), callback, message)

    # ----- logging -----
    def _warn(self, kind: str, text: str) -> None:
        now = time.monotonic()  # rate limit of log lines only, never control
        if now - self._last_log.get(kind, -math.inf) >= LOG_EVERY_S:
            self._last_log[kind] = now
            self.get_logger().warning(text)

    # ----- inputs -----
    def _on_goals(self, msg: PoseArray) -> None:
        try:
            goals = state.decode_points(msg, "goal")
        except state.StateRejected as error:
            self._warn("goals", f"ignoring the goal list: {error}")
            return
        self._take_goal_list(goals, msg.header.stamp)

    def _signed_points(self, topic: str, what: str, data: bytes):
        """(stamp, [N, 2] m) of a keyed fleet's signed poses or goals (gpg_msgs_py.signed_state), authenticator and
        stamp checked; None, the refusal counted, otherwise."""
        try:
            stamp_s, points = signed_state.read_points(topic, self.fleet_key, data, self.newer_stamps)
        except signed_state.StateRefused as refused:
            self._count_refused(refused, what)
            return None
        return state.seconds_to_stamp(stamp_s), points

    def _on_signed_goals(self, data: bytes) -> None:
        signed = self._signed_points(signed_state.GOALS_SIGNED, "a goal list", data)
        if signed is None:
            return
        stamp, goals = signed
        if len(goals) == 0:
            self._warn("goals", "ignoring the goal list: it is empty")
            return
        self._take_goal_list(goals, stamp)

    def _take_goal_list(self, goals: np.ndarray, stamp) -> None:
        latest = self.pending_goals[1] if self.pending_goals is not None else self.goals
        if latest is not None and goals.shape == latest.shape and np.array_equal(goals, latest):
            return  # the list in force (or coming) again
        if self.goals is not None:
            self.get_logger().info(f"new goal list of {len(goals)} goals: a new epoch of the assignment")
        in_force = state.step_of(stamp, self.dt)  # lockstep: from the step of its stamp, as in gpg-eval
        if self.params["lockstep"] and self.goals is not None and (self.step is None or self.step < in_force):
            self.pending_goals = (in_force, goals)
        else:
            self._take_goals(goals)
        if self.params["lockstep"]:
            self._try_begin_step()  # a step may have waited for the goals

    def _take_goals(self, goals: np.ndarray) -> None:
        """The goal list in force from now on: a new epoch of the assignment."""
        self.goals, self.pending_goals = goals, None
        if self.schedule is not None:
            self.schedule.assignment.new_goals(goals)

    def _start_assignment(self, num_robots: int) -> None:
        """At the first poses (the swarm's size known): this robot's share of the assignment, its rounds."""
        assignment = RobotAssignment(self.config, self.robot_id, num_robots)
        self.schedule = AssignmentSchedule(assignment, self.params["lockstep"], self.dt, self.params["hop_deadline"])
        self.num_robots = num_robots
        if self.goals is not None:
            assignment.new_goals(self.goals)
        if not self.params["lockstep"] and self.poses is not None:
            self.schedule.follow(self.poses[1])  # subscribe now, before the clock starts (AssignmentSchedule.follow)
            self._follow_assignment()

    def _on_estop(self, msg: Bool) -> None:
        """E-stop: zero now (a step under way is abandoned) and every control period while it holds."""
        self._set_estop(bool(msg.data))

    def _on_signed_estop(self, data: bytes) -> None:
        """A keyed fleet's e-stop (gpg_msgs_py.signed_state), its authenticator and stamp checked."""
        try:
            _, on = signed_state.read_estop(self.fleet_key, data, self.newer_stamps)
        except signed_state.StateRefused as refused:
            self._count_refused(refused, "an e-stop")
            return
        self._set_estop(on)

    def _set_estop(self, on: bool) -> None:
        if on == self.estop:
            return
        self.estop = on
        self.get_logger().warning("e-stop: commanding zero" if self.estop else "e-stop released: resuming")
        if self.estop:
            if self.step is not None:
                self.last_step, self.step = self.step, None
            self._publish_command(np.zeros(2), self.poses[2] if self.poses is not None else Time())

    def _on_obstacles(self, msg: Float64MultiArray) -> None:
        try:
            self.obstacles = state.decode_obstacles(msg)
        except state.StateRejected as error:
            self._warn("obstacles", f"ignoring the obstacle list: {error}")

    def _on_signed_obstacles(self, data: bytes) -> None:
        """A keyed fleet's obstacle list (gpg_msgs_py.signed_state), its authenticator and stamp checked."""
        try:
            self.obstacles = signed_state.read_obstacles(self.fleet_key, data, self.newer_stamps)[1]
        except signed_state.StateRefused as refused:
            self._count_refused(refused, "an obstacle list")

    def _on_odom(self, data: bytes) -> None:
        """Own odometry, decoded from its CDR bytes (cdr.odometry_from_cdr)."""
        try:
            sec, nanosec, raw = cdr.odometry_from_cdr(data)
        except cdr.CdrError as error:
            self._warn("odom", f"ignoring odometry on {self.params['odom_topic']}: {error}")
            return
        if not all(math.isfinite(v) for v in raw):
            self._warn("odom", f"ignoring odometry with non-finite values on {self.params['odom_topic']}: holding still")
            self.odom = None
            return
        x, y, qx, qy, qz, qw, vx, vy, wz = raw
        yaw = self.odom_frame.heading(state.quaternion_to_yaw(qx, qy, qz, qw))
        position = self.odom_frame.point([x, y])
        body_velocity = [vx, vy]
        if self.params["drive_model"] == "unicycle":  # the robot is its look-ahead point
            position, body_velocity = lookahead_point(position, yaw, body_velocity, wz, self.params["lookahead"])
        velocity = body_from_world(body_velocity, -yaw)  # body -> world
        self.odom = (state.step_of(Time(sec=sec, nanosec=nanosec), self.dt), position, yaw, velocity)
        if self.params["lockstep"]:
            self._try_begin_step()  # in real time the newest odometry is used when poses arrive

    def _on_poses(self, data: bytes) -> None:
        """Swarm poses, decoded from their CDR bytes (every agent gets every pose, every step)."""
        try:
            sec, nanosec, points = cdr.pose_array_from_cdr(data)
        except cdr.CdrError as error:
            self._warn("poses", f"ignoring swarm poses: {error}")
            return
        self._take_poses(sec, nanosec, points)

    def _on_signed_poses(self, data: bytes) -> None:
        signed = self._signed_points(signed_state.POSES_SIGNED, "swarm poses", data)
        if signed is not None:
            stamp, points = signed
            self._take_poses(stamp.sec, stamp.nanosec, points)

    def _take_poses(self, sec: int, nanosec: int, points: np.ndarray) -> None:
        if not np.isfinite(points).all():
            bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
            self._warn("poses", f"ignoring swarm poses: entry {bad} is not finite")
            return
        if self.swarm_size is not None and len(points) != self.swarm_size:
            self._warn("swarm size", f"ignoring swarm poses of {len(points)} robots: this swarm has "
                                     f"{self.swarm_size} (another run or fleet on this ROS domain?)")
            return
        stamp = Time(sec=sec, nanosec=nanosec)
        if self.poses is not None and (self.poses[2].sec, self.poses[2].nanosec) == (sec, nanosec):
            return  # a repeat (the simulator's sensor_repeats) of the poses already here
        self.swarm_size = len(points)  # the first poses fix it: the assignment's tables are made for it
        self.last_poses_at = self._now()
        self.pose_age.arrived(state.stamp_to_seconds(stamp), self.last_poses_at)
        self.poses = (state.step_of(stamp, self.dt), points, stamp)
        if self.assigned and self.schedule is None:
            self._start_assignment(len(points))
        if self.params["lockstep"] and self.step is not None and self.poses[0] > self.step:
            self._cut_step()
        self._try_begin_step()

    def _cut_step(self) -> None:
        """Lockstep: poses of a newer step came while this one still waits for neighbours, so the
        simulator gave up on this step (command_timeout): end it now with what was heard, as its hop
        deadlines would, and let the next start on the new poses. Without this an agent that fell
        behind once (a neighbour that started late) stayed behind: its neighbours' messages of the
        newer steps were too far ahead to keep, every round then ran to its deadline, and the run crawled
        at one step per command_timeout."""
        self.stats["steps_cut"] += 1
        self._warn("cut", f"step {self.step} cut short: the simulator is at step {self.poses[0]} already")
        while self.controller.exchanging:
            self._absorb(self._heard(*self.controller.current_round))
            if self.controller.exchanging:
                self._send_round()
        self._finish_step(publish=False)

    # ----- the step -----
    def _arm_stale_step(self) -> None:
        """Real time: wake `_step_on_time` once, at (k + STALE_STEP_AFTER) dt on the node clock for the next step
        k past the last begun that is not yet stale (a one-shot alarm)."""
        now = self._now()  # the next stale moment strictly after now: a wait of ~0 under sim time (whose clock
        due = max(self.last_step + 1, math.floor(now / self.dt - STALE_STEP_AFTER + 1e-6) + 1)  # stands still
        wait = (due + STALE_STEP_AFTER) * self.dt - now  # between ticks) fired the timer again and again
        self.stale_timer.reset(max(1e-3, wait))

    def _step_on_time(self) -> None:
        """Real time: a step whose poses were lost (best effort) starts anyway, STALE_STEP_AFTER dt after it
        was due, on the newest poses this robot has; their age widens the safety margin (pose_age), and
        the step number k = floor(t / dt) of the node clock is the one the neighbours that got the poses use."""
        self.stale_timer.cancel()
        now = self._now()
        due = int(math.floor(now / self.dt + 1e-6))
        if (self.step is None and self.poses is not None and due > self.last_step and due > self.poses[0]
                and now - due * self.dt >= STALE_STEP_AFTER * self.dt - 1e-9):
            self._try_begin_step(due)
        if self.stale_timer.is_canceled():  # (a step begun here has armed it already)
            self._arm_stale_step()

    def _try_begin_step(self, step_on_time: int | None = None) -> None:
        if self.step is not None or (self.schedule is not None and self.schedule.lockstep and self.schedule.pending):
            return  # a step under way, or (lockstep) the assignment rounds after the last
        if self.poses is None:
            if not self.params["lockstep"]:
                self._warn("poses", f"waiting for swarm poses on {self.params['poses_topic']}")
            return
        step, points, stamp = self.poses
        step = step if step_on_time is None else step_on_time
        if step <= self.last_step or self._now() - self.step_started < self.min_period:
            return
        if self.estop:
            self._publish_command(np.zeros(2), stamp)
            self.last_step, self.step_started = step, self._now()
            if self.schedule is not None and self.schedule.lockstep:  # the others' rounds await this robot's
                self._start_rounds(step, points)
            return
        if self.odom is None:
            return
        odom_step, position, yaw, velocity = self.odom
        if self.params["lockstep"] and odom_step != step:
            return  # wait for the odometry of the same step
        if self.robot_id >= len(points):
            self._warn("id", f"robot_{self.robot_id} is not in the swarm poses ({len(points)} robots): holding still")
            self._publish_command(np.zeros(2), stamp)
            self.last_step = step
            return
        if self.goals is None and self.params["lockstep"]:  # the simulator waits for this robot's command: a
            # step without the goals would hold it still and leave its neighbours without its messages
            if self._now() - self.last_poses_at >= SILENT_ERROR_S:  # (the 1 s timer retries)
                self._warn("goals", f"waiting for the goal list on {self.params['goals_topic']}")
            return
        if self.goals is None or len(self.goals) == 0:
            self._warn("goals", "the goal list is empty or has not arrived: holding still")
            self._publish_command(np.zeros(2), stamp)
            self.last_step = step
            return
        if self.pending_goals is not None and step >= self.pending_goals[0]:
            self._take_goals(self.pending_goals[1])
        points = points.copy()
        points[self.robot_id] = position
        self.points = points
        now = self._now()
        if self.step_started > -math.inf:
            self.step_intervals.append(now - self.step_started)
        self.step_started = now
        self.step_wall_started = time.perf_counter()  # measured (latency_s), never acted on
        self.step = step
        self.stamp = stamp
        self.yaw = yaw
        self.velocity = velocity
        self.odom_step = odom_step
        with self.assignment_cpu:
            held = self.schedule.assignment.goal(points) if self.schedule is not None else -1
        self.controller.begin_step(points, velocity, self.goals, self.obstacles, held,
                                   stamp=state.stamp_to_seconds(stamp), step=step)
        self.followed = (self.controller.followed(FOLLOW_MARGIN_M) if self.controller.delayed
                         else list(self.controller.neighbours))
        replayed = self.feature_bus.follow(self, self.followed)
        oldest = step - self.oldest_delayed if self.controller.delayed else step  # delayed: the step before (real time: older)
        self.inbox = {key: value for key, value in self.inbox.items() if key[0] >= oldest}
        self.arrivals_by_step = {k: v for k, v in self.arrivals_by_step.items() if k >= oldest}
        self.heard_total = 0
        if self.stale_timer is not None:
            self._arm_stale_step()
        self._start_round()
        for item in replayed:  # as DDS would replay a new reader's history: after this callback
            self.feature_bus.deliver(item, self)

    def _send_round(self) -> None:
        """Publish this robot's message of the current round (feature_repeats copies)."""
        layer, hop = self.controller.current_round
        data = wire.encode_cdr(wire.FeatureMessage(self.robot_id, self.step, layer, hop, self.controller.outgoing()),
                               self.fleet_key)
        for _ in range(self.feature_repeats):
            self.feature_pub.publish(data)
        self.round_started = self._now()

    def _start_round(self) -> None:
        while self.controller.exchanging:
            self._send_round()
            heard = self._heard(*self.controller.current_round)
            if not all(j in heard for j in self.controller.neighbours):
                self.deadline_timer.reset()
                return  # wait for messages or the deadline
            self._absorb(heard)
        if self.controller.delayed and self.params["lockstep"]:
            self.round_started = self._now()  # the deadline of the wait for the step before's messages
            if not self._previous_step_heard():
                self.deadline_timer.reset()
                return
        self._finish_step()

    def _previous_messages(self) -> dict[int, wire.FeatureMessage]:
        """Delayed: the messages of the step before that came (layer 0, either hop); in real time, of each robot
        that sent none of that step, its newest of the `oldest_delayed` steps before (a robot that skipped a step
        or whose message is late: whatever has come, rather than nothing)."""
        heard, older = {}, {}
        for (step, layer, _), messages in self.inbox.items():
            if layer != 0 or step >= self.step:
                continue
            if step == self.step - 1:
                heard.update(messages)
            else:
                for sender, message in messages.items():
                    if sender not in older or older[sender].step < step:
                        older[sender] = message
        return older | heard

    def _previous_step_heard(self) -> bool:
        """Delayed, lockstep: every neighbour has its message of the step before here (none at the first step)."""
        heard = self._previous_messages()
        return self.step <= 0 or all(j in heard for j in self.controller.neighbours)

    def _heard(self, layer: int, hop: int) -> dict[int, wire.FeatureMessage]:
        """Neighbours' messages of this round: of this step; in real time, where missing, of the next
        (a robot whose clock phase put it on the newer poses already)."""
        heard = dict(self.inbox.get((self.step, layer, hop), {}))
        for offset in self.step_window[1:]:
            for j, vector in self.inbox.get((self.step + offset, layer, hop), {}).items():
                heard.setdefault(j, vector)
        return heard

    def _absorb(self, heard: dict[int, wire.FeatureMessage]) -> None:
        missed = self.controller.absorb({j: m.vector for j, m in heard.items()})  # (real time: a next step's
        self.heard_total += len(self.controller.neighbours) - len(missed)  # vector may stand in for this step's)
        self.period["rounds"] += 1
        self.period["heard"] += len(self.controller.neighbours) - len(missed)
        self.period["expected"] += len(self.controller.neighbours)
        if missed:
            self.stats["hops_late"] += 1
            self.period["late_rounds"] += 1

    def features_rejected(self, error: wire.FeatureRejected) -> None:
        """A message from a robot this one follows could not be read, or a keyed fleet refused it (the feature
        bus decodes it once)."""
        if isinstance(error, wire.FeatureRefused):
            self._count_refused(error, "a feature message")
            return
        self._count_rejected(error, "a feature message")

    def _count_rejected(self, error: Exception, what: str) -> None:
        """A robot message that cannot be read (`error`, with the robot whose topic it came on, `topic_of`, when
        the bus knows it): counted, one WARN line per kind of problem and sender every LOG_EVERY_S (the line is
        built only then)."""
        self.stats["rejected"] += 1
        sender = getattr(error, "topic_of", None)
        self._warn_about_sender(("rejected", _problem(error), sender), sender, lambda where: (
            f"rejected {what}{where}: {error} ({self.stats['rejected']} rejected in all)"))

    def _count_refused(self, refused, what: str) -> None:
        """A message the fleet key refused (`refused`: a Refused with its cause, and the robot whose topic it came
        on, `topic_of`, for robot messages): counted by cause, one WARN line per cause and sender every
        LOG_EVERY_S (the line is built only then: a flood costs a count each)."""
        cause, sender = refused.cause, getattr(refused, "topic_of", None)
        self.refused[cause] += 1
        self._warn_about_sender(("refused", cause, sender), sender, lambda where: (
            f"refused {what}{where}: {refused} ({self.refused[cause]} refused for this cause so far)"))

    def _warn_about_sender(self, key: tuple, sender: int | None, line) -> None:
        """One WARN line per `key` every LOG_EVERY_S; `line(where)` (where: " on robot_<sender>'s topic", or ""
        when the sender is not known) is built only when it is written."""
        if time.monotonic() - self._last_log.get(key, -math.inf) >= LOG_EVERY_S:
            self._warn(key, line(f" on robot_{sender}'s topic" if sender is not None else ""))

    def _on_features(self, message: wire.FeatureMessage) -> None:
        """A followed robot's feature message, decoded by the feature bus; this robot's own checks first."""
        if self.feature_drop():
            return
        try:
            wire.check_receiver(message, known_senders=range(len(self.poses[1])) if self.poses is not None else None,
                                current_step=self._newest_step(message.step))
        except wire.FeatureRejected as error:
            self.features_rejected(error)
            return
        current = self.step if self.step is not None else self.last_step + 1
        if message.step < current - (self.oldest_delayed if self.controller.delayed else 0):  # (_previous_messages)
            return  # too late to use
        round_inbox = self.inbox.setdefault((message.step, message.layer, message.hop), {})
        if message.sender in round_inbox:
            return  # a repeat (feature_repeats) of a message already here
        arrivals = self.arrivals_by_step.setdefault(message.step, {})
        arrivals[message.sender] = arrivals.get(message.sender, 0) + 1
        round_inbox[message.sender] = message
        if (self.step is not None and self.controller.delayed and not self.controller.exchanging
                and message.step == self.step - 1 and self._previous_step_heard()):
            self._finish_step()  # lockstep: the last message of the step before that it waited for
            return
        if self.step is not None and message.step - self.step in self.step_window and self.controller.exchanging:
            layer, hop = self.controller.current_round
            heard = self._heard(layer, hop)
            if (message.layer, message.hop) == (layer, hop) and all(j in heard for j in self.controller.neighbours):
                self._absorb(heard)
                self._start_round()

    def _newest_step(self, step: int) -> int:
        """The step a feature message of `step` may be at most MAX_STEPS_AHEAD ahead of: this robot's own (under
        way, or the last); in real time at least the node clock's, floor(t / dt), since a robot behind on its
        poses (a loaded agent host) hears neighbours on newer ones: 100 robots at rate 1 on 2 cores had those
        messages rejected as from the future. (The clock is read only for a message past this robot's own.)"""
        own = self.step if self.step is not None else self.last_step
        if self.params["lockstep"] or step <= own + wire.MAX_STEPS_AHEAD:
            return own
        return max(own, int(math.floor(self._now() / self.dt + 1e-6)))

    def _check_deadline(self) -> None:
        """While a step waits (the timer runs only then): end a round, or the wait for the step before's
        messages, that has waited `hop_deadline`, with what was heard."""
        if self.step is None:
            self.deadline_timer.cancel()
            return
        if self.controller.delayed and not self.controller.exchanging:  # lockstep: waiting for the step before's
            if self._now() - self.round_started >= self.params["hop_deadline"] - 1e-9:  # messages
                self.stats["hops_late"] += 1
                self.period["late_rounds"] += 1
                self._finish_step()
            return
        if not self.controller.exchanging:
            return
        if self._now() - self.round_started >= self.params["hop_deadline"] - 1e-9:
            layer, hop = self.controller.current_round
            self._absorb(self._heard(layer, hop))
            self._start_round()

    def _finish_step(self, publish: bool = True) -> None:
        """End the step: the command (published unless the simulator has moved past the step), the step's
        diagnostics; in lockstep then the assignment's rounds of the step."""
        age = self.pose_age.age(state.stamp_to_seconds(self.stamp), self._now())
        in_flight = None if self.params["lockstep"] else commands_in_flight(self.sent_commands, self.odom_step,
                                                                             self._now(), self.dt)
        if self.adaptive_margin:
            self.controller.robot_radius = self.protected_radius + stale_margin(self.v_max, age, in_flight)
        if not self.params["lockstep"] and self.step_intervals:  # the command stays until the next one lands
            self.controller.command_hold_s = min(max(self.step_intervals), MAX_HOLD_S)
        if self.controller.delayed:
            previous = self._previous_messages()
            self.controller.take_messages({j: m.vector for j, m in previous.items()})
            wanted = set(self.controller.neighbours)
            self.heard_total = sum(1 for j in previous if j in wanted)
            self.period["rounds"] += 1
            self.period["heard"] += self.heard_total
            self.period["expected"] += len(wanted)
        command = self.controller.finish_step(safe=self.params["shield"], in_flight=in_flight)
        if self.controller.delayed:
            self._send_round()  # the step's one message, before its command: the simulator's next step waits for that
        arrivals = self.arrivals_by_step.pop(self.step - 1 if self.controller.delayed else self.step, {})
        if publish:  # a cut step's command would answer poses the simulator has left behind
            self._publish_command(velocity_from_command(self.dynamics, self.velocity, command), self.stamp)
        latency = time.perf_counter() - self.step_wall_started
        self.period["steps"] += 1
        self.period["pose_age_s"] = max(self.period["pose_age_s"], age)
        self.diag_pub.publish(cdr.string_to_cdr(json.dumps({
            "robot": self.robot_id, "step": self.step, "neighbours": self.controller.neighbours,
            "listening": self.followed,
            "heard": self.heard_total, "received": sum(arrivals.get(j, 0) for j in self.controller.neighbours),
            "from_others": sum(n for j, n in arrivals.items() if j not in self.followed),
            "goal": self.controller.goal, "rounds": self.controller.rounds, "obstacles": len(self.obstacles),
            **self._assignment_state(),
            "assignment_cpu_s": round(self.assignment_cpu.seconds, 6),
            "hops_late": self.stats["hops_late"], "rejected": self.stats["rejected"], "refused": dict(self.refused),
            "steps_cut": self.stats["steps_cut"], "latency_s": round(latency, 6), "pose_age_s": round(age, 6)})))
        self.last_step = self.step
        self.step = None
        self.deadline_timer.cancel()
        if self.schedule is not None and self.schedule.lockstep:
            self._start_rounds(self.last_step, self.points)
        self._try_begin_step()

    # ----- the assignment -----
    def _assignment_state(self) -> dict:
        """The assignment's fields of a step's diagnostics."""
        if self.schedule is None:
            return {"planned": False, "generation": 0, "known": 0, "assignment_rounds": 0}
        state = self.schedule.assignment.state
        return {"planned": bool(state.planned[0, 0]), "idle": self.schedule.assignment.idle,
                "generation": int(state.generation[0, 0]), "digest": int(state.digest[0, 0]),
                "known": int(state.table.known[0, 0].sum()), "assignment_rounds": self.schedule.rounds_run}

    def assignment_tick(self) -> None:
        """Real time: the assignment's round of this period, on the newest poses (own position from odometry), but
        when the schedule lets an idle robot skip it (AssignmentSchedule.skips)."""
        now = self._now()
        if self.schedule is None or self.schedule.lockstep or self.poses is None or self.estop or self.schedule.skips(now):
            return
        with self.assignment_cpu:
            points = self.poses[1].copy()
            if self.odom is not None and self.robot_id < len(points):
                points[self.robot_id] = self.odom[1]
            unhearable = self.assignment_bus.unmatched(self.schedule.following)  # silence of these not counted
            self._publish_assignment(self.schedule.run(now, points, unhearable), self.schedule.rounds_run - 1)
            self._follow_assignment()

    def _start_rounds(self, step: int, points: np.ndarray) -> None:
        """Lockstep: the assignment rounds of control step `step`, after its command."""
        self.schedule.start_step(step, points, self._now())
        self._follow_assignment()
        self._pump_rounds()

    def _pump_rounds(self) -> None:
        """Lockstep: run the step's assignment rounds while their messages are here; arm the deadline otherwise.
        (Not re-entered: a message replayed to a new subscription lands in the schedule, and the loop goes on.)"""
        if self._pumping:
            return
        self._pumping = True
        try:
            with self.assignment_cpu:
                schedule = self.schedule
                while schedule.pending:
                    if not schedule.ready(self._now()):
                        self.round_deadline.reset()
                        return
                    round_, message = schedule.run_next(self._now())
                    self._publish_assignment(message, round_)
                    self._follow_assignment()
                self.round_deadline.cancel()
        finally:
            self._pumping = False
        self._try_begin_step()

    def _check_round_deadline(self) -> None:
        if self.schedule is not None and self.schedule.pending:
            self._pump_rounds()
        else:
            self.round_deadline.cancel()

    def _publish_assignment(self, message, round_: int) -> None:
        """Publish this robot's assignment message of a round (lockstep: a silent marker when it has none)."""
        if message is not None:
            data = assignment_wire.encode_cdr(message, self.fleet_key)
        elif self.params["lockstep"]:
            data = assignment_wire.encode_silent_cdr(self.robot_id, round_, key=self.fleet_key)
        else:
            return
        for _ in range(self.feature_repeats):
            self.assignment_pub.publish(data)

    def _follow_assignment(self) -> None:
        """Receive the assignment messages of exactly the robots the schedule follows."""
        for item in self.assignment_bus.follow(self, self.schedule.following):
            self.assignment_bus.deliver(item, self)

    def assignment_rejected(self, error: assignment_wire.AssignmentRejected) -> None:
        """A followed robot's assignment message could not be read, or a keyed fleet refused it (the bus decodes
        it once)."""
        if isinstance(error, assignment_wire.AssignmentRefused):
            self._count_refused(error, "an assignment message")
            return
        self._count_rejected(error, "an assignment message")

    def _on_assignment(self, received: assignment_wire.Received) -> None:
        """A followed robot's assignment message (or lockstep silent marker), decoded by the bus; in lockstep it
        may complete the step's pending round (the rounds meter themselves, the step they let begin is not the
        assignment's CPU)."""
        if self.schedule is None or self.feature_drop():
            return
        with self.assignment_cpu:
            try:
                assignment_wire.check_receiver(received, self.num_robots)
            except assignment_wire.AssignmentRejected as error:
                self.assignment_rejected(error)
                return
            message = received.message
            self.schedule.hear(received.sender, received.round, message)
            if not self.schedule.lockstep:
                self.schedule.note_news(message)  # news: the next round runs, not only the next keep-alive
                return
        if self.schedule.pending and self.step is None:
            self._pump_rounds()

    def _publish_command(self, velocity: np.ndarray, stamp: Time) -> None:
        """Planar world velocity (m/s) -> cmd_vel in the robot's drive model (bytes patched into a
        template serialized once: building a message object per step cost more than the policy)."""
        yaw = getattr(self, "yaw", 0.0)
        velocity = clip_norm(np.asarray(velocity, dtype=np.float64), self.v_max)  # max_speed, settable at run time
        self.sent_commands.append((self._now(), velocity))
        if self.params["drive_model"] == "unicycle":
            vx, omega = unicycle_from_planar(velocity, yaw, self.params["lookahead"], self.v_max,
                                             self.params["max_angular_speed"])
            vy = 0.0
        else:
            vx, vy = (float(v) for v in body_from_world(velocity, yaw))
            omega = 0.0
        fields = {"vx": float(vx), "vy": vy, "wz": float(omega)}
        if self.params["twist_stamped"]:  # the stamp of the poses the command answers
            fields.update(sec=stamp.sec, nanosec=stamp.nanosec)
        self.cmd_pub.publish(self.cmd_template.render(**fields))

    def _publish_diagnostics(self) -> None:
        """This agent's /diagnostics status over the last period (see the module docstring)."""
        now, period = self._now(), self.period
        silent = self.last_poses_at is None or now - self.last_poses_at > SILENT_ERROR_S
        late_share = period["late_rounds"] / period["rounds"] if period["rounds"] else 0.0
        if silent or self.goals is None:
            level, message = ERROR, ("no swarm poses for a second" if silent else "no goal list")
        elif self.estop:
            level, message = WARN, "e-stop: commanding zero"
        elif late_share > LATE_WARNING:
            level, message = WARN, f"{late_share:.0%} of the rounds short of a neighbour"
        elif period["tick_gap_s"] > LAG_WARNING_S:
            level, message = WARN, f"its process fell {period['tick_gap_s']:.2f} s behind (CPU starved?)"
        elif period["pose_age_s"] > 2 * self.dt:
            level, message = WARN, f"acting on poses {period['pose_age_s']:.2f} s old"
        else:
            level, message = OK, "running"
        name = topics.robot_namespace(self.robot_id)
        self.ros_diag_pub.publish(diagnostic_array(now, [diagnostic_status(
            f"{name}: agent", name, level, message, steps=period["steps"], rounds=period["rounds"],
            rounds_late=period["late_rounds"], neighbours_heard=f"{period['heard']}/{period['expected']}",
            pose_age_s=round(period["pose_age_s"], 3), process_lag_s=round(period["tick_gap_s"], 3),
            goal=self.controller.goal, estop=self.estop,
            features_dropped=self.feature_drop.dropped, rejected=self.stats["rejected"],
            **{f"refused_{cause.replace(' ', '_')}": count for cause, count in sorted(self.refused.items())})]))
        self.period = {key: 0 for key in period} | {"pose_age_s": 0.0, "tick_gap_s": 0.0}

    def begin_close(self) -> None:
        """On exit, first (runtime.shutdown calls it for every agent of the process before any close): command
        zero."""
        stamp = self.poses[2] if self.poses is not None else Time()
        self._publish_command(np.zeros(2), stamp)
        self.zero_sent_at = time.monotonic()

    def close(self) -> None:
        """On exit: give the zero command EXIT_ACK_TIMEOUT_S from when it went out to be acknowledged (one
        process's agents wait together: about 0.5 s in all, not 0.5 s each while the simulator is stopping)."""
        if self.zero_sent_at is None:
            self.begin_close()
        left = self.zero_sent_at + EXIT_ACK_TIMEOUT_S - time.monotonic()
        if left > 0:
            self.cmd_pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


TICK_S = 0.005  # wall s between looks at the node clock for due alarms and the next assignment round


def start_ticks(clock_node, agents):
    """One steady-clock timer that, every TICK_S of wall time, reads `clock_node`'s clock (simulated time under
    use_sim_time; the agents of a process share it) and runs each agent's due alarms (gpg_ros.alarms), then,
    once for every new round number, each agent's real-time assignment round (RobotAgent.assignment_tick).
    A tick later than 2 TICK_S is the process falling behind (CPU starved): the gap goes to each agent's
    diagnostics (process_lag_s). Nothing here is an rclpy timer on simulated time (gpg_ros.alarms says why)."""
    spec = agents[0].config.assignment
    last = [None]
    ticked = [time.monotonic()]

    def tick() -> None:
        wall = time.monotonic()
        gap, ticked[0] = wall - ticked[0], wall
        if gap > 2 * TICK_S:  # the process fell behind: each agent's diagnostics report the longest gap
            for agent in agents:
                agent.period["tick_gap_s"] = max(agent.period["tick_gap_s"], gap)
        now = clock_node._now()
        for agent in agents:
            agent.alarms.poll(now)
        number = round_of(spec, now)
        if number != last[0]:
            last[0] = number
            for agent in agents:
                agent.assignment_tick()

    return clock_node.create_timer(TICK_S, tick, clock=RclpyClock(clock_type=ClockType.STEADY_TIME))


def _problem(error: Exception) -> str:
    """The kind of a rejection: its text with the numbers taken out, so that a flood of random messages (each
    naming other values) still logs one line per kind of problem every LOG_EVERY_S, not one per message. Worked
    out once per message (the feature bus hands one rejection to every agent of the process that follows the
    sender)."""
    if not hasattr(error, "problem"):
        error.problem = re.sub(r"[-+]?\d[\d.e+-]*", "#", str(error))
    return error.problem


_OPEN_FLEET_WARNED = []  # a process's agents warn once between them


def _warn_open_fleet(logger) -> None:
    """Once per process: the fleet has no key, so any participant on the ROS domain can steer it."""
    if not _OPEN_FLEET_WARNED:
        _OPEN_FLEET_WARNED.append(True)
        logger.warning("no fleet_key: this fleet is open, any participant on the ROS domain can steer it "
                       "(docs/security.md)")


def main(argv=None) -> int:
    """Entry point of `ros2 run gpg_ros robot_agent` (ROS arguments after --ros-args); `--help` (anywhere, also
    after --ros-args) prints the parameter table."""
    words = sys.argv[1:] if argv is None else list(argv)
    if "--help" in words or "-h" in words:
        print(agent_parameters.help_text())
        return 0
    return runtime.run_node("robot_agent", RobotAgent, (PolicyError, FleetKeyError, ValueError), argv)


if __name__ == "__main__":
    sys.exit(main())
