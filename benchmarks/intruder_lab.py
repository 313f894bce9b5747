"""The laboratory's intruder against a keyed fleet and against an open one, side by side.

    .venv/bin/python benchmarks/intruder_lab.py [--robots 30] [--rate 1] [--from 4] [--for 20]

Runs `gpg-swarm --rate R` on the 30-robot ring at F2 twice, with a participant
without the key (gpg_ros.intruder) publishing from T0 for D simulated seconds
every kind it knows (forged goal lists, e-stops, obstacles and poses, random
feature messages and replays of robot 0's messages, 10 a second each): first
with `--fleet-key` (a fresh owner-only key file), then without (the control
that shows the intruder works). Prints each run's summary row, what the
intruder sent and what the agents refused by cause.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import run_environment  # noqa: E402
from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.scenario import save_scenario  # noqa: E402
from gpg_ros.intruder import KINDS  # noqa: E402


@dataclass
class SwarmRun:
    """What one gpg-swarm run printed: its summary row's cells, the intruder's and the refusals' lines, every
    line of its output (the agents' log lines among them) and its exit status."""
    row: dict[str, str]
    shown: list[str]
    lines: list[str]
    returncode: int


def swarm_run(scenario: Path, bag: Path, rate: float, max_time: float, extra: list[str], env: dict) -> SwarmRun:
    """One real-time gpg-swarm run of the scenario file with the extra flags."""
    run = subprocess.run([sys.executable, "-m", "gpg_ros.swarm", "--policy", str(ROOT / "policies" / "single_integrator"),
                          "--scenario", str(scenario), "--bag", str(bag), "--rate", str(rate), "--max-time",
                          str(max_time), "--no-plots", "--quiet", *extra], cwd=ROOT, env=env, capture_output=True,
                         text=True)
    lines = run.stdout.splitlines() + run.stderr.splitlines()
    header = next((line for line in lines if line.startswith("| scenario |")), "")
    first = next((line for line in lines if line.startswith("| ") and not line.startswith(("| scenario", "|---",
                                                                                            "| **all"))), "")
    row = dict(zip([c.strip() for c in header.strip("|").split("|")], [c.strip() for c in first.strip("|").split("|")]))
    shown = [line.strip() for line in lines if line.startswith((first or "\0", "intruder: sent", "  refused by",
                                                                "simulated"))]
    return SwarmRun(row, shown, lines, run.returncode)


def scratch_fleet(tmp: Path, robots: int) -> tuple[Path, Path]:
    """(the ring-at-F2 scenario file, a fresh owner-only fleet key file) in `tmp`."""
    scenario = save_scenario(formation_scenario("ring", robots, "F2"), tmp / "ring.json")
    key = tmp / "fleet.key"
    key.write_bytes(os.urandom(32).hex().encode())
    key.chmod(0o600)
    return scenario, key


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=30)
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--from", dest="start", type=float, default=4.0)
    p.add_argument("--for", dest="span", type=float, default=20.0)
    p.add_argument("--max-time", type=float, default=60.0)
    args = p.parse_args()
    env = run_environment()
    intrusions = [w for kind in KINDS for w in ("--intruder", f"{kind}:{args.start:g}:{args.start + args.span:g}")]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scenario, key = scratch_fleet(tmp, args.robots)
        for name, keyed in (("keyed", ["--fleet-key", str(key)]), ("open (no key)", [])):
            run = swarm_run(scenario, tmp / f"bag_{len(keyed)}", args.rate, args.max_time, keyed + intrusions, env)
            print(f"{name} (ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, exit {run.returncode}):")
            print("\n".join(f"  {line}" for line in run.shown) or "\n".join(run.lines[-20:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
