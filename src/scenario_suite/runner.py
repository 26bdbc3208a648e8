"""Run one episode with the agent in-process or in its own process over zenoh."""
from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from pathlib import Path

from dataclasses import dataclass, replace

from cosim.commands import CommandError, parse_steps, step_spec
from cosim.episode import EpisodeConfig, TownAssets, run_episode
from cosim.access import Grant, TlsFiles, dump
from cosim.transport import InProcTransport, ZenohSimTransport
from lego_drive.agents import LEARNED_AGENTS, make_agent

TRANSPORTS = ("inproc", "zenoh")
AGENT_START_TIMEOUT_S = 30.0


class RunError(RuntimeError):
    pass


def new_run_id(prefix: str = "run") -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def agent_command(run_id: str, endpoint: str, agent: str, options: dict | None = None,
                  grant_on_stdin: bool = False) -> list[str]:
    cmd = [sys.executable, "-m", "scenario_suite.cli", "agent", "--run-id", run_id, "--connect", endpoint,
           "--agent", agent]
    cmd += ["--grant-stdin"] if grant_on_stdin else []
    return cmd + (["--options", json.dumps(options)] if options else [])


def start_agent_process(run_id: str, endpoint: str, agent: str, options: dict | None = None,
                        grant: Grant | None = None) -> subprocess.Popen:
    """The agent as a child process. Its grant (credentials, plan key) goes down its stdin, a pipe
    only this process holds: never the command line or the environment, which others can read."""
    proc = subprocess.Popen(agent_command(run_id, endpoint, agent, options, grant is not None),
                            stdin=subprocess.PIPE if grant else subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if grant is not None:
        try:
            proc.stdin.write(grant.to_json().encode() + b"\n")
            proc.stdin.close()
        except BrokenPipeError:
            pass  # it died at once: the caller reads why from stderr
    return proc


def stop_process(proc: subprocess.Popen, grace_s: float = 3.0) -> None:
    if proc.poll() is None:
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def prepare(cfg: EpisodeConfig, agent: str, understand=None) -> tuple[EpisodeConfig, str]:
    """The episode as `agent` gets it, and the reason if its command is refused ("" if not).

    A learned agent gets no goal hint. Its command is understood here first, by the same code
    the agent runs, so a refused command ends before any simulation starts. The steps success
    is judged against are the config's own; without them, those of the command if each is a
    phrasing `cosim.commands` knows, and otherwise what the language understanding made of it.
    """
    learned = agent in LEARNED_AGENTS
    if learned:
        cfg = replace(cfg, goal_hint=False)
    steps: list[str] = list(cfg.steps)
    if not steps and not learned:
        try:
            steps = [step_spec(c) for c in parse_steps(cfg.command)]
        except CommandError:
            steps = []
    if learned or not steps:
        if understand is None:
            from lego_drive.language import CommandUnderstanding

            understand = CommandUnderstanding()
        u = understand(cfg.command)
        if u.refused:
            return cfg, u.reason
        steps = steps or [step_spec(c) for c in u.steps]
    return replace(cfg, steps=tuple(steps)), ""


def refused_result(cfg: EpisodeConfig, agent: str, transport: str, reason: str) -> dict:
    return {"town": cfg.town if cfg.net is None else Path(cfg.net).name, "command": cfg.command,
            "traffic": cfg.traffic, "weather": cfg.weather, "seed": cfg.seed, "agent": agent, "transport": transport,
            "success": False, "success_2m": False, "final_goal_distance_m": None, "collisions": 0, "offroad": False,
            "termination": "refused", "refusal": reason, "sim_seconds": 0.0, "wall_seconds": 0.0, "error": "",
            "steps": list(cfg.steps), "steps_completed": 0}


@dataclass(frozen=True)
class ZenohOptions:
    """How the simulator's zenoh side is set up (`lego-drive run --listen ... --tls-* ...`)."""

    listen: str | None = None  # default: a free loopback port
    tls: TlsFiles | None = None
    insecure: bool = False  # allow a non-loopback listener without TLS
    remote_agent: bool = False  # start no agent process: one joins with the grant written to the run folder
    agent_wait_s: float = AGENT_START_TIMEOUT_S
    secure: bool = True  # False: the plain peer loop without authentication (benchmarks' baseline)


def run_single(cfg: EpisodeConfig, agent: str = "oracle", transport: str = "zenoh", out_dir: Path | None = None,
               assets: TownAssets | None = None, on_observation=None, on_agent_started=None,
               agent_options: dict | None = None, understand=None, zenoh: ZenohOptions = ZenohOptions(),
               on_sim_ready=None) -> dict:
    """One episode; with zenoh the agent runs as a child process that this function starts and stops.

    `agent_options` are keyword arguments for the agent's constructor (JSON-serialisable). A
    refused command gives a result with termination "refused" (and result.json in `out_dir`).
    `on_sim_ready(sim)` is called once the simulator's zenoh session is open (the CLI prints how a
    monitor joins there); the session's config, secrets redacted, goes to `out_dir`/zenoh.json5.
    """
    if transport not in TRANSPORTS:
        raise RunError(f"unknown transport {transport!r}; use one of {', '.join(TRANSPORTS)}")
    # built here for both transports: it drives an in-process episode; over zenoh it fails fast on a
    # bad agent before any process starts. Either way its language understanding reads the command.
    local = make_agent(agent, **(agent_options or {}))
    cfg, refusal = prepare(cfg, agent, understand or getattr(local, "understand", None))
    if refusal:
        result = refused_result(cfg, agent, transport, refusal)
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            (Path(out_dir) / "result.json").write_text(json.dumps(result, indent=2, sort_keys=True))
        return result
    if transport == "inproc":
        return run_episode(cfg, InProcTransport(local), assets, out_dir, on_observation, agent_name=agent,
                           transport_name="inproc")
    sim = ZenohSimTransport(cfg.run_id, zenoh.listen, secure=zenoh.secure, tls=zenoh.tls, insecure=zenoh.insecure)
    proc = None
    try:
        if out_dir is not None:
            dump(sim.config, Path(out_dir) / "zenoh.json5")
        if on_sim_ready is not None:
            on_sim_ready(sim)
        if not zenoh.remote_agent:
            proc = start_agent_process(cfg.run_id, sim.endpoint, agent, agent_options, sim.grant("agent"))
        t0 = time.monotonic()
        while not sim.wait_agent_ready(0.2):
            if proc is not None and proc.poll() is not None:
                err = proc.stderr.read().decode(errors="replace")[-2000:] if proc.stderr else ""
                raise RunError(f"the agent process exited with code {proc.returncode} before it was ready:\n{err}")
            if time.monotonic() - t0 > zenoh.agent_wait_s:
                who = "no agent joined" if proc is None else "the agent process did not report ready"
                raise RunError(f"{who} within {zenoh.agent_wait_s:.0f} s")
        if on_agent_started is not None and proc is not None:
            on_agent_started(proc)
        result = run_episode(cfg, sim, assets, out_dir, on_observation, agent_name=agent, transport_name="zenoh")
    finally:
        sim.close()
        if proc is not None:
            stop_process(proc)
    # plans checked on arrival after the last step was read (a forger answering the final frame) count too
    if sim.decoder.rejected_total != result["rejected_messages"]:
        result["rejected_messages"] = sim.decoder.rejected_total
        result["rejected_reasons"] = dict(sorted(sim.decoder.rejected.items()))
        if out_dir is not None:
            (Path(out_dir) / "result.json").write_text(json.dumps(result, indent=2, sort_keys=True))
    return result
