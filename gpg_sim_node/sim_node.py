"""sim_node: integrates the dynamics (gpg_core.dynamics, as gpg-eval) and publishes what sensors and motion capture would.

    ros2 run gpg_ros sim_node --ros-args -p scenario:=scenarios/n100/F2-ring-100.json -p policy:=policies/single_integrator -p lockstep:=true

The dynamics (single integrator or point mass, dt, limits) are read from the
policy folder's policy.json, so the simulator steps exactly the model the
policy was trained on; the simulator never runs the policy.

Each step k (sim time t = k dt) it publishes `/clock`, every robot's
`/robot_<i>/odom` (nav_msgs/Odometry: world-frame position, zero heading,
velocity in the body frame = world frame), then `/swarm/poses`
(geometry_msgs/PoseArray, index = robot id, stamp = t), the two
`sensor_repeats` times (3 in real time: kernel loss in the laboratory then
models the links between robots rather than blinding robots); `/goals` and
`/obstacles` and `/swarm/scenario` (std_msgs/String, the scenario file as
JSON plus the simulated dynamics, so a bag carries its radii and limits) are latched; `/swarm/markers` (visualization_msgs/MarkerArray:
robots, goals, obstacles) every `marker_period` s. It takes each robot's
`cmd_vel`: a velocity in m/s (for the point mass, the velocity wanted after
the step; the acceleration applied is (v_cmd - v) / dt, clipped to a_max).

Modes:
- lockstep: step k + 1 is computed once every robot's command for step k has
  arrived (TwistStamped: stamp = t; Twist: the first command after the state
  of step k was published), or after `command_timeout` s (`first_step_timeout`
  at the run's first step, while agents may still be starting), when missing robots
  hold still (single integrator) or brake (point mass) and are counted;
- real time, scaled (`rate` R, Gazebo's real-time factor): a steady timer
  steps the world every dt / R s of wall time, so R simulated seconds pass per
  wall second, and publishes `/clock` `clock_ticks` times per step; agents run
  on that clock (`use_sim_time`), so their control rate, hop deadlines and
  pose ages are simulated seconds whatever R is. Each step applies the newest
  command of each robot; a command older than `command_max_age` simulated
  seconds has expired, as on a robot base with a cmd_vel watchdog, and that
  robot holds still (brakes). The achieved factor (simulated / wall time) is
  in the status: below R, the simulator itself could not keep up.

Robots listed in `late_robots` (agents started later, `gpg-swarm --join`) are
not waited for at the start; they stand at their starts until their agent
sends commands. A scenario's `goal_changes` are published on `/goals` (stamp =
the time of the change) at their time, and coverage is then over the new list.
`/diagnostics` (diagnostic_msgs/DiagnosticArray, every `diagnostics_period`
simulated s) carries the simulator's own status (achieved rate, expired
commands) and one status per robot base: OK while its commands arrive, WARN
once one expired in the period, ERROR while it has had none for longer than
SILENT_AFTER_S (its agent dead, cut off or not started: the watchdog holds it).

The run ends at `max_time` or once every goal has stayed covered for
`hold_time`; the metrics (gpg_core.evaluation.RunMonitor, the same as
gpg-eval) are published as JSON on `/swarm/status` (std_msgs/String,
latched), with `"done": true`; a status with `"done": false` is published
every second before that.
"""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
from geometry_msgs.msg import Point, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from gpg_core.dynamics import clip_norm, command_from_velocity, integrate
from gpg_core.evaluation import RunMonitor
from gpg_core.policy_folder import PolicyError, load_policy
from gpg_core.scenario import ScenarioError, load_scenario
from gpg_msgs_py import cdr, parameters, runtime, signed_state, state, topics
from gpg_msgs_py.fleet_key import FleetKey, FleetKeyError
from gpg_msgs_py.parameters import table_of
from gpg_msgs_py.diagnostics import ERROR, OK, WARN, DiagnosticArray, diagnostic_array, diagnostic_status


_POSITIVE = ("a number > 0", lambda v: v > 0)
_AT_LEAST_0 = ("a number >= 0", lambda v: v >= 0)
PARAMETERS = table_of([
    ("scenario", "", "", "scenario file (JSON or YAML, see ARCHITECTURE.md)"),
    ("policy", "", "", "policy folder whose policy.json gives the dynamics (kind, dt, limits)"),
    ("lockstep", True, "", "advance only once every robot's command of the step has arrived"),
    ("command_timeout", 5.0, "s", "how long a lockstep step waits for missing commands", _POSITIVE),
    ("first_step_timeout", 60.0, "s", "how long the run's first lockstep step waits for missing commands (agents "
                                      "still starting up on a busy machine)", _POSITIVE),
    ("command_max_age", 0.25, "s", "real time: simulated time after which a robot's last command expires and it "
                                   "holds still or brakes (a cmd_vel watchdog); 0: commands never expire",
     _AT_LEAST_0),
    ("rate", 1.0, "", "real time: simulated s per wall s (real-time factor)",
     ("a number from 0.01 to 100", lambda v: 0.01 <= v <= 100)),
    ("clock_ticks", 10, "", "real time: /clock messages per step (agents' timers resolve dt / clock_ticks)",
     ("a whole number from 1 to 1000", lambda v: 1 <= v <= 1000)),
    ("late_robots", "", "", "comma-separated ids of robots whose agents start later: not waited for at the start"),
    ("sensor_repeats", 0, "", "times each step's odometry and poses are published (a best-effort link loses each "
                              "copy independently, as with a motion-capture system publishing faster than the "
                              "robots act); 0: 1 in lockstep, 3 in real time",
     ("a whole number from 0 to 10", lambda v: 0 <= v <= 10)),
    ("diagnostics_period", 1.0, "s", "simulated time between /diagnostics arrays (0: none)", _AT_LEAST_0),
    ("twist_stamped", False, "", "robots publish geometry_msgs/TwistStamped instead of Twist"),
    ("max_time", 60.0, "s", "simulated time after which the run ends", _POSITIVE),
    ("hold_time", 2.0, "s", "how long every goal must stay covered to end the run early", _AT_LEAST_0),
    ("marker_period", 0.5, "s", "simulated time between RViz marker updates (0: never)", _AT_LEAST_0),
    ("wait_for_subscribers", 1, "", "start once every robot's odom has this many subscribers (its agent, plus a "
                                    "recorder), every cmd_vel a publisher, and the poses and /goals one per robot "
                                    "plus the recorders; 0: start at once", ("a whole number >= 0", lambda v: v >= 0)),
    ("start_timeout", 60.0, "s", "wall time to wait for them before starting anyway", _AT_LEAST_0),
    ("bridge", False, "", "a real fleet's stand-in: publish each robot's odometry (and /clock) but neither "
                          "/swarm/poses nor /goals, which the bridge's pose_aggregator and goals_publisher provide"),
    ("fleet_key", "", "", "file of the fleet's shared secret (owner-only): the poses and goal lists go out signed "
                          "as well (gpg_msgs_py.signed_state), which is all keyed agents act on; '': an open fleet"),
    ("links_timeout", 5.0, "s", "real time: wall time the clock may stay at 0 after the start poses while the agents "
                                "subscribe to each other (until their subscriptions stop growing; 0: start at once)",
     _AT_LEAST_0),
])
BY_NAME = {parameter.name: parameter for parameter in PARAMETERS}


READY_GRACE_S = 0.5  # wall s between every reader matched at the simulator and its first step: discovery is
# asymmetric, a reader may match the simulator's writers a moment after they matched it (and drop what came first)
SILENT_AFTER_S = 1.0  # simulated s without a command after which a robot base reports ERROR
LINKS_SETTLED_S = 0.5  # wall s the agents' subscriptions to each other must stay unchanged before the clock starts

ODOM_SENTINELS = {"sec": (1234567891, "<i"), "nanosec": (987654321, "<I"), "x": (111.125, "<d"),
                  "y": (222.375, "<d"), "vx": (333.625, "<d"), "vy": (444.875, "<d")}


def odometry_template(robot: int) -> cdr.CdrTemplate:
    """Robot `robot`'s nav_msgs/Odometry (world frame, zero heading, body = world velocity),
    serialized once; each step patches stamp, position and velocity into its bytes."""
    odom = Odometry()
    odom.header.stamp.sec, odom.header.stamp.nanosec = ODOM_SENTINELS["sec"][0], ODOM_SENTINELS["nanosec"][0]
    odom.header.frame_id = state.WORLD_FRAME
    odom.child_frame_id = f"{topics.robot_namespace(robot)}/base_link"
    odom.pose.pose.position.x, odom.pose.pose.position.y = ODOM_SENTINELS["x"][0], ODOM_SENTINELS["y"][0]
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x, odom.twist.twist.linear.y = ODOM_SENTINELS["vx"][0], ODOM_SENTINELS["vy"][0]
    return cdr.CdrTemplate(odom, ODOM_SENTINELS)


class SimNode(Node):
    """The simulator; see the module docstring."""

    def __init__(self, node_name: str = "sim_node", parameter_overrides=None, context=None):
        super().__init__(node_name, parameter_overrides=parameter_overrides or [], context=context)
        unknown = parameters.unknown_names(BY_NAME, self._parameter_overrides)
        if unknown:
            raise ValueError(parameters.unknown_name_error("sim_node", BY_NAME, unknown[0]))
        for parameter in PARAMETERS:
            self.declare_parameter(parameter.name, parameter.default, parameter.descriptor())
        p = {parameter.name: parameter.check(self.get_parameter(parameter.name).value) for parameter in PARAMETERS}
        self.params = p
        if not p["scenario"]:
            raise ScenarioError("no scenario file given: set the parameter scenario:=FILE")
        if not p["policy"]:
            raise PolicyError("no policy folder given: set the parameter policy:=DIR (its dynamics are simulated)")
        self.scenario = load_scenario(p["scenario"])
        self.dynamics = load_policy(p["policy"]).config.dynamics
        self.positions = self.scenario.starts.astype(np.float64)  # [N, 2] m, world frame
        self.velocities = np.zeros_like(self.positions)  # [N, 2] m/s
        self.monitor = RunMonitor(self.scenario, self.dynamics.dt, p["hold_time"])
        self.max_steps = int(math.ceil(p["max_time"] / self.dynamics.dt - 1e-9))
        n = self.scenario.num_robots
        self.late_robots = parse_robot_ids(p["late_robots"], n)
        self.sensor_repeats = p["sensor_repeats"] or (1 if p["lockstep"] else 3)
        self.step = 0
        self.tick = 0  # real time: /clock ticks since the step's state was published
        self.goal_list = 0
        self.commands: dict[int, np.ndarray] = {}
        self.latest: dict[int, tuple[np.ndarray, float]] = {}  # robot -> (velocity, simulated s received)
        self.timeouts = 0
        self.expired_by_robot = np.zeros(n, dtype=np.int64)  # real time: steps whose command expired (or never came)
        self.expired_at_last_diagnostics = np.zeros(n, dtype=np.int64)
        self.done = False
        self.published_at = time.monotonic()
        self.wall_start = None

        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, topics.STATE)
        self.poses_pub = self.create_publisher(state.PoseArray, topics.SWARM_POSES, topics.STATE)
        self.goals_pub = self.create_publisher(state.PoseArray, topics.GOALS, topics.LATCHED)
        self.obstacles_pub = self.create_publisher(state.Float64MultiArray, topics.OBSTACLES, topics.LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, topics.MARKERS, topics.LATCHED)
        self.status_pub = self.create_publisher(String, topics.STATUS, topics.LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.ROS_DIAGNOSTICS, topics.STATE)
        self.odom_pubs = [self.create_publisher(Odometry, topics.robot_topic(i, topics.ODOM), topics.STATE) for i in range(n)]
        self.odom_templates = [odometry_template(i) for i in range(n)]
        cmd_type = TwistStamped if p["twist_stamped"] else Twist
        self.cmd_subs = [self.create_subscription(cmd_type, topics.robot_topic(i, topics.CMD_VEL),
                                                  lambda msg, i=i: self._on_command(i, msg), topics.STATE)
                         for i in range(n)]
        self.fleet_key = FleetKey.load_optional(p["fleet_key"])
        if self.fleet_key is not None:
            self.signed_poses_pub = self.create_publisher(Float64MultiArray, signed_state.POSES_SIGNED, topics.STATE)
            self.signed_goals_pub = self.create_publisher(Float64MultiArray, signed_state.GOALS_SIGNED, topics.LATCHED)
            self.signed_obstacles_pub = self.create_publisher(Float64MultiArray, signed_state.OBSTACLES_SIGNED,
                                                              topics.LATCHED)
            self.signed_obstacles = signed_state.encode(signed_state.OBSTACLES_SIGNED, self.fleet_key,
                                                        state.seconds_to_stamp(0.0), self.scenario.obstacles)
            self.signed_obstacles_pub.publish(self.signed_obstacles)
        self.scenario_pub = self.create_publisher(String, topics.SCENARIO, topics.LATCHED)
        described = dict(self.scenario.to_dict(), dynamics={"kind": self.dynamics.kind, "dt": self.dynamics.dt,
                                                             "v_max": self.dynamics.v_max, "a_max": self.dynamics.a_max})
        self.scenario_pub.publish(String(data=json.dumps(described)))
        if not p["bridge"]:
            self._publish_goals(self.scenario.goals, state.seconds_to_stamp(0.0))
        self.obstacles_pub.publish(state.encode_obstacles(self.scenario.obstacles))
        self._publish_markers()
        self.wall_clock = RclpyClock(clock_type=ClockType.STEADY_TIME)  # the simulator's own pace, never sim time
        self.create_timer(1.0, self._publish_progress, clock=self.wall_clock)
        self.created_at = time.monotonic()
        self.ready_at: float | None = None  # wall s when _ready() first held
        self.pre_roll: list | None = None  # real time: [wall s the start poses went out, readers, wall s since]
        self._start_timer = self.create_timer(0.05, self._first_step, clock=self.wall_clock)
        if self.fleet_key is not None:
            self.create_timer(signed_state.REPEAT_S, self._repeat_signed, clock=self.wall_clock)
        if p["lockstep"]:
            self.create_timer(0.01, self._check_timeout)
        self.get_logger().info(f"{self.scenario.name}: {n} robots, {self.dynamics.kind}, dt {self.dynamics.dt} s, "
                               f"{'lockstep' if p['lockstep'] else 'real time'}")

    @property
    def expired(self) -> int:
        """Real time: robot-steps whose command had expired (or never came)."""
        return int(self.expired_by_robot.sum())

    # ----- time -----
    def sim_time(self) -> float:
        """Simulated time now, s: the step's time plus the /clock ticks published since."""
        return (self.step + self.tick / self.params["clock_ticks"]) * self.dynamics.dt

    def achieved_rate(self) -> float | None:
        """Simulated s per wall s since the first step (None before it)."""
        if self.wall_start is None:
            return None
        wall = time.monotonic() - self.wall_start
        return self.sim_time() / wall if wall > 0 else None

    # ----- publishing -----
    def _publish_state(self) -> None:
        t = self.step * self.dynamics.dt
        stamp = state.seconds_to_stamp(t)
        goal_list = self.scenario.goal_list_index(t)
        if goal_list != self.goal_list:  # a new goal list comes into force with this step
            self.goal_list = goal_list
            if not self.params["bridge"]:  # with the bridge, the goals publisher sends it
                self._publish_goals(self.scenario.goal_lists()[goal_list][1], stamp)
                self.get_logger().info(f"t = {t:.1f} s: goal list {goal_list} published")
        self.clock_pub.publish(Clock(clock=stamp))
        positions, velocities = self.positions, self.velocities
        odometry = [template.render(sec=stamp.sec, nanosec=stamp.nanosec, x=float(positions[i, 0]),
                                    y=float(positions[i, 1]), vx=float(velocities[i, 0]), vy=float(velocities[i, 1]))
                    for i, template in enumerate(self.odom_templates)]
        poses = state.encode_points(positions, stamp)
        signed_poses = None if self.fleet_key is None else signed_state.encode(
            signed_state.POSES_SIGNED, self.fleet_key, stamp, positions)  # CDR bytes, published raw
        for _ in range(self.sensor_repeats):
            for pub, message in zip(self.odom_pubs, odometry):
                pub.publish(message)
            if not self.params["bridge"]:
                self.poses_pub.publish(poses)
                if self.fleet_key is not None:
                    self.signed_poses_pub.publish(signed_poses)
        if self.params["marker_period"] > 0 and self.step % max(1, round(self.params["marker_period"] / self.dynamics.dt)) == 0:
            self._publish_markers()
        period = self.params["diagnostics_period"]
        if period > 0 and self.step % max(1, round(period / self.dynamics.dt)) == 0:
            self._publish_diagnostics()
        self.published_at = time.monotonic()

    def _publish_goals(self, goals: np.ndarray, stamp) -> None:
        """The goal list on /goals, and signed beside it in a keyed fleet (repeated by _repeat_signed)."""
        self.goals_pub.publish(state.encode_points(goals, stamp))
        if self.fleet_key is not None:
            self.signed_goals = signed_state.encode(signed_state.GOALS_SIGNED, self.fleet_key, stamp, goals)
            self.signed_goals_pub.publish(self.signed_goals)

    def _repeat_signed(self) -> None:
        """A keyed fleet's latched companions again, every signed_state.REPEAT_S of wall time: a latched reader
        keeps the newest message only, so a flood of forged ones cannot keep the fleet's out (a bridged fleet's
        goal list is the goals publisher's to repeat)."""
        if not self.params["bridge"]:
            self.signed_goals_pub.publish(self.signed_goals)
        self.signed_obstacles_pub.publish(self.signed_obstacles)

    def _publish_markers(self) -> None:
        positions = self.positions
        r = self.scenario.robot_radius
        markers = MarkerArray()
        for marker_id, (points, ns, colour, diameter) in enumerate((
                (positions, "robots", (0.1, 0.4, 0.9, 1.0), 2 * r),
                (self.monitor.goals, "goals", (0.9, 0.2, 0.2, 0.6), 2 * self.scenario.goal_radius))):
            marker = Marker(ns=ns, id=marker_id, type=Marker.SPHERE_LIST, action=Marker.ADD)
            marker.header.frame_id = state.WORLD_FRAME
            marker.scale.x = marker.scale.y = marker.scale.z = float(diameter)
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = colour
            marker.pose.orientation.w = 1.0
            marker.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in points]
            markers.markers.append(marker)
        for k, (x, y, radius) in enumerate(self.scenario.obstacles):
            marker = Marker(ns="obstacles", id=k, type=Marker.CYLINDER, action=Marker.ADD)
            marker.header.frame_id = state.WORLD_FRAME
            marker.pose.position.x, marker.pose.position.y = float(x), float(y)
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = float(2 * radius)
            marker.scale.z = 0.3
            marker.color.r = marker.color.g = marker.color.b = 0.4
            marker.color.a = 1.0
            markers.markers.append(marker)
        self.markers_pub.publish(markers)

    def _publish_progress(self) -> None:
        if not self.done:
            self.status_pub.publish(String(data=json.dumps(self._status(False))))

    def _command_ages(self) -> np.ndarray:
        """[N] simulated s since each robot's last command (since the start when none came yet)."""
        now = self.sim_time()
        return np.array([now - self.latest[i][1] if i in self.latest else now
                         for i in range(self.scenario.num_robots)])

    def _publish_diagnostics(self) -> None:
        """The simulator's status and one per robot base (see the module docstring)."""
        now = self.sim_time()
        rate = self.achieved_rate()
        lockstep = self.params["lockstep"]
        behind = not lockstep and rate is not None and now > 2.0 and rate < 0.9 * self.params["rate"]
        statuses = [diagnostic_status(
            "sim_node", "simulator", WARN if behind else OK,
            f"behind the asked rate ({rate:.2f} of {self.params['rate']:g})" if behind else "stepping",
            step=self.step, sim_time_s=round(now, 3), rate_asked=self.params["rate"],
            rate_achieved=None if rate is None else round(rate, 3), commands_expired=self.expired,
            command_timeouts=self.timeouts)]
        ages = self._command_ages()
        fresh_expiries = self.expired_by_robot - self.expired_at_last_diagnostics
        self.expired_at_last_diagnostics = self.expired_by_robot.copy()
        for robot in range(self.scenario.num_robots):
            age = ages[robot]
            if not lockstep and age > SILENT_AFTER_S:
                level = ERROR
                message = (f"no command yet after {age:.1f} s: the watchdog holds it" if robot not in self.latest
                           else f"no command for {age:.1f} s: the watchdog holds it")
            elif fresh_expiries[robot]:
                level, message = WARN, f"{fresh_expiries[robot]} commands expired"
            else:
                level, message = OK, "commands arriving"
            statuses.append(diagnostic_status(
                f"{topics.robot_namespace(robot)}: base", topics.robot_namespace(robot), level, message,
                commands_expired=int(self.expired_by_robot[robot]),
                last_command_age_s=round(float(age), 3)))
        self.diagnostics_pub.publish(diagnostic_array(now, statuses))

    def _status(self, done: bool) -> dict:
        status = {"done": done, "step": self.step, "sim_time_s": round(self.step * self.dynamics.dt, 6),
                  "coverage": float(self.monitor.covered[-1]), "collisions": len(self.monitor.pairs),
                  "command_timeouts": self.timeouts, "commands_expired": self.expired,
                  "goal_list": self.goal_list}
        if self.wall_start is not None:
            status["wall_time_s"] = round(time.monotonic() - self.wall_start, 3)
        if not self.params["lockstep"]:
            rate = self.achieved_rate()
            status["rate_asked"] = self.params["rate"]
            status["rate_achieved"] = None if rate is None else round(rate, 4)
            status["expired_by_robot"] = {str(i): int(n) for i, n in enumerate(self.expired_by_robot) if n}
        if done:
            status["metrics"] = self.monitor.run(self.dynamics.v_max, shield=True).metrics
        return status

    # ----- commands and stepping -----
    def _on_command(self, robot: int, msg) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        velocity = np.array([twist.linear.x, twist.linear.y], dtype=np.float64)
        if not np.isfinite(velocity).all():
            self.get_logger().warning(f"robot_{robot}: ignoring a non-finite command")
            return
        self.latest[robot] = (velocity, self.sim_time())
        if not self.params["lockstep"] or self.done:
            return
        if isinstance(msg, TwistStamped):
            if state.step_of(msg.header.stamp, self.dynamics.dt) != self.step:
                return  # a command for another step
        self.commands[robot] = velocity
        if len(self.commands) == self.scenario.num_robots:
            self._advance()

    def _ready(self) -> bool:
        """Every robot's agent (and recorder) is connected: to its odometry and command, and to the
        poses and the goal list (the agents, plus wait_for_subscribers - 1 recorders). Checking the
        odometry alone, a recorder missed the first poses and an agent the goal list now and then."""
        wanted = self.params["wait_for_subscribers"]
        present = [i for i in range(self.scenario.num_robots) if i not in self.late_robots]
        readers = len(present) + wanted - 1 if wanted > 0 else 0
        sensors = all(self.odom_pubs[i].get_subscription_count() >= wanted for i in present)
        commands = all(self.cmd_subs[i].get_publisher_count() >= 1 for i in present)
        if self.params["bridge"]:  # the bridge's pose aggregator reads every odometry beside each robot's agent
            return sensors and commands
        if self.fleet_key is not None:  # keyed agents read the signed poses and goals; the recorders the plain ones
            agents, recorders = len(present), max(0, wanted - 1)
            return (sensors and commands and self.signed_poses_pub.get_subscription_count() >= agents
                    and self.signed_goals_pub.get_subscription_count() >= agents
                    and self.poses_pub.get_subscription_count() >= recorders)
        return (sensors and commands and self.poses_pub.get_subscription_count() >= readers
                and self.goals_pub.get_subscription_count() >= readers)

    def _links_settled(self) -> bool:
        """Real time: the start poses are out with the clock held at 0, and the agents' subscriptions to each other's
        feature and assignment topics have stopped growing (or links_timeout passed). An agent subscribes to the
        robots it follows when it sees where they are; DDS then takes up to a second or two to match each new
        reader, and rounds run meanwhile lost their messages. A real fleet's are matched long before its mission
        starts; here no simulated time passes while they match (the agents' clocks stand at 0: they run their
        assignment round of time 0, no later one)."""
        if self.params["lockstep"] or self.params["links_timeout"] <= 0:
            return True
        now = time.monotonic()
        present = [i for i in range(self.scenario.num_robots) if i not in self.late_robots]
        readers = sum(self.count_subscribers(topics.features_topic(i)) + self.count_subscribers(
            topics.assignment_topic(i)) for i in present)
        if self.pre_roll is None:
            self._publish_state()
            self.pre_roll = [now, readers, now]
            return False
        if readers != self.pre_roll[1]:
            self.pre_roll[1:] = [readers, now]
        return now - self.pre_roll[2] >= LINKS_SETTLED_S or now - self.pre_roll[0] >= self.params["links_timeout"]

    def _first_step(self) -> None:
        waited = time.monotonic() - self.created_at
        if not self._ready():
            self.ready_at = None
            if waited < self.params["start_timeout"]:
                return
            self.get_logger().warning(f"starting without every robot connected after {waited:.0f} s")
        elif self.ready_at is None or time.monotonic() - self.ready_at < READY_GRACE_S:
            self.ready_at = self.ready_at or time.monotonic()
            return
        if not self._links_settled():
            return
        self._start_timer.cancel()
        self.wall_start = time.monotonic()
        self._publish_state()
        if not self.params["lockstep"]:
            period = self.dynamics.dt / (self.params["rate"] * self.params["clock_ticks"])
            self.create_timer(period, self._tick, clock=self.wall_clock)

    def _check_timeout(self) -> None:
        if self.done or self.wall_start is None:
            return
        timeout = self.params["first_step_timeout" if self.step == 0 else "command_timeout"]
        if time.monotonic() - self.published_at >= timeout:
            missing = self.scenario.num_robots - len(self.commands)
            self.timeouts += 1
            self.get_logger().warning(f"step {self.step}: {missing} robots sent no command within "
                                      f"{timeout} s; they hold still")
            self._advance()

    def _tick(self) -> None:
        """Real time: one /clock tick; every clock_ticks-th ends the step."""
        if self.done:
            return
        self.tick += 1
        if self.tick < self.params["clock_ticks"]:
            self.clock_pub.publish(Clock(clock=state.seconds_to_stamp(self.sim_time())))
            return
        self._real_time_step()

    def _real_time_step(self) -> None:
        """Apply each robot's newest command unless it expired (command_max_age, simulated s)."""
        max_age = self.params["command_max_age"]
        now = self.sim_time()  # = (step + 1) dt: the end of the step
        self.commands = {robot: velocity for robot, (velocity, received) in self.latest.items()
                         if max_age <= 0 or now - received <= max_age + 1e-9}
        for robot in range(self.scenario.num_robots):
            if robot not in self.commands:
                self.expired_by_robot[robot] += 1
        self.tick = 0
        self._advance()

    def _advance(self) -> None:
        """Apply the commands of step k, record, publish step k + 1 (or finish)."""
        velocities = self.velocities
        wanted = np.zeros_like(velocities)
        for robot, velocity in self.commands.items():
            wanted[robot] = velocity
        missing = [i for i in range(self.scenario.num_robots) if i not in self.commands]
        command = command_from_velocity(self.dynamics, velocities, wanted)
        if self.dynamics.kind == "double_integrator":  # a robot that sent nothing brakes
            command[missing] = -clip_norm(velocities[missing] / self.dynamics.dt, self.dynamics.a_max)
        self.commands = {}
        self.positions, self.velocities = integrate(self.dynamics, self.positions, self.velocities, command)
        self.step += 1
        finished = self.monitor.record(self.positions)
        self._publish_state()  # the final state too: a bag then holds the whole trajectory
        if finished or self.step >= self.max_steps:
            self._finish()

    def _finish(self) -> None:
        self.done = True
        self._publish_markers()
        status = self._status(True)
        self.status_pub.publish(String(data=json.dumps(status)))
        m = status["metrics"]
        self.get_logger().info(f"done at t = {status['sim_time_s']} s: coverage {m['final_coverage']:.3f}, "
                               f"collisions {m['collisions']}, command timeouts {self.timeouts}")


def parse_robot_ids(text: str, num_robots: int) -> set[int]:
    """'3, 7' -> {3, 7}; ValueError naming the entry that is not a robot id of this scenario."""
    ids = set()
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        if not item.isdigit() or int(item) >= num_robots:
            raise ValueError(f"late_robots: {item!r} is not a robot id 0..{num_robots - 1}")
        ids.add(int(item))
    return ids


def main(argv=None) -> int:
    """Entry point of `ros2 run gpg_ros sim_node`; `--help` (also after --ros-args) prints the parameter table."""
    words = sys.argv[1:] if argv is None else list(argv)
    if "--help" in words or "-h" in words:
        print(parameters.help_text(PARAMETERS, "ros2 run gpg_ros sim_node --ros-args -p scenario:=FILE -p policy:=DIR "
                                               "[-p NAME:=VALUE ...]", "The simulator (ARCHITECTURE.md)."))
        return 0
    return runtime.run_node("sim_node", SimNode, (PolicyError, ScenarioError, FleetKeyError, ValueError), argv)


if __name__ == "__main__":
    sys.exit(main())
