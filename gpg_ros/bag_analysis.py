"""Read a gpg-swarm bag back into the run's trajectory, metrics and plots.

The bag holds `/swarm/scenario` (the scenario, so its radii), `/swarm/poses`
(one PoseArray per simulated step, header stamp = sim time), the robots'
diagnostics and `/swarm/status` (the live run's metrics), and `/diagnostics`,
whose robot-base statuses from the simulator say when each robot's commands
stopped (gpg_ros.fault_report reads them; a robot is left out of the stalls while
its base reports it so). The achieved real-time factor is
the poses' simulated span over their receive times' wall span. The trajectory is
replayed through gpg_core.evaluation.RunMonitor, the bookkeeping gpg-eval and
the simulator use, so the metrics of a bag equal those of the live run.

A bag recorded by anything else (`ros2 bag record /swarm/poses` on a real
fleet) needs only `/swarm/poses`, with the scenario given as a file
(`scenario`) and the robots' speed limit (`v_max`, for CAPT's makespan); the
file's robot count must match the poses'.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from gpg_core.evaluation import Run, RunMonitor
from gpg_core.metrics import goals_held_twice
from gpg_core.scenario import SCENARIO_KEYS, Scenario, scenario_from_mapping
from gpg_msgs_py import state, topics
from gpg_ros.fault_report import silences


class BagError(ValueError):
    """A folder that is not a readable gpg-swarm bag; str() says why."""


@dataclass
class BagRun:
    """What a bag says about its run."""

    scenario: Scenario
    run: Run  # replayed trajectory and metrics
    live_status: dict | None  # the last /swarm/status of the live run
    latencies: dict[int, np.ndarray]  # robot id -> step latencies, s
    topic_types: dict[str, str]  # topic -> message type
    message_counts: dict[str, int]
    final_goals: dict[int, int]  # robot id -> goal it held in its last step (-1: none)
    last_step: dict[int, int]  # robot id -> its last step
    base_levels: dict[int, list[tuple[float, int]]]  # robot id -> [(sim time s, level 0 OK / 1 WARN / 2 ERROR)]
    rate_achieved: float | None  # simulated s per wall s, from the poses' stamps and receive times
    assignment_cpu: dict[int, list[tuple[float, float]]]  # robot id -> [(receive wall s, CPU s in its assignment
    # so far)], from its step diagnostics (robot_agent's assignment_cpu_s)
    refused: dict[str, int] = None  # robot messages the agents refused, by cause (a keyed fleet's fleet_key causes;
    # "unreadable": those the decoder or the field checks rejected), summed over the robots' last step diagnostics

    def goals_held_twice(self, live: set[int] | None = None) -> dict[int, list[int]]:
        """Goals that more than one (live) robot held at the end: goal -> robots (gpg_core.metrics)."""
        return goals_held_twice({robot: goal for robot, goal in self.final_goals.items()
                                 if live is None or robot in live})


def read_bag(bag: str | Path, hold_time: float = 2.0, scenario: Scenario | None = None,
             v_max: float | None = None) -> BagRun:
    """Replay a bag (see module docstring): its own /swarm/scenario, or `scenario` when given (which then
    decides); `v_max` (m/s) when given, else the bag's description's, else 1.0."""
    bag = Path(bag)
    if not (bag / "metadata.yaml").is_file():
        raise BagError(f"{bag}: not a rosbag2 bag folder (no metadata.yaml)")
    scenario_text, status, poses, latencies = None, None, {}, {}
    received, final_goals, last_step, base_levels, assignment_cpu, final_refused = {}, {}, {}, {}, {}, {}
    try:
        typestore = get_typestore(Stores.ROS2_JAZZY)
        with Reader(bag) as reader:  # rosbag2 directly: AnyReader takes folders named *.bag for ROS 1 bags
            types = {c.topic: c.msgtype for c in reader.connections}
            counts = {c.topic: c.msgcount for c in reader.connections}
            wanted = [c for c in reader.connections
                      if c.topic in (topics.SCENARIO, topics.STATUS, topics.SWARM_POSES, topics.ROS_DIAGNOSTICS)
                      or c.topic.endswith(topics.DIAGNOSTICS)]
            for connection, timestamp, raw in reader.messages(connections=wanted):
                msg = typestore.deserialize_cdr(raw, connection.msgtype)
                if connection.topic == topics.SCENARIO:
                    if scenario_text is not None and msg.data != scenario_text:
                        raise BagError(f"{bag}: the bag holds two different {topics.SCENARIO} messages: two runs on "
                                       f"one ROS domain were recorded together")
                    scenario_text = msg.data
                elif connection.topic == topics.STATUS:
                    if status is None or not status.get("done"):  # the final status, whatever came after it
                        status = json.loads(msg.data)
                elif connection.topic == topics.SWARM_POSES:
                    stamp = state.stamp_to_seconds(msg.header.stamp)
                    poses[stamp] = np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=np.float64)
                    received[stamp] = timestamp * 1e-9
                elif connection.topic == topics.ROS_DIAGNOSTICS:
                    _read_base_levels(msg, base_levels)
                else:
                    diagnostic = json.loads(msg.data)
                    robot = int(diagnostic["robot"])
                    latencies.setdefault(robot, []).append(float(diagnostic["latency_s"]))
                    if "assignment_cpu_s" in diagnostic:
                        assignment_cpu.setdefault(robot, []).append((timestamp * 1e-9,
                                                                     float(diagnostic["assignment_cpu_s"])))
                    if diagnostic["step"] >= last_step.get(robot, -1):
                        last_step[robot] = int(diagnostic["step"])
                        final_goals[robot] = int(diagnostic.get("goal", -1))
                        final_refused[robot] = dict(diagnostic.get("refused", {}),
                                                    unreadable=int(diagnostic.get("rejected", 0)))
    except BagError:
        raise
    except (OSError, ValueError, KeyError) as error:
        raise BagError(f"{bag}: cannot read the bag ({error})") from None
    if scenario_text is None and scenario is None:
        raise BagError(f"{bag}: no {topics.SCENARIO} message (not a gpg-swarm bag): give the scenario file with "
                       f"--scenario FILE")
    described = json.loads(scenario_text) if scenario_text is not None else {}
    if scenario is None:  # the simulator's description carries the run's dynamics beside the scenario file's keys
        scenario = scenario_from_mapping({key: value for key, value in described.items() if key in SCENARIO_KEYS},
                                         source=f"{bag}:{topics.SCENARIO}")
    v_max = float(v_max if v_max is not None else described.get("dynamics", {}).get("v_max", 1.0))
    if not poses:
        raise BagError(f"{bag}: no {topics.SWARM_POSES} messages")
    foreign = sorted(stamp for stamp, points in poses.items() if len(points) != scenario.num_robots)
    if foreign and len(foreign) == len(poses):
        raise BagError(f"{bag}: every {topics.SWARM_POSES} message holds {len(poses[foreign[0]])} robots where the "
                       f"scenario {scenario.name} has {scenario.num_robots}: not this run's scenario")
    if foreign:
        start = min(poses)
        raise BagError(f"{bag}: {len(foreign)} {topics.SWARM_POSES} messages (the first at t = "
                       f"{foreign[0] - start:.2f} s) hold {len(poses[foreign[0]])} robots where the scenario has "
                       f"{scenario.num_robots}: poses of another run on the same ROS domain were recorded with this one")
    stamps = sorted(poses)
    dt = float(np.median(np.diff(stamps))) if len(stamps) > 1 else 0.1
    monitor = RunMonitor(scenario, dt, hold_time)
    silent = {robot: silences(levels) for robot, levels in base_levels.items()}
    for stamp in stamps[1:]:  # the first pose is the start; robots whose base has no commands are stopped
        monitor.record(poses[stamp], [robot for robot, spans in silent.items()
                                      if any(t0 <= stamp and (t1 is None or stamp < t1) for t0, t1 in spans)])
    shield = True if status is None else bool(status.get("metrics", {}).get("shield", True))
    wall_span = received[stamps[-1]] - received[stamps[0]] if len(stamps) > 1 else 0.0
    rate = (stamps[-1] - stamps[0]) / wall_span if wall_span > 0 else None
    refused: dict[str, int] = {}
    for causes in final_refused.values():
        for cause, count in causes.items():
            refused[cause] = refused.get(cause, 0) + int(count)
    refused = {cause: count for cause, count in refused.items() if count}
    return BagRun(scenario, monitor.run(v_max, shield), status, {r: np.array(v) for r, v in latencies.items()},
                  types, counts, final_goals, last_step, base_levels, rate, assignment_cpu, refused)


LEVELS = {b"\x00": 0, b"\x01": 1, b"\x02": 2, b"\x03": 3}


def _read_base_levels(msg, base_levels: dict[int, list[tuple[float, int]]]) -> None:
    """The simulator's robot-base statuses ('robot_<i>: base') of one DiagnosticArray."""
    t = state.stamp_to_seconds(msg.header.stamp)
    for status in msg.status:
        if status.name.endswith(": base"):
            level = status.level if isinstance(status.level, int) else LEVELS.get(bytes(status.level), 0)
            base_levels.setdefault(topics.robot_id_from_name(status.hardware_id), []).append((t, int(level)))


def write_plots(bag_run: BagRun, out: Path) -> list[Path]:
    """Trajectories, coverage over time and per-robot latency, as PNG files in `out`."""
    from gpg_core.plots import plot_coverage, plot_latency, plot_trajectories

    out.mkdir(parents=True, exist_ok=True)
    run, name = bag_run.run, bag_run.scenario.name
    paths = [plot_trajectories(run.t, run.positions, bag_run.scenario.goals, bag_run.scenario.obstacles,
                               f"{name} (from the bag)", out / f"{name}_trajectories.png", bag_run.scenario.robot_radius),
             plot_coverage({name: (run.t, run.coverage)}, out / f"{name}_coverage.png",
                           {name: run.metrics["capt_makespan_s"]})]
    if bag_run.latencies:
        paths.append(plot_latency(bag_run.latencies, out / f"{name}_latency.png"))
    return paths
