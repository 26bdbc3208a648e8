"""Run one episode with the agent in-process or in its own process over zenoh."""
from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from pathlib import Path

from cosim.episode import EpisodeConfig, TownAssets, run_episode
from cosim.transport import InProcTransport, ZenohSimTransport
from lego_drive.agents import make_agent

TRANSPORTS = ("inproc", "zenoh")
AGENT_START_TIMEOUT_S = 30.0


class RunError(RuntimeError):
    pass


def new_run_id(prefix: str = "run") -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def agent_command(run_id: str, endpoint: str, agent: str, options: dict | None = None) -> list[str]:
    cmd = [sys.executable, "-m", "scenario_suite.cli", "agent", "--run-id", run_id, "--connect", endpoint,
           "--agent", agent]
    return cmd + (["--options", json.dumps(options)] if options else [])


def start_agent_process(run_id: str, endpoint: str, agent: str, options: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen(agent_command(run_id, endpoint, agent, options), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop_process(proc: subprocess.Popen, grace_s: float = 3.0) -> None:
    if proc.poll() is None:
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def run_single(cfg: EpisodeConfig, agent: str = "oracle", transport: str = "zenoh", out_dir: Path | None = None,
               assets: TownAssets | None = None, on_observation=None, on_agent_started=None,
               agent_options: dict | None = None) -> dict:
    """One episode; with zenoh the agent runs as a child process that this function starts and stops.

    `agent_options` are keyword arguments for the agent's constructor (JSON-serialisable).
    """
    if transport not in TRANSPORTS:
        raise RunError(f"unknown transport {transport!r}; use one of {', '.join(TRANSPORTS)}")
    if transport == "inproc":
        return run_episode(cfg, InProcTransport(make_agent(agent, **(agent_options or {}))), assets, out_dir,
                           on_observation, agent_name=agent, transport_name="inproc")
    make_agent(agent, **(agent_options or {}))  # fail fast on a bad agent, before starting processes
    sim = ZenohSimTransport(cfg.run_id)
    proc = start_agent_process(cfg.run_id, sim.endpoint, agent, agent_options)
    try:
        t0 = time.monotonic()
        while not sim.wait_agent_ready(0.2):
            if proc.poll() is not None:
                err = proc.stderr.read().decode(errors="replace")[-2000:] if proc.stderr else ""
                raise RunError(f"the agent process exited with code {proc.returncode} before it was ready:\n{err}")
            if time.monotonic() - t0 > AGENT_START_TIMEOUT_S:
                raise RunError(f"the agent process did not report ready within {AGENT_START_TIMEOUT_S:.0f} s")
        if on_agent_started is not None:
            on_agent_started(proc)
        result = run_episode(cfg, sim, assets, out_dir, on_observation, agent_name=agent, transport_name="zenoh")
        return result
    finally:
        sim.close()
        stop_process(proc)
