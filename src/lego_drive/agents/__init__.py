"""Agents: Observation in, Plan out. `make_agent(name, **options)` builds one.

`name` is a built-in agent (`oracle`, `planner`, `lego-drive`), an import path
`package.module:factory`, or a name an installed package registers in the entry-point group
`lego_drive.agents`. A factory is called as `factory(**options)` and returns a callable
`agent(observation) -> Plan`; the agent declares the observation track it reads (`track`:
"sensors", "map" or "privileged"; default "privileged") and whether it reads the goal hint
(`reads_goal_hint`, default False), and may set `wants_frames = False` to skip the camera.
"""
from __future__ import annotations

import importlib
import inspect
import os
import sys
from importlib.metadata import entry_points
from typing import Callable

AGENTS = ("oracle", "planner", "lego-drive")
# agents that plan from the camera and the command alone: the runner sends them no goal hint
LEARNED_AGENTS = ("lego-drive",)
ENTRY_POINT_GROUP = "lego_drive.agents"


class AgentLoadError(ValueError):
    """An agent that cannot be built: a bad import path, a factory that raises or returns no agent."""


def _builtin(name: str) -> Callable:
    if name == "oracle":
        from lego_drive.agents.oracle import OracleAgent

        return OracleAgent
    if name == "planner":
        from lego_drive.agents.planner import PlannerAgent

        return PlannerAgent
    from lego_drive.agents.learned import LeGoDriveAgent

    return LeGoDriveAgent


def _import(module: str):
    """`module`, looked for on the path and then in the working directory (as `python -m` would,
    which the `lego-drive` script does not): `--agent examples.lane_keeper:make` from a checkout."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name != module.split(".")[0] or os.getcwd() in sys.path:
            raise
    sys.path.append(os.getcwd())
    return importlib.import_module(module)


def resolve_factory(name: str) -> Callable:
    """The factory `name` stands for (imported, not called); `AgentLoadError` says why not."""
    if not isinstance(name, str) or not name.strip():
        raise AgentLoadError(f"an agent is a name or package.module:factory, not {name!r}")
    if name in AGENTS:
        return _builtin(name)
    if ":" in name:
        mod, _, attr = name.partition(":")
        try:
            module = _import(mod)
        except Exception as e:  # not found, or its import failed: say which
            raise AgentLoadError(f"agent {name!r}: cannot import {mod!r} ({type(e).__name__}: {e})") from None
        factory = module
        for part in attr.split("."):
            factory = getattr(factory, part, None)
            if factory is None:
                raise AgentLoadError(f"agent {name!r}: {mod!r} has no {attr!r}")
        if not callable(factory):
            raise AgentLoadError(f"agent {name!r}: {attr!r} is not callable")
        return factory
    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if found:
        try:
            return found[0].load()
        except Exception as e:
            raise AgentLoadError(f"agent {name!r} (entry point {found[0].value}): {type(e).__name__}: {e}") from None
    registered = sorted(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))
    raise AgentLoadError(f"unknown agent {name!r}; available: {', '.join(AGENTS + tuple(registered))}, or "
                         f"package.module:factory")


def check_options(name: str, options: dict) -> None:
    """What can be told of a built-in learned agent's options without building it (a suite checks this
    before it writes anything): its thresholds' names and types, and that a named checkpoint exists.
    AgentLoadError says what is wrong; other agents' options are their factories' to judge."""
    if name not in LEARNED_AGENTS:
        return
    from pathlib import Path

    from lego_drive.agents.learned_config import DEFAULT_CONFIG, with_thresholds

    own = set(inspect.signature(_builtin(name)).parameters) - {"thresholds"}  # the rest are thresholds
    opts = {k: v for k, v in options.items() if k not in own}
    checkpoint = options.get("checkpoint")
    if checkpoint is not None and not Path(str(checkpoint)).is_file():
        raise AgentLoadError(f"agent {name!r}: checkpoint {checkpoint} is not a file")
    try:
        with_thresholds(DEFAULT_CONFIG, opts)
    except ValueError as e:
        raise AgentLoadError(f"agent {name!r}: {e}") from None


def make_agent(name: str, **options) -> Callable:
    factory = resolve_factory(name)
    if name in AGENTS:  # the built-ins raise their own clear errors (a bad checkpoint: AgentError)
        return factory(**options)
    try:
        agent = factory(**options)
    except Exception as e:
        raise AgentLoadError(f"agent {name!r}: its factory raised {type(e).__name__}: {e}") from None
    if not callable(agent):
        raise AgentLoadError(f"agent {name!r}: its factory returned {type(agent).__name__}, not a callable "
                             f"agent(observation) -> Plan")
    return agent
