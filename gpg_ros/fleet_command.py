"""fleet_command: an operator's signed commands to a keyed fleet (the e-stop, a new goal list, the obstacles).

    python -m gpg_ros.fleet_command --fleet-key FILE estop on|off
    python -m gpg_ros.fleet_command --fleet-key FILE goals GOAL_FILE
    python -m gpg_ros.fleet_command --fleet-key FILE obstacles SCENARIO_FILE [--hold S]

A keyed fleet acts only on signed state (gpg_msgs_py.signed_state): a plain
`ros2 topic pub /swarm/estop` or `/goals` is not read. This publishes the
e-stop's signed companion (`/swarm/estop_signed`, latched), or a goal list from a
scenario or goal file as a signed request to the fleet's goals publisher
(`/swarm/goals_request_signed`), which checks it and puts it out, or the
obstacle disks of a scenario file (`/obstacles_signed`, latched; a real fleet
without a simulator gets its obstacles this way). Then it stays up for `--hold`
s so that DDS delivers the latched message to every reader (robots that start
later need it up longer), repeating an e-stop or obstacle list every
signed_state.REPEAT_S. Stamps are wall time (a keyed fleet refuses a stamp older
than the newest it took).
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from std_msgs.msg import Float64MultiArray

from gpg_core.cli.errors import reports_user_errors
from gpg_msgs_py import runtime, signed_state, topics
from gpg_msgs_py.fleet_key import FleetKey, FleetKeyError
from gpg_ros.goals_publisher import read_goal_file


@reports_user_errors("fleet_command", FleetKeyError, runtime.DomainError)
def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="fleet_command", description=__doc__.split("\n\n")[0])
    p.add_argument("--fleet-key", required=True, metavar="FILE", help="the fleet's shared secret (owner-only file)")
    p.add_argument("--hold", type=float, default=3.0, help="s to stay up after publishing (default 3)")
    commands = p.add_subparsers(dest="command", required=True)
    estop = commands.add_parser("estop", help="every robot commands zero (on) or resumes (off)")
    estop.add_argument("state", choices=("on", "off"))
    goals = commands.add_parser("goals", help="a new goal list, through the fleet's goals publisher")
    goals.add_argument("file", help="scenario or goal file (YAML or JSON)")
    obstacles = commands.add_parser("obstacles", help="the obstacle disks of a scenario file, for every robot")
    obstacles.add_argument("file", help="scenario file (YAML or JSON) whose obstacles to publish")
    args = p.parse_args(argv)
    key = FleetKey.load(args.fleet_key)
    if args.command == "estop":
        topic, values = signed_state.ESTOP_SIGNED, [1.0 if args.state == "on" else 0.0]
    elif args.command == "goals":
        topic, values = signed_state.GOALS_REQUEST_SIGNED, read_goal_file(args.file)[0]
    else:
        topic, values = signed_state.OBSTACLES_SIGNED, read_goal_file(args.file)[3]
    runtime.check_domain_id()
    stop = runtime.init([])
    node = rclpy.create_node("fleet_command")
    try:
        publisher = node.create_publisher(Float64MultiArray, topic, topics.LATCHED)
        message = signed_state.encode(topic, key, node.get_clock().now().to_msg(), values)
        publisher.publish(message)
        print(f"fleet_command: published on {topic}; staying up {args.hold:g} s", file=sys.stderr)
        end = time.monotonic() + args.hold
        repeated_at = time.monotonic()
        while time.monotonic() < end and not stop:
            time.sleep(0.05)
            if topic != signed_state.GOALS_REQUEST_SIGNED and time.monotonic() - repeated_at >= signed_state.REPEAT_S:
                publisher.publish(message)  # the same stamp: a reader that took it refuses nothing, keeps it
                repeated_at = time.monotonic()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
