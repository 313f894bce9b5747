"""Deterministic evaluation of a policy on scenario files, against CAPT.

A run steps the world with every robot's mean action (through the safety
filter unless `shield=False`) and ends at `max_time` or once every goal has
stayed covered for `hold_time` seconds (of the last goal list, when the
scenario changes its goals mid-run: each change starts a new assignment).
Metrics per scenario:

final_coverage        share of goals matched to distinct robots within the goal radius
time_to_cover_all_s   first time from which every goal stayed covered to the end (None if never)
capt_makespan_s       max_i |x_i - g_phi(i)| / v_max of the CAPT assignment
time_ratio            time_to_cover_all_s / capt_makespan_s
collisions            distinct robot pairs ever closer than 2 radii
obstacle_hits         distinct (robot, obstacle) pairs ever overlapping
min_separation_m      smallest centre distance over the run
mean_path_length_m, max_path_length_m
goals_held_twice      with the assignment: goal -> the live robots that all hold it at the end
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpg_core.capt import capt_plan
from gpg_core.dynamics import integrate
from gpg_core.faults import EvalFaults, PerRobotControl
from gpg_core.metrics import (StallWatch, blocked_goals, colliding_pairs, coverage, goals_held_twice, min_separation,
                              obstacle_hits, path_lengths)
from gpg_core.policy_folder import Policy
from gpg_core.scenario import Scenario


@dataclass
class Run:
    """One evaluated scenario: trajectory [T, N, 2] with times t [T] (s), coverage [T], metrics, and the
    goal each robot held at the end (goals_held [N], -1: none; None where not known)."""

    scenario: Scenario
    t: np.ndarray
    positions: np.ndarray
    coverage: np.ndarray
    metrics: dict
    goals_held: np.ndarray | None = None


class RunMonitor:
    """Per-step bookkeeping of a run: coverage, collisions, obstacle hits, the stop rule, the metrics.

    Shared by gpg-eval, the simulator node and bag analysis, so that all three
    report the same figures for the same trajectory.
    """

    def __init__(self, scenario: Scenario, dt: float, hold_time: float = 2.0):
        self.scenario = scenario
        self.dt = dt
        self.hold_steps = int(math.ceil(hold_time / dt - 1e-9))
        self.goal_lists = scenario.goal_lists()
        self.goals = scenario.goals  # the goal list in force
        self.phase_starts = [0]  # step at which each goal list came into force
        self.trajectory = [scenario.starts.copy()]
        self.covered = [coverage(scenario.starts, scenario.goals, scenario.goal_radius)]
        self.pairs: set = set()
        self.hits: set = set()
        self.separation = min_separation(scenario.starts)
        self.covered_since = 0 if self.covered[0] >= 1.0 else None
        self.phase_results: list[tuple[float, int | None]] = []  # finished lists: (final coverage, covered since)
        self.stalls = StallWatch(dt)

    @property
    def steps(self) -> int:
        return len(self.trajectory) - 1

    def record(self, positions: np.ndarray, stopped=()) -> bool:
        """Add the positions [N, 2] after one more step (`stopped`: the robots a fault stops, left out of the
        stalls); True once every goal of the last goal list has stayed covered hold_time."""
        scenario = self.scenario
        self.trajectory.append(np.array(positions, dtype=np.float64))
        phase = len(self.phase_starts) - 1
        if scenario.goal_list_index(self.steps * self.dt) > phase:  # a new goal list from this step on
            self.phase_results.append((self.covered[-1], self.covered_since))
            self.phase_starts.append(self.steps)
            self.goals = self.goal_lists[phase + 1][1]
            self.covered_since = None
        self.covered.append(coverage(positions, self.goals, scenario.goal_radius))
        self.stalls.record(self.trajectory, self.goals, scenario.goal_radius, self.covered[-1], self.phase_starts[-1],
                           stopped)
        self.pairs |= colliding_pairs(positions, scenario.robot_radius)
        self.hits |= obstacle_hits(positions, scenario.obstacles, scenario.robot_radius)
        self.separation = min(self.separation, min_separation(positions))
        if self.covered[-1] >= 1.0:
            self.covered_since = self.steps if self.covered_since is None else self.covered_since
            last_list = len(self.phase_starts) == len(self.goal_lists)
            return last_list and self.steps - self.covered_since >= self.hold_steps
        self.covered_since = None
        return False

    def _goal_list_metrics(self, v_max: float) -> list[dict]:
        """Per goal list: when it came, the coverage it reached before the next, its time against CAPT
        from where the robots stood when it came."""
        results = self.phase_results + [(self.covered[-1], self.covered_since)]
        rows = []
        for k, (start, (final, since)) in enumerate(zip(self.phase_starts, results)):
            goals = self.goal_lists[k][1]
            plan = capt_plan(self.trajectory[start], goals, v_max, self.scenario.robot_radius)
            time_to_cover = None if since is None else round((since - start) * self.dt, 6)
            rows.append({"t_s": round(start * self.dt, 6), "final_coverage": float(final),
                         "time_to_cover_all_s": time_to_cover, "capt_makespan_s": round(plan.makespan, 4),
                         "time_ratio": None if time_to_cover is None or plan.makespan <= 0
                         else round(time_to_cover / plan.makespan, 4)})
        return rows

    def run(self, v_max: float, shield: bool) -> Run:
        """The Run so far, with its metrics against CAPT (v_max in m/s). With goal changes, `goal_lists`
        has the figures of each list; final_coverage is then the lowest any list reached,
        time_ratio the largest (None if a list was never covered), and the time and CAPT makespan
        those of the last list."""
        scenario = self.scenario
        positions = np.stack(self.trajectory)
        t = np.arange(len(positions)) * self.dt
        plan = capt_plan(scenario.starts, scenario.goals, v_max, scenario.robot_radius)
        time_to_cover = None if self.covered_since is None else float(t[self.covered_since])
        lengths = path_lengths(positions)
        metrics = {
            "scenario": scenario.name,
            "robots": scenario.num_robots,
            "shield": shield,
            "steps": int(len(t) - 1),
            "final_coverage": float(self.covered[-1]),
            "time_to_cover_all_s": time_to_cover,
            "capt_makespan_s": round(plan.makespan, 4),
            "time_ratio": None if time_to_cover is None or plan.makespan <= 0 else round(time_to_cover / plan.makespan, 4),
            "capt_precondition": plan.precondition_holds,
            "capt_precondition_message": plan.precondition_message,
            "collisions": len(self.pairs),
            "obstacle_hits": len(self.hits),
            "min_separation_m": round(self.separation, 5),
            "mean_path_length_m": round(float(lengths.mean()), 4),
            "max_path_length_m": round(float(lengths.max()), 4),
            **self.stalls.metrics(),
        }
        if scenario.goal_changes:
            lists = self._goal_list_metrics(v_max)
            ratios = [row["time_ratio"] for row in lists]
            metrics.update(goal_lists=lists, goal_lists_reached=len(lists),
                           final_coverage=min(row["final_coverage"] for row in lists),
                           time_to_cover_all_s=lists[-1]["time_to_cover_all_s"],
                           capt_makespan_s=lists[-1]["capt_makespan_s"],
                           time_ratio=None if None in ratios else max(ratios))
        return Run(scenario, t, positions, np.asarray(self.covered), metrics)


class BatchedControl:
    """Every robot's command at once: ControllerConfig.control_step with the policy's centralised numpy
    forward pass (`policy.actor()`, made once per run: a delayed filter keeps the messages of the step before;
    any object with `config` and `actor` will do, e.g. a hand-written controller). gpg_core.faults.PerRobotControl
    is the same step robot by robot."""

    def __init__(self, policy: Policy, robot_radius: float, num_robots: int):
        self.policy, self.robot_radius, self.num_robots = policy, robot_radius, num_robots
        self.act = policy.actor()
        self.assignment = policy.config.make_assignment(1, num_robots)

    def new_goals(self, step: int) -> None:
        """A new goal list from control step `step`: a new epoch of the assignment."""
        self.assignment.restart()

    def goals_held(self, goal_count: int) -> np.ndarray | None:
        """[N] the goal each robot held at the last step (-1: none), None without an assignment."""
        held = self.assignment.last_held
        return None if held is None else held[0]

    def report(self) -> dict:
        """What the assignment protocol did (gpg_core.assignment.batched.Assignment.report)."""
        return self.assignment.report()

    def commands(self, positions, velocities, goals, obstacles, step: int, dt: float, shield: bool) -> np.ndarray:
        """[N, 2] commands for positions, velocities [N, 2], goals [M, 2], obstacles [K, 3]."""
        step = self.policy.config.control_step(self.act, positions[None], velocities[None], goals[None],
                                               obstacles[None], self.assignment, safe=shield, robot_radius=self.robot_radius)
        return step.command[0]


def evaluate(policy: Policy, scenario: Scenario, max_time: float = 60.0, shield: bool = True, hold_time: float = 2.0,
             faults: EvalFaults | None = None, per_robot: bool = False) -> Run:
    """Roll out the mean policy on one scenario (see module docstring). With `faults` (or `per_robot`)
    every robot runs its own RobotController and the messages pass between them (gpg_core.faults); a
    stopped robot stands where it is."""
    config = policy.config
    dynamics = config.dynamics
    faults = faults or EvalFaults()
    faults.check(scenario.num_robots)
    positions = scenario.starts.astype(np.float64)  # [N, 2] m
    velocities = np.zeros_like(positions)  # [N, 2] m/s
    goals = scenario.goals
    max_steps = int(math.ceil(max_time / dynamics.dt - 1e-9))
    monitor = RunMonitor(scenario, dynamics.dt, hold_time)
    control = (PerRobotControl(policy, scenario.robot_radius, scenario.num_robots, faults) if faults.any or per_robot
               else BatchedControl(policy, scenario.robot_radius, scenario.num_robots))
    goal_list = 0
    for step in range(max_steps):
        in_force = scenario.goal_list_index(step * dynamics.dt)
        if in_force != goal_list:  # a new goal list: a new assignment
            goal_list = in_force
            goals = scenario.goal_lists()[goal_list][1]
            control.new_goals(step)
        command = control.commands(positions, velocities, goals, scenario.obstacles, step, dynamics.dt, shield)
        moved, velocities = integrate(dynamics, positions, velocities, command)
        stopped = sorted(faults.dead(step * dynamics.dt))
        if stopped:  # a stopped robot stays where it is
            moved[stopped] = positions[stopped]
            velocities[stopped] = 0.0
        positions = moved
        if monitor.record(positions, stopped):
            break
    run = monitor.run(dynamics.v_max, shield)
    run.goals_held = control.goals_held(len(goals))
    run.metrics.update(control.report())
    if run.goals_held is not None:  # the live robots' holdings at the end: a goal held twice is a table split
        stopped_now = faults.dead((len(run.t) - 1) * dynamics.dt)
        twice = goals_held_twice({robot: int(goal) for robot, goal in enumerate(run.goals_held)
                                  if robot not in stopped_now})
        run.metrics["goals_held_twice"] = {str(goal): robots for goal, robots in twice.items()}
    if faults.any:
        run.metrics.update(loss=faults.loss, copies=faults.copies, seed=faults.seed, killed={str(r): t for r, t in sorted(faults.kills.items())},
                           joined={str(r): t for r, t in sorted(faults.joins.items())}, messages_lost=control.messages_lost)
        final = run.positions[-1]
        stopped_at_end = sorted(faults.dead((len(run.t) - 1) * dynamics.dt))
        run.metrics["blocked_goals"] = blocked_goals(goals, final[stopped_at_end], scenario.robot_radius,
                                                     scenario.goal_radius).tolist()
    return run


def write_run(run: Run, out: Path) -> Path:
    """OUT/<name>/trajectory.npz (t [T], positions [T, N, 2], goals [N, 2], coverage [T]) and metrics.json."""
    folder = Path(out) / run.scenario.name
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(
        folder / "trajectory.npz",
        t=run.t,
        positions=run.positions,
        goals=run.scenario.goals,
        obstacles=run.scenario.obstacles,
        coverage=run.coverage,
    )
    (folder / "metrics.json").write_text(json.dumps(run.metrics, indent=1))
    return folder


SUMMARY_COLUMNS = [
    ("scenario", "scenario"),
    ("robots", "N"),
    ("final_coverage", "coverage"),
    ("time_to_cover_all_s", "time [s]"),
    ("capt_makespan_s", "CAPT [s]"),
    ("time_ratio", "ratio"),
    ("collisions", "collisions"),
    ("obstacle_hits", "obstacle hits"),
    ("min_separation_m", "min sep [m]"),
    ("stalled_robots", "stalled"),
]


def summary_table(metrics: list[dict]) -> str:
    """A Markdown table of runs plus a totals row (mean coverage, median ratio, summed collisions). A run with
    goal changes has a row per goal list under its own (`goal_list_rows`); the totals count each run once."""
    def cell(value):
        if value is None:
            return "-"
        if isinstance(value, float):
            return f"{value:.3f}"
        return str(value)

    header = "| " + " | ".join(name for _, name in SUMMARY_COLUMNS) + " |"
    rule = "|" + "---|" * len(SUMMARY_COLUMNS)
    rows = [header, rule]
    for m in metrics:
        rows.append("| " + " | ".join(cell(m.get(key)) for key, _ in SUMMARY_COLUMNS) + " |")
        rows.extend("| " + " | ".join(cell(row.get(key)) for key, _ in SUMMARY_COLUMNS) + " |"
                    for row in goal_list_rows(m))
    totals = summarize(metrics)
    rows.append(
        f"| **all ({totals['scenarios']})** | | **{totals['mean_coverage']:.3f}** | | | "
        f"**{cell(totals['median_time_ratio'])}** | **{totals['collisions']}** | **{totals['obstacle_hits']}** | "
        f"**{cell(totals['min_separation_m'])}** | **{totals['stalled_robots']}** |"
    )
    return "\n".join(rows)


def goal_list_rows(metrics: dict) -> list[dict]:
    """Table rows of each goal list of a run with goal changes (none without): coverage reached before the
    next list came, time to cover it from its arrival (s), CAPT's makespan from where the robots stood then
    (s) and their ratio, named "<scenario> list k (from t s)"."""
    return [{"scenario": f"{metrics['scenario']} list {k} (from {row['t_s']:g} s)",
             "final_coverage": row["final_coverage"], "time_to_cover_all_s": row["time_to_cover_all_s"],
             "capt_makespan_s": row["capt_makespan_s"], "time_ratio": row["time_ratio"]}
            for k, row in enumerate(metrics.get("goal_lists", []))]


def summarize(metrics: list[dict]) -> dict:
    """Suite figures: mean final coverage, median time ratio (None counts as inf), collision totals."""
    ratios = [m["time_ratio"] if m["time_ratio"] is not None else math.inf for m in metrics]
    median = float(np.median(ratios)) if ratios else None
    return {
        "scenarios": len(metrics),
        "mean_coverage": float(np.mean([m["final_coverage"] for m in metrics])) if metrics else 0.0,
        "median_time_ratio": None if median is None or not math.isfinite(median) else round(median, 4),
        "all_covered": sum(1 for m in metrics if m["time_to_cover_all_s"] is not None),
        "collisions": int(sum(m["collisions"] for m in metrics)),
        "obstacle_hits": int(sum(m["obstacle_hits"] for m in metrics)),
        "min_separation_m": min((m["min_separation_m"] for m in metrics), default=None),
        "stalled_robots": int(sum(m.get("stalled_robots", 0) for m in metrics)),
    }
