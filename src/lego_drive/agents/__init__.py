"""Agents: Observation in, Plan out. `make_agent(name)` builds one by name."""
from __future__ import annotations

from typing import Callable

AGENTS = ("oracle",)


def make_agent(name: str, **kwargs) -> Callable:
    if name == "oracle":
        from lego_drive.agents.oracle import OracleAgent

        return OracleAgent(**kwargs)
    raise ValueError(f"unknown agent {name!r}; available: {', '.join(AGENTS)}")
