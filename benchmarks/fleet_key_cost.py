"""What the fleet key costs: signing and checking one robot message, and a robot's messages of one step.

    .venv/bin/python benchmarks/fleet_key_cost.py [--repeats 2000]

Times, side by side in one process (median of 7 batches of --repeats), encoding
and decoding a feature message (18 values, the shipped policy's first layer)
and a full assignment message (8 links, 32 entries), open and keyed
(HMAC-SHA256, gpg_msgs_py.fleet_key), and prints the cost per message and what
a robot pays per control step: per exchange round it sends one feature message
and hears its k = 3 neighbours', and per step it sends up to 5 assignment
messages and hears its 8 links' (the busiest case: every round carrying
entries; an idle robot sends one header a step). Compare with
benchmarks/cpu_by_thread.py's CPU per robot-step (about 1900 us at N = 30 in
real time).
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

from gpg_core.assignment.protocol import ProtocolSpec  # noqa: E402
from gpg_core.assignment.robot import AssignmentMessage  # noqa: E402
from gpg_msgs_py import assignment as assignment_wire  # noqa: E402
from gpg_msgs_py import features as wire  # noqa: E402
from gpg_msgs_py.fleet_key import FleetKey  # noqa: E402

EXCHANGE_ROUNDS, NEIGHBOURS, ASSIGNMENT_ROUNDS, LINKS = 2, 3, 5, 8


def per_call_us(function, repeats: int) -> float:
    """Median over 7 batches of the wall time of one call, us."""
    batches = []
    for _ in range(7):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        batches.append((time.perf_counter() - start) / repeats * 1e6)
    return statistics.median(batches)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=2000)
    args = p.parse_args()
    key, spec = FleetKey(b"a benchmark's fleet secret 32 b."), ProtocolSpec()
    feature = wire.FeatureMessage(3, 1000, 0, 1, np.linspace(-1, 1, 18))
    assignment = AssignmentMessage(sender=2, epoch=12345, generation=(1 << 20) + 2, round=40, digest=987654321,
                                   known=30, listed=tuple(range(8)),
                                   entries=np.tile(np.array([[0, 1.5, 0, 0.5, 1.0, 0, 4]], dtype=np.float64), (32, 1)))
    rows = []
    for name, encode, decode in (
            ("feature (18 values)", lambda k: wire.encode_cdr(feature, k), lambda d, k: wire.decode_cdr_once(d, [18, 32], k)),
            ("assignment (32 entries)", lambda k: assignment_wire.encode_cdr(assignment, k),
             lambda d, k: assignment_wire.decode_cdr(d, spec, 100, k))):
        cost = {}
        for keyed in (None, key):
            data = encode(keyed)
            cost[keyed is not None] = (per_call_us(lambda: encode(keyed), args.repeats),
                                       per_call_us(lambda: decode(data, keyed), args.repeats))
        rows.append((name, cost))
        (open_encode, open_decode), (keyed_encode, keyed_decode) = cost[False], cost[True]
        print(f"{name}: encode {open_encode:.1f} -> {keyed_encode:.1f} us, decode {open_decode:.1f} -> "
              f"{keyed_decode:.1f} us (keyed - open: sign {keyed_encode - open_encode:.1f} us, check "
              f"{keyed_decode - open_decode:.1f} us)")
    (_, feature_cost), (_, assignment_cost) = rows
    sign_f, check_f = (feature_cost[True][i] - feature_cost[False][i] for i in (0, 1))
    sign_a, check_a = (assignment_cost[True][i] - assignment_cost[False][i] for i in (0, 1))
    step = EXCHANGE_ROUNDS * (sign_f + NEIGHBOURS * check_f) + ASSIGNMENT_ROUNDS * (sign_a + LINKS * check_a)
    print(f"per robot-step, the busiest case ({EXCHANGE_ROUNDS} exchange rounds with {NEIGHBOURS} neighbours, "
          f"{ASSIGNMENT_ROUNDS} full assignment rounds with {LINKS} links): {step:.0f} us of added CPU")
    idle = EXCHANGE_ROUNDS * (sign_f + NEIGHBOURS * check_f) + (sign_a + LINKS * check_a)
    print(f"per robot-step, a planned and quiet robot (one assignment header a step, its {LINKS} links' heard): "
          f"{idle:.0f} us (at most; headers are shorter than full messages)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
