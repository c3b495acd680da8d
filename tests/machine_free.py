"""Planner configs whose answers do not depend on the machine's speed.

The default config stops a cycle's searches at a wall-clock deadline
(``timing.search_deadline_s``), so that no cycle overruns the replanning
period on a slow or loaded machine. A test that compares plans or drives
bit for bit, or pins a search's counts, turns it off: on a slow machine a
search could otherwise stop early in one run and not in the other.
"""
from __future__ import annotations

from planner.config import PlannerConfig, load_planner_config


def machine_free(config: PlannerConfig | None = None) -> PlannerConfig:
    """``config`` (default: the shipped default) with the wall-clock
    deadline of the searches off."""
    config = load_planner_config() if config is None else config
    return config.replace(timing={"search_deadline_s": 0.0})
