"""A run driven only through the real-fleet bridge, and its plain bag read back with the scenario file.

    .venv/bin/python benchmarks/bridge_run.py [--scenario scenarios/goal_changes/ring-grid-chevron-10.json]
                                              [--rate 1] [--max-time 75]

Runs `gpg-swarm --bridge` (real DDS, real time): the simulator publishes only
each robot's odometry; gpg_ros.pose_aggregator builds /swarm/poses from it;
gpg_ros.goals_publisher publishes the scenario's first goal list and each goal
change sent to it on /swarm/goals_request at its time. Prints gpg-swarm's
summary (every goal list against CAPT from where the robots stood). Then it
keeps only /swarm/poses of the run's bag, what `ros2 bag record /swarm/poses`
on a real fleet would hold, and prints `gpg-analyze PLAIN_BAG --scenario FILE`
of it: the same coverage and times from the poses alone.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.profile_runtime import run_environment  # noqa: E402
from gpg_msgs_py import topics  # noqa: E402


def keep_poses(bag: Path, plain: Path) -> int:
    """Write `plain`, a bag of `bag`'s /swarm/poses messages only (as recorded: raw CDR, receive times); their
    count."""
    count = 0
    with Reader(bag) as reader, Writer(plain, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        wanted = [c for c in reader.connections if c.topic == topics.SWARM_POSES]
        out = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=None, msgdef=c.msgdef.data,
                                           rihs01=c.digest) for c in wanted}
        for connection, timestamp, raw in reader.messages(connections=wanted):
            writer.write(out[connection.id], timestamp, raw)
            count += 1
    return count


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=str(ROOT / "scenarios" / "goal_changes" / "ring-grid-chevron-10.json"))
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator"))
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--max-time", type=float, default=75.0)
    args = p.parse_args()
    env = run_environment()
    with tempfile.TemporaryDirectory() as tmp:
        bag, plain = Path(tmp) / "bag", Path(tmp) / "plain_bag"
        run = subprocess.run([sys.executable, "-m", "gpg_ros.swarm", "--policy", args.policy, "--scenario",
                              args.scenario, "--bag", str(bag), "--bridge", "--rate", str(args.rate), "--max-time",
                              str(args.max_time), "--no-plots", "--quiet"], cwd=ROOT, env=env, capture_output=True,
                             text=True)
        print(f"gpg-swarm --bridge (ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}), exit {run.returncode}:")
        print("\n".join(line for line in run.stdout.splitlines() if not line.startswith("[INFO]")))
        if run.returncode != 0:
            print(run.stderr[-3000:], file=sys.stderr)
            return 1
        count = keep_poses(bag, plain)
        print(f"\nthe plain bag: {count} {topics.SWARM_POSES} messages and nothing else; gpg-analyze --scenario:")
        analysed = subprocess.run([sys.executable, "-m", "gpg_ros.analyze", str(plain), "--scenario", args.scenario,
                                   "--out", str(Path(tmp) / "plots")], cwd=ROOT, capture_output=True, text=True)
        print(analysed.stdout.split("  /swarm/poses")[0].rstrip() if analysed.returncode == 0 else analysed.stderr)
        return analysed.returncode


if __name__ == "__main__":
    sys.exit(main())
