"""Scenario files: N robot starts, N goals, radii and optional disk obstacles.

The file format is the contract in ARCHITECTURE.md (JSON or YAML)::

    name: F2-ring-100
    robot_radius: 0.1          # m
    goal_radius: 0.1           # m
    starts: [[x, y], ...]      # m, world frame, N rows
    goals:  [[x, y], ...]      # m, M rows (M < N: spare robots; M > N: goals left free)
    obstacles: [[x, y, r], ...]  # optional, m
    goal_changes:              # optional: new goal lists during the run
      - {t: 60.0, goals: [[x, y], ...]}   # s of simulated time, any number of rows

`load_scenario` validates everything a user can get wrong and raises
`ScenarioError` with one sentence that names the file and the problem: keys
outside the contract (a typo such as `obstacle` would otherwise be ignored),
numbers that are not finite, robots that start in collision or in an obstacle,
and goals no robot can cover: two goals closer than 2 * robot_radius (two
robots cannot stand on both), or a goal whose disk of goal_radius no robot
centre can reach without overlapping an obstacle.
"""
from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np


class ScenarioError(ValueError):
    """A scenario file or scenario object that breaks the contract."""


SCENARIO_KEYS = ("name", "robot_radius", "goal_radius", "starts", "goals", "obstacles", "goal_changes")
GOAL_CHANGE_KEYS = ("t", "goals")


def unknown_key_error(where: str, data: dict, known: tuple[str, ...], what: str = "key") -> str | None:
    """One line naming the first key of mapping `data` that is not in `known` (with the nearest known one when
    it looks like a typo), or None when every key is known."""
    unknown = [key for key in data if key not in known]
    if not unknown:
        return None
    key = unknown[0]
    near = difflib.get_close_matches(str(key), known, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return f"{where}: unknown {what} {key!r}{hint}; known: {', '.join(known)}"


@dataclass
class Scenario:
    """One unlabeled motion-planning problem instance (SI units, world frame x-y).

    Attributes:
        name: used for output folder names.
        starts: [N, 2] robot start positions, m.
        goals: [M, 2] goal positions, m (M may differ from N).
        robot_radius: m; two robots collide when centres are closer than 2 * radius.
        goal_radius: m; a goal is covered while a distinct robot's centre is within it.
        obstacles: [M, 3] disks (x, y, r), m; M may be 0.
        goal_changes: [(t, goals [N, 2])] new goal lists from t seconds of simulated time on,
            increasing t > 0; the simulator publishes each on /goals, gpg-eval plays them too.
    """

    name: str
    starts: np.ndarray
    goals: np.ndarray
    robot_radius: float = 0.1
    goal_radius: float = 0.1
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    goal_changes: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.starts = np.asarray(self.starts, dtype=np.float64).reshape(-1, 2) if len(self.starts) else np.zeros((0, 2))
        self.goals = np.asarray(self.goals, dtype=np.float64).reshape(-1, 2) if len(self.goals) else np.zeros((0, 2))
        self.obstacles = (
            np.asarray(self.obstacles, dtype=np.float64).reshape(-1, 3)
            if self.obstacles is not None and len(self.obstacles)
            else np.zeros((0, 3))
        )
        self.goal_changes = [(float(t), np.asarray(g, dtype=np.float64).reshape(-1, 2)) for t, g in self.goal_changes]

    def goal_lists(self) -> list[tuple[float, np.ndarray]]:
        """[(t, goals)]: the goal list in force from t seconds on, the first from 0."""
        return [(0.0, self.goals)] + list(self.goal_changes)

    def goal_list_index(self, t: float) -> int:
        """Index into goal_lists() of the list in force at simulated time t (s)."""
        index = 0
        for k, (start, _) in enumerate(self.goal_lists()):
            if t >= start - 1e-9:
                index = k
        return index

    @property
    def num_robots(self) -> int:
        return int(self.starts.shape[0])

    def with_goals_shuffled(self, seed: int = 0) -> "Scenario":
        """The same problem with its goal list in random order (name + '-shuffled').

        The goals are unlabeled, so the problem is unchanged; what changes is the goal
        robot n holds by default in the assignment protocol (goal n: a group shares out
        only its own robots' goals, gpg_core.assignment.plan), which then no longer
        follows the generator's order."""
        order = np.random.default_rng(seed).permutation(self.goals.shape[0])
        return replace(self, name=f"{self.name}-shuffled", goals=self.goals[order])

    def validate(self, source: str = "scenario", min_start_separation: float | None = None) -> None:
        """Raise ScenarioError unless the scenario is well formed.

        Checks: at least one robot and one goal (N robots and M goals may differ), finite numbers,
        positive radii and obstacle radii, and starts pairwise at least
        `min_start_separation` apart (default 2 * robot_radius, i.e. no robot
        starts in collision).
        """
        shown = self.name if self.name.isprintable() else repr(self.name)  # errors stay one line
        where = f"{source} ({shown})" if self.name else source
        if self.num_robots == 0:
            raise ScenarioError(f"{where}: 'starts' is empty; a scenario needs at least one robot")
        if self.goals.shape[0] == 0:
            raise ScenarioError(f"{where}: 'goals' is empty; a scenario needs at least one goal")
        previous = 0.0
        for k, (t, goals) in enumerate(self.goal_changes):
            if not (math.isfinite(t) and t > previous):
                raise ScenarioError(f"{where}: goal_changes[{k}] has t = {t}, expected times that increase from > 0 s")
            if goals.shape[0] == 0:
                raise ScenarioError(f"{where}: goal_changes[{k}] has no goals")
            if not np.all(np.isfinite(goals)):
                raise ScenarioError(f"{where}: goal_changes[{k}] has a goal that is not finite")
            previous = t
        for key, values in (("starts", self.starts), ("goals", self.goals), ("obstacles", self.obstacles)):
            if not np.all(np.isfinite(values)):
                row = int(np.argwhere(~np.isfinite(values))[0][0])
                raise ScenarioError(f"{where}: '{key}' row {row} is not finite: {values[row].tolist()}")
        for key, value in (("robot_radius", self.robot_radius), ("goal_radius", self.goal_radius)):
            if not (math.isfinite(value) and value > 0):
                raise ScenarioError(f"{where}: '{key}' must be a positive number of metres, got {value}")
        if self.obstacles.shape[0] and np.any(self.obstacles[:, 2] <= 0):
            row = int(np.argmax(self.obstacles[:, 2] <= 0))
            raise ScenarioError(f"{where}: obstacle {row} has radius {self.obstacles[row, 2]}, expected > 0")
        separation = 2 * self.robot_radius if min_start_separation is None else min_start_separation
        closest = closest_pair(self.starts)
        if closest is not None and closest[2] < separation:
            i, j, d = closest
            raise ScenarioError(
                f"{where}: starts {i} and {j} are {d:.3f} m apart, expected at least {separation:.3f} m"
            )
        if self.obstacles.shape[0]:
            gap = (
                np.linalg.norm(self.starts[:, None, :] - self.obstacles[None, :, :2], axis=-1)
                - self.obstacles[None, :, 2]
                - self.robot_radius
            )
            if np.any(gap < 0):
                i, m = np.unravel_index(int(np.argmin(gap)), gap.shape)
                raise ScenarioError(f"{where}: start {i} overlaps obstacle {m}")
        for label, goals in [("goals", self.goals)] + [(f"goal_changes[{k}]", g) for k, (_, g) in
                                                        enumerate(self.goal_changes)]:
            self._check_coverable(where, label, goals)

    def _check_coverable(self, where: str, label: str, goals: np.ndarray) -> None:
        problem = uncoverable_goal(goals, self.robot_radius, self.goal_radius, self.obstacles, label)
        if problem:
            raise ScenarioError(f"{where}: {problem}")

    def to_dict(self) -> dict:
        data = {
            "name": self.name,
            "robot_radius": float(self.robot_radius),
            "goal_radius": float(self.goal_radius),
            "starts": np.round(self.starts, 6).tolist(),
            "goals": np.round(self.goals, 6).tolist(),
        }
        if self.obstacles.shape[0]:
            data["obstacles"] = np.round(self.obstacles, 6).tolist()
        if self.goal_changes:
            data["goal_changes"] = [{"t": t, "goals": np.round(g, 6).tolist()} for t, g in self.goal_changes]
        return data


def uncoverable_goal(goals: np.ndarray, robot_radius: float, goal_radius: float, obstacles: np.ndarray | None = None,
                     label: str = "goals") -> str | None:
    """One line naming a goal of list `goals` [M, 2] (m) that no robot of radius robot_radius (m) can cover, or
    None: two goals closer than 2 robot_radius (two robots cannot stand on both), or one whose goal_radius disk
    lies inside an obstacle [K, 3] (x, y, r) grown by robot_radius (|goal - centre| + goal_radius < r +
    robot_radius)."""
    closest = closest_pair(goals)
    if closest is not None and closest[2] < 2 * robot_radius - 1e-9:
        i, j, d = closest
        return (f"{label} {i} and {j} are {d:.3f} m apart, expected at least {2 * robot_radius:.3f} m "
                f"(2 x robot_radius: two robots cannot cover both)")
    if obstacles is not None and len(obstacles) and len(goals):
        reach = (np.linalg.norm(goals[:, None, :] - obstacles[None, :, :2], axis=-1) + goal_radius
                 - obstacles[None, :, 2] - robot_radius)
        if np.any(reach < -1e-9):
            i, m = np.unravel_index(int(np.argmin(reach)), reach.shape)
            return f"goal {i} of {label} lies inside obstacle {m}: no robot can reach it"
    return None


def closest_pair(points: np.ndarray) -> tuple[int, int, float] | None:
    """Indices and distance (m) of the closest pair of [N, 2] points, None if N < 2.

    Uses a KD-tree, so it is O(N log N) and fine for N in the thousands.
    """
    if points.shape[0] < 2:
        return None
    from scipy.spatial import cKDTree

    distances, indices = cKDTree(points).query(points, k=2)
    i = int(np.argmin(distances[:, 1]))
    # of two points at one place the tree may name either first, the point itself among them
    j = int(indices[i, 1]) if int(indices[i, 1]) != i else int(indices[i, 0])
    return min(i, j), max(i, j), float(distances[i, 1])


def _read_mapping(path: Path) -> dict:
    text = path.read_text()
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ScenarioError(f"{path}: not valid YAML ({yaml_error_text(error)})") from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ScenarioError(f"{path}: not valid JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a mapping with 'starts' and 'goals', got {type(data).__name__}")
    return data


def yaml_error_text(error) -> str:
    """A YAML error in one line, with the line and column where the parser stopped ('line 3, column 7: ...')."""
    mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}" if mark is not None else problem


def _as_rows(path: Path, data: dict, key: str, width: int, required: bool) -> np.ndarray:
    if key not in data or data[key] is None:
        if required:
            raise ScenarioError(f"{path}: missing '{key}'")
        return np.zeros((0, width))
    try:
        rows = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise ScenarioError(f"{path}: '{key}' must be a list of [{', '.join('xyr'[:width])}] numbers") from None
    if rows.size == 0:
        return np.zeros((0, width))
    if rows.ndim != 2 or rows.shape[1] != width:
        raise ScenarioError(f"{path}: '{key}' has shape {list(rows.shape)}, expected [rows, {width}]")
    return rows


def _goal_changes(path: Path, data: dict) -> list[tuple[float, np.ndarray]]:
    changes = data.get("goal_changes") or []
    if not isinstance(changes, list):
        raise ScenarioError(f"{path}: 'goal_changes' must be a list of {{t, goals}} entries")
    parsed = []
    for k, change in enumerate(changes):
        if not isinstance(change, dict) or "t" not in change or "goals" not in change:
            raise ScenarioError(f"{path}: goal_changes[{k}] must be a mapping with 't' (s) and 'goals'")
        problem = unknown_key_error(f"{path}: goal_changes[{k}]", change, GOAL_CHANGE_KEYS)
        if problem:
            raise ScenarioError(problem)
        try:
            t = float(change["t"])
        except (TypeError, ValueError):
            raise ScenarioError(f"{path}: goal_changes[{k}].t must be a number of seconds") from None
        parsed.append((t, _as_rows(path, change, "goals", 2, True)))
    return parsed


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (JSON, or YAML by its .yaml/.yml suffix)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    return scenario_from_mapping(_read_mapping(path), source=path)


def scenario_from_mapping(data: dict, source: str | Path = "scenario") -> Scenario:
    """Build and validate a scenario from the file contract's mapping (errors name `source`)."""
    path = Path(source)
    problem = unknown_key_error(str(path), data, SCENARIO_KEYS)
    if problem:
        raise ScenarioError(problem)
    try:
        robot_radius = float(data.get("robot_radius", 0.1))
        goal_radius = float(data.get("goal_radius", 0.1))
    except (TypeError, ValueError):
        raise ScenarioError(f"{path}: 'robot_radius' and 'goal_radius' must be numbers (m)") from None
    scenario = Scenario(
        name=str(data.get("name") or path.stem),
        starts=_as_rows(path, data, "starts", 2, True),
        goals=_as_rows(path, data, "goals", 2, True),
        robot_radius=robot_radius,
        goal_radius=goal_radius,
        obstacles=_as_rows(path, data, "obstacles", 3, False),
        goal_changes=_goal_changes(path, data),
    )
    scenario.validate(source=str(path))
    return scenario


def save_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write a scenario as JSON, or YAML when the suffix is .yaml/.yml."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        path.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
    else:
        path.write_text(json.dumps(scenario.to_dict(), indent=1))
    return path
