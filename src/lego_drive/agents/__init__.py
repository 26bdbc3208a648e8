"""Agents: Observation in, Plan out. `make_agent(name)` builds one by name."""
from __future__ import annotations

from typing import Callable

AGENTS = ("oracle", "planner", "lego-drive")
# agents that plan from the camera and the command alone: the runner sends them no goal hint
LEARNED_AGENTS = ("lego-drive",)


def make_agent(name: str, **kwargs) -> Callable:
    if name == "oracle":
        from lego_drive.agents.oracle import OracleAgent

        return OracleAgent(**kwargs)
    if name == "planner":
        from lego_drive.agents.planner import PlannerAgent

        return PlannerAgent(**kwargs)
    if name == "lego-drive":
        from lego_drive.agents.learned import LeGoDriveAgent

        return LeGoDriveAgent(**kwargs)
    raise ValueError(f"unknown agent {name!r}; available: {', '.join(AGENTS)}")
