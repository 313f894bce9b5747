"""Read a gpg-swarm bag back into the run's trajectory, metrics and plots.

The bag holds `/swarm/scenario` (the scenario, so its radii), `/swarm/poses`
(one PoseArray per simulated step, header stamp = sim time), the robots'
diagnostics and `/swarm/status` (the live run's metrics). The trajectory is
replayed through gpg_core.evaluation.RunMonitor, the bookkeeping gpg-eval and
the simulator use, so the metrics of a bag equal those of the live run.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from gpg_core.evaluation import Run, RunMonitor
from gpg_core.scenario import Scenario, scenario_from_mapping
from gpg_msgs_py import state, topics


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


def read_bag(bag: str | Path, hold_time: float = 2.0) -> BagRun:
    """Replay a bag (see module docstring)."""
    bag = Path(bag)
    if not (bag / "metadata.yaml").is_file():
        raise BagError(f"{bag}: not a rosbag2 bag folder (no metadata.yaml)")
    scenario_text, status, poses, latencies = None, None, {}, {}
    try:
        typestore = get_typestore(Stores.ROS2_JAZZY)
        with Reader(bag) as reader:  # rosbag2 directly: AnyReader takes folders named *.bag for ROS 1 bags
            types = {c.topic: c.msgtype for c in reader.connections}
            counts = {c.topic: c.msgcount for c in reader.connections}
            wanted = [c for c in reader.connections
                      if c.topic in (topics.SCENARIO, topics.STATUS, topics.SWARM_POSES) or c.topic.endswith(topics.DIAGNOSTICS)]
            for connection, _timestamp, raw in reader.messages(connections=wanted):
                msg = typestore.deserialize_cdr(raw, connection.msgtype)
                if connection.topic == topics.SCENARIO:
                    scenario_text = msg.data
                elif connection.topic == topics.STATUS:
                    status = json.loads(msg.data)
                elif connection.topic == topics.SWARM_POSES:
                    poses[state.stamp_to_seconds(msg.header.stamp)] = np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=np.float64)
                else:
                    diagnostic = json.loads(msg.data)
                    latencies.setdefault(int(diagnostic["robot"]), []).append(float(diagnostic["latency_s"]))
    except (OSError, ValueError, KeyError) as error:
        raise BagError(f"{bag}: cannot read the bag ({error})") from None
    if scenario_text is None:
        raise BagError(f"{bag}: no {topics.SCENARIO} message: not a gpg-swarm bag")
    described = json.loads(scenario_text)
    scenario = scenario_from_mapping(described, source=f"{bag}:{topics.SCENARIO}")
    v_max = float(described.get("dynamics", {}).get("v_max", 1.0))
    if not poses:
        raise BagError(f"{bag}: no {topics.SWARM_POSES} messages")
    stamps = sorted(poses)
    dt = float(np.median(np.diff(stamps))) if len(stamps) > 1 else 0.1
    monitor = RunMonitor(scenario, dt, hold_time)
    for stamp in stamps[1:]:  # the first pose is the start
        monitor.record(poses[stamp])
    shield = True if status is None else bool(status.get("metrics", {}).get("shield", True))
    return BagRun(scenario, monitor.run(v_max, shield), status, {r: np.array(v) for r, v in latencies.items()},
                  types, counts)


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
