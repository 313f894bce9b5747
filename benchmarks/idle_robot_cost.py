"""What a planned, quiet robot's assignment costs per control step in-process, without ROS: the share a real-time
agent pays for it besides DDS.

    .venv/bin/python benchmarks/idle_robot_cost.py [--robots 30] [--policy DIR] [--steps 40] [--repeats 8]

N robots stand on the goals of the ring at F2 (gpg_core.formations), each with
its own protocol state (gpg_core.assignment.robot.RobotAssignment) and real-time
schedule (gpg_core.assignment.schedule.AssignmentSchedule), as robot_agent
drives them: every control step (dt = 0.1 s) each robot computes whom to follow
and its goal on positions jittered by 0.1 mm (real poses change every step, so
nothing is cached across steps), and every round (0.02 s) the robots whose
schedule runs one do it; each message sent is encoded and decoded once (a host
decodes a message once for all its agents) and heard by the robots that follow
its sender. After 100 steps every robot is idle (planned, quiet: it runs only
the keep-alive round of each step). Printed: the wall time of that work per
robot and control step, min and median over --repeats runs of --steps steps,
in us. Run two versions side by side (PYTHONPATH and the script from a
worktree) to compare them: the machine's speed varies from hour to hour.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpg_core.assignment.robot import RobotAssignment  # noqa: E402
from gpg_core.assignment.schedule import AssignmentSchedule  # noqa: E402
from gpg_core.formations import formation_scenario  # noqa: E402
from gpg_core.policy_folder import PolicyError, load_policy  # noqa: E402
from gpg_msgs_py import assignment as wire  # noqa: E402

JITTER_M = 1e-4  # m of noise on every pose each step
DT = 0.1  # s, the control step
SETTLE_STEPS = 100  # steps before the measured ones: every robot has planned and gone quiet


class IdleSwarm:
    """N robots' assignments on the goals of a scene, stepped as robot_agent steps them in real time."""

    def __init__(self, config, goals: np.ndarray, seed: int = 0):
        self.config, self.goals = config, goals
        self.robots = [RobotAssignment(config, robot, len(goals)) for robot in range(len(goals))]
        for robot in self.robots:
            robot.new_goals(goals)
        self.schedules = [AssignmentSchedule(robot, False, DT, 0.05) for robot in self.robots]
        self.rounds_per_step = config.assignment.rounds_per_step(DT)
        self.rng = np.random.default_rng(seed)
        self.step = 0

    def run(self, steps: int) -> float:
        """Wall s spent in the robots' assignment work over the next `steps` control steps."""
        spent = 0.0
        for _ in range(steps):
            positions = self.goals + self.rng.normal(0.0, JITTER_M, self.goals.shape)
            started = time.perf_counter()
            for schedule in self.schedules:
                schedule.assignment.following(positions)
                schedule.assignment.goal(positions)
            for number in range(self.rounds_per_step * self.step, self.rounds_per_step * (self.step + 1)):
                self._round(number * self.config.assignment.round_time_s, positions)
            spent += time.perf_counter() - started
            self.step += 1
        return spent

    def _round(self, now: float, positions: np.ndarray) -> None:
        """One round at `now` (s): the robots that run it, their messages over the wire, heard."""
        sent = {}
        for schedule in self.schedules:
            if not schedule.skips(now):
                message = schedule.run(now, positions)
                if message is not None:
                    sent[schedule.assignment.robot_id] = wire.encode_cdr(message)
        received = {sender: wire.decode_cdr(data, self.config.assignment, len(self.goals)) for sender, data in sent.items()}
        for schedule in self.schedules:
            for sender in schedule.following:
                if sender in received and sender != schedule.assignment.robot_id:
                    schedule.hear(sender, received[sender].round, received[sender].message)
                    schedule.note_news(received[sender].message)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=30)
    p.add_argument("--policy", default=str(ROOT / "policies" / "single_integrator_delayed"))
    p.add_argument("--steps", type=int, default=40, help="control steps per timed run (default 40)")
    p.add_argument("--repeats", type=int, default=8, help="timed runs (default 8)")
    args = p.parse_args()
    if args.robots < 2 or args.steps < 1 or args.repeats < 1:
        p.error("--robots must be >= 2, --steps and --repeats >= 1")
    try:
        policy = load_policy(args.policy)
    except PolicyError as error:
        p.error(f"--policy: {error}")
    if policy.config.observation.goal_selection != "assigned":
        p.error(f"--policy {args.policy}: its goal selection is not the assignment protocol")
    swarm = IdleSwarm(policy.config, formation_scenario("ring", args.robots, "F2").goals)
    swarm.run(SETTLE_STEPS)
    idle = sum(robot.idle for robot in swarm.robots)
    per_robot_step = [swarm.run(args.steps) / args.robots / args.steps * 1e6 for _ in range(args.repeats)]
    print(f"{args.robots} robots on the ring at F2, policy {Path(args.policy).name}: {idle} of {args.robots} idle; "
          f"assignment work per robot-step (following, goal, rounds, encoding, decoding once, hearing): "
          f"min {min(per_robot_step):.0f} us, median {statistics.median(per_robot_step):.0f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
