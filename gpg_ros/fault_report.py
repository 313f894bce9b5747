"""Tell a dead or cut-off agent from an overloaded machine, from what the simulator saw.

The simulator's `/diagnostics` has, once per simulated second, one status per
robot base: ERROR while the robot has had no command for longer than a second
(its agent dead, cut off, or not started), WARN when commands expired in that
second. The two faults look different there:
- a dead or cut-off agent: one robot (or one host's robots) ERROR for many
  seconds in a row, to the end (dead) or until it heals (partition);
- an overloaded machine: commands expire a few at a time across many robots,
  none silent for long.
`fault_lines` turns that into one line per finding, for gpg-swarm and gpg-analyze.
"""
from __future__ import annotations

OVERLOAD_SHARE = 0.02  # share of expired commands, over robots never silent, above which the machine fell behind


def silences(levels: list[tuple[float, int]]) -> list[tuple[float, float | None]]:
    """[(t0, t1)] spans in which a robot base reported ERROR (t1 None: until the end)."""
    spans, start = [], None
    for t, level in sorted(levels):
        if level >= 2 and start is None:
            start = t
        elif level < 2 and start is not None:
            spans.append((start, t))
            start = None
    if start is not None:
        spans.append((start, None))
    return spans


def fault_lines(base_levels: dict[int, list[tuple[float, int]]], expired_by_robot: dict[int, int], steps: int,
                num_robots: int, known: dict[int, str] | None = None,
                network_faults: str | None = None) -> list[str]:
    """Findings, one line each: silent robots (with what the launcher `known`s of them), then expired
    commands spread over many robots: overload, or with `network_faults` (e.g. 'loss 0.3') lost poses."""
    known = known or {}
    lines, silent = [], set()
    for robot in sorted(base_levels):
        spans = silences(base_levels[robot])
        if not spans:
            continue
        silent.add(robot)
        described = ", ".join(f"from {t0:.1f} s to the end" if t1 is None else f"from {t0:.1f} to {t1:.1f} s"
                              for t0, t1 in spans)
        cause = known.get(robot) or ("its agent is dead or cut off" if spans[-1][1] is None
                                     else "cut off or stalled, then back")
        lines.append(f"robot_{robot}: no commands {described} (stopped by the watchdog): {cause}")
    others = [r for r in range(num_robots) if r not in silent]
    if others and steps:
        expired = sum(expired_by_robot.get(r, 0) for r in others)
        share = expired / (steps * len(others))
        touched = sum(1 for r in others if expired_by_robot.get(r, 0))
        if share > OVERLOAD_SHARE:
            cause = (f"with {network_faults}, commands that waited on lost or late messages (or an overloaded "
                     f"machine)" if network_faults else "the machine did not keep up (overloaded)")
            lines.append(f"{share:.1%} of the commands of {len(others)} robots never silent for long expired, spread "
                         f"over {touched} of them: {cause}, no agent died")
    return lines
