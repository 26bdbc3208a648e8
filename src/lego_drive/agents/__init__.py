"""Agents: Observation in, Plan out. `make_agent(name)` builds one by name."""
from __future__ import annotations

from typing import Callable

AGENTS = ("oracle", "planner")


def make_agent(name: str, **kwargs) -> Callable:
    if name == "oracle":
        from lego_drive.agents.oracle import OracleAgent

        return OracleAgent(**kwargs)
    if name == "planner":
        from lego_drive.agents.planner import PlannerAgent

        return PlannerAgent(**kwargs)
    raise ValueError(f"unknown agent {name!r}; available: {', '.join(AGENTS)}")
