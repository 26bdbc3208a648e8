"""The zenoh key layout of a run. Everything a run says is under `legodrive/<run id>/`:

| key | publisher | message |
| --- | --- | --- |
| `sim/observation` | simulator | Observation, one per agent step |
| `agent/plan` | agent | Plan answering one observation (signed, see `lego_protocol.access`) |
| `sim/status` | simulator | Status ("done" when the run ends) |
| `agent/status` | agent | Status ("ready", with what the agent reads) |
| `episode/events` | simulator | EpisodeEvent |
| `sim/progress` | simulator | Progress, at most twice a second, for monitors |
"""
from __future__ import annotations

import re

PREFIX = "legodrive"
KEYS = {"observation": "sim/observation", "plan": "agent/plan", "sim_status": "sim/status",
        "agent_status": "agent/status", "events": "episode/events", "progress": "sim/progress"}
# who publishes on each key, and which message it carries (the table above, as data)
PUBLISHED_BY = {"observation": ("simulator", "Observation"), "plan": ("agent", "Plan"),
                "sim_status": ("simulator", "Status"), "agent_status": ("agent", "Status"),
                "events": ("simulator", "EpisodeEvent"), "progress": ("simulator", "Progress")}
_RUN_ID = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


class TransportError(RuntimeError):
    """The link to the other side could not be opened, or a run id is not one."""


def check_run_id(run_id: str) -> str:
    if not isinstance(run_id, str) or not _RUN_ID.match(run_id):
        raise TransportError(f"run id {run_id!r} must be 1-64 letters, digits, '-' or '_'")
    return run_id


def run_base(run_id: str) -> str:
    return f"{PREFIX}/{check_run_id(run_id)}"


def keys(run_id: str) -> dict[str, str]:
    """Every key of run `run_id`, by its name in `KEYS`."""
    base = run_base(run_id)
    return {name: f"{base}/{suffix}" for name, suffix in KEYS.items()}
