"""One-line notes for the user on how the assignment will meet a scene (gpg-eval and gpg-swarm print them)."""
from __future__ import annotations

from gpg_core.assignment.groups import separated_groups_note

# bytes the protocol keeps per robot and robot id it knows of (gpg_core.assignment.protocol.ProtocolState: the
# entry's stamp, gone, x, y, generation and claim, and fresh, changed_at, heard_at, heard_token, heard_round,
# unheard): every robot holds a table over all N ids, so a swarm holds N^2 of them
TABLE_BYTES_PER_ENTRY = 82
LARGE_SWARM = 2000  # robots from which the tables' memory is worth a word before the work starts


def table_memory_bytes(num_robots: int) -> int:
    """Bytes of the N robots' tables together (N^2 entries), in gpg-eval's one process or over the agents'."""
    return TABLE_BYTES_PER_ENTRY * num_robots * num_robots


def large_swarm_note(config, num_robots: int) -> str | None:
    """One line, before the work starts, for a policy with the assignment on LARGE_SWARM robots or more: the
    memory the tables will take (it grows as N^2), else None."""
    if config.observation.goal_selection != "assigned" or num_robots < LARGE_SWARM:
        return None
    gigabytes = table_memory_bytes(num_robots) / 1e9
    return (f"{num_robots} robots: the assignment keeps a table of all {num_robots} robots in every robot, about "
            f"{gigabytes:.1f} GB together (N^2), and each step costs in proportion; expect a long run")


def available_memory_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (bytes), None where there is none."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def memory_problem(config, num_robots: int) -> str | None:
    """One line when the N robots' tables (table_memory_bytes) cannot fit in this machine's available memory (a
    run that would end killed for it, after minutes of silence), else None."""
    if config.observation.goal_selection != "assigned":
        return None
    needed, available = table_memory_bytes(num_robots), available_memory_bytes()
    if available is None or needed <= available:
        return None
    return (f"{num_robots} robots need about {needed / 1e9:.1f} GB for the assignment's tables (every robot keeps "
            f"all {num_robots}: N^2 entries), and this machine has {available / 1e9:.1f} GB available; run fewer "
            f"robots")


def scene_notes(config, scenario) -> list[str]:
    """The notes for policy config `config` (ControllerConfig) on `scenario`: a large swarm's memory
    (large_swarm_note), robots that start out of each other's range (groups.separated_groups_note)."""
    notes = [large_swarm_note(config, scenario.num_robots), separated_groups_note(config, scenario.starts)]
    return [note for note in notes if note]
