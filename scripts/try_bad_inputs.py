"""Each input mistake users made, tried again: the exit status and the line each tool answers with.

    .venv/bin/python scripts/try_bad_inputs.py

For every case it makes the bad input in a temporary folder (a damaged policy
folder, a scenario with a typo, a node parameter out of range, ...), runs the
tool as a user would (gpg-eval, gpg-swarm, robot_agent, gpg-analyze) on a DDS
domain of its own with localhost discovery, and prints one row: the case, the
exit status, whether a traceback appeared, and the tool's last line. The tests
assert these answers (tests/test_cli.py, test_ros_agent.py, test_bag_analysis.py);
this prints them all in one place.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import run_environment  # noqa: E402

SI = ROOT / "policies" / "single_integrator"
RING = ROOT / "scenarios" / "n20" / "F2-chevron-20.json"


def policy_copy(tmp: Path, name: str, change=None, weights=None) -> Path:
    folder = tmp / name
    shutil.copytree(SI, folder, ignore=shutil.ignore_patterns("*.png", "baselines"))
    if change:
        description = json.loads((folder / "policy.json").read_text())
        change(description)
        (folder / "policy.json").write_text(json.dumps(description))
    if weights:
        weights(folder / "weights.npz")
    return folder


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:200])


def nan_weights(path: Path) -> None:
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["layer0_taps"] = arrays["layer0_taps"].copy()
    arrays["layer0_taps"][0, 0, 0] = np.nan
    np.savez(path, **arrays)


def scenario_file(tmp: Path, name: str, change) -> Path:
    data = json.loads(RING.read_text())
    change(data)
    path = tmp / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def main() -> int:
    env = run_environment()
    py = [sys.executable, "-m"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        truncated = policy_copy(tmp, "truncated", weights=truncate)
        huge = tmp / "huge.json"
        grid = np.stack(np.meshgrid(np.arange(317.0), np.arange(317.0)), -1).reshape(-1, 2)[:100_000]
        huge.write_text(json.dumps({"name": "huge", "starts": grid.tolist(), "goals": (grid + 0.5).tolist()}))

        def agent(*parameters):
            return py + ["gpg_ros.robot_agent", "--ros-args", "-p", f"policy:={SI}", "-p", "robot_id:=0",
                         *[w for p in parameters for w in ("-p", p)]]

        def evaluate(policy=SI, scenario=RING):
            return py + ["gpg_core.cli.eval", "--policy", str(policy), "--scenario", str(scenario), "--out",
                         str(tmp / "out"), "--max-time", "1"]

        cases = [
            ("robot_agent -p robot_radius:=-0.1", agent("robot_radius:=-0.1")),
            ("robot_agent -p robot_radius:=0.0", agent("robot_radius:=0.0")),
            ("robot_agent -p max_speed:=-1", agent("max_speed:=-1")),
            ("robot_agent -p control_rate:=-5", agent("control_rate:=-5")),
            ("robot_agent -p world_from_odom:=[1.0,2.0]", agent("world_from_odom:=[1.0,2.0]")),
            ("robot_agent -p hop_deadline:=abc", agent("hop_deadline:=abc")),
            ("robot_agent -p max_sped:=1 (a typo)", agent("max_sped:=1")),
            ("robot_agent --ros-args --help", py + ["gpg_ros.robot_agent", "--ros-args", "--help"]),
            ("gpg-swarm --agent-param max_sped=1", py + ["gpg_ros.swarm", "--policy", str(SI), "--scenario", str(RING),
                                                          "--bag", str(tmp / "b1"), "--agent-param", "max_sped=1"]),
            ("gpg-eval, truncated weights.npz", evaluate(truncated)),
            ("gpg-swarm, truncated weights.npz", py + ["gpg_ros.swarm", "--policy", str(truncated), "--scenario",
                                                       str(RING), "--bag", str(tmp / "b2")]),
            ("robot_agent, truncated weights.npz", py + ["gpg_ros.robot_agent", "--ros-args", "-p",
                                                         f"policy:={truncated}"]),
            ("gpg-eval, NaN weights", evaluate(policy_copy(tmp, "nan", weights=nan_weights))),
            ("gpg-eval, v_max: 0", evaluate(policy_copy(tmp, "vmax0", lambda d: d.update(v_max=0)))),
            ("gpg-eval, dt: -0.1", evaluate(policy_copy(tmp, "dt", lambda d: d.update(dt=-0.1)))),
            ("gpg-eval, v_maxx: 2 (a typo)", evaluate(policy_copy(tmp, "typo", lambda d: d.update(v_maxx=2.0)))),
            ("gpg-eval, dynamics: double_integrator on SI weights",
             evaluate(policy_copy(tmp, "di", lambda d: d.update(dynamics="double_integrator")))),
            ("gpg-eval, scenario key 'obstacle'",
             evaluate(scenario=scenario_file(tmp, "typo", lambda d: d.update(obstacle=[[5, 5, 1]])))),
            ("gpg-eval, two goals at one point",
             evaluate(scenario=scenario_file(tmp, "twice", lambda d: d["goals"].__setitem__(1, d["goals"][0])))),
            ("gpg-eval, a goal inside an obstacle",
             evaluate(scenario=scenario_file(tmp, "inside", lambda d: d.update(obstacles=[d["goals"][0] + [0.3]])))),
            ("gpg-eval, 100,000 robots", evaluate(scenario=huge)),
        ]
        print("| case | exit | traceback | answer |")
        print("|---|---|---|---|")
        for name, command in cases:
            result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
            text = (result.stderr.strip() or result.stdout.strip()).splitlines()
            last = text[-1] if text and result.returncode else (text[0] if text else "")
            if name.endswith("--help"):
                last = f"{len(result.stdout.splitlines())} lines of parameter table"
            print(f"| {name} | {result.returncode} | {'yes' if 'Traceback' in result.stderr else 'no'} | "
                  f"{last[:160]} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
