"""One-line notes for the user on how the swap assignment will meet a scene (gpg-eval and gpg-swarm print them)."""
from __future__ import annotations

from gpg_core.assignment.custody import unkept_goals_note
from gpg_core.assignment.groups import separated_groups_note


def scene_notes(config, scenario) -> list[str]:
    """The notes for policy config `config` (ControllerConfig) on `scenario`: goals no robot will ever keep
    (custody.unkept_goals_note), robots that start out of each other's range (groups.separated_groups_note)."""
    notes = (unkept_goals_note(config, scenario.num_robots, len(scenario.goals)),
             separated_groups_note(config, scenario.starts))
    return [note for note in notes if note]
