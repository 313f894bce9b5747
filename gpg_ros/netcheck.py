"""Check that feature messages cross the network between two computers (or two laboratory hosts).

    python -m gpg_ros.netcheck send --seconds 30 [--robot 0] [--hz 20]
    python -m gpg_ros.netcheck receive --seconds 30 [--robot 0]

`send` publishes robot ROBOT's feature messages (the real wire format and the
real-time QoS of robot_agent, gpg_msgs_py.features) at HZ; `receive` decodes
them and prints one JSON line per message, {"t": wall time s, "step": k},
then a summary line {"received": n}. Run one on each robot: if nothing
arrives, discovery (multicast) or the link is the problem, not the policy.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import rclpy
from std_msgs.msg import Float64MultiArray

from gpg_msgs_py import features as wire
from gpg_msgs_py import runtime, topics

VECTOR_SIZE = 8


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="gpg_ros.netcheck", description=__doc__.split("\n\n")[0])
    p.add_argument("role", choices=("send", "receive"))
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--robot", type=int, default=0)
    p.add_argument("--hz", type=float, default=20.0)
    args = p.parse_args(argv)
    stop = runtime.init([])
    node = rclpy.create_node(f"netcheck_{args.role}")
    executor = runtime.make_executor()
    executor.add_node(node)
    received = 0
    if args.role == "send":
        publisher = node.create_publisher(Float64MultiArray, topics.features_topic(args.robot), topics.FEATURES_REALTIME)
    else:
        def on_message(data: bytes) -> None:
            nonlocal received
            message = wire.decode_cdr(data, [VECTOR_SIZE])
            received += 1
            print(json.dumps({"t": round(time.time(), 4), "step": message.step}), flush=True)

        node.create_subscription(Float64MultiArray, topics.features_topic(args.robot), on_message,
                                 topics.FEATURES_REALTIME, raw=True)
    end, step, next_send = time.monotonic() + args.seconds, 0, time.monotonic()
    try:
        while not stop and time.monotonic() < end:
            if args.role == "send" and time.monotonic() >= next_send:
                publisher.publish(wire.encode_cdr(wire.FeatureMessage(args.robot, step, 0, 1,
                                                                      np.full(VECTOR_SIZE, 0.5))))
                step += 1
                next_send += 1.0 / args.hz
            executor.spin_once(timeout_sec=0.005)
    finally:
        runtime.shutdown(executor, [node])
    if args.role == "receive":
        print(json.dumps({"received": received}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
