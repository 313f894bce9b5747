"""One-line notes for the user on how the assignment will meet a scene (gpg-eval and gpg-swarm print them)."""
from __future__ import annotations

from gpg_core.assignment.groups import separated_groups_note


def scene_notes(config, scenario) -> list[str]:
    """The notes for policy config `config` (ControllerConfig) on `scenario`: robots that start out of each
    other's range (groups.separated_groups_note)."""
    note = separated_groups_note(config, scenario.starts)
    return [note] if note else []
