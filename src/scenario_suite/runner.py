"""Run one episode with the agent in-process or in its own process over zenoh."""
from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from pathlib import Path

from dataclasses import dataclass, replace

from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig, TownAssets
from cosim.result import EpisodeResult
from cosim.progress import ProgressTap
from cosim.transport import InProcTransport, ZenohSimTransport
from lego_protocol.access import Grant, TlsFiles, dump
from lego_protocol.client import declared
from lego_protocol.commands import CommandError, parse_steps, step_spec
from lego_protocol.messages import Status
from lego_protocol.tracks import resolve_track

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


@dataclass(frozen=True)
class AgentTraits:
    """What an agent declares: the observation track it reads and whether it reads the goal hint
    (False: a learned agent). The runner enforces both; a remote simulator learns them from the
    agent's "ready" status and nothing else."""

    name: str
    track: str = "privileged"
    reads_goal_hint: bool = False

    @classmethod
    def of(cls, agent) -> "AgentTraits":
        """Of an agent, a factory, or a name (`lego_drive.agents`: built-ins by name, else the
        factory's own `track` and `reads_goal_hint` attributes)."""
        if isinstance(agent, str):
            from lego_drive.agents import AGENTS, LEARNED_AGENTS, resolve_factory

            if agent in AGENTS:
                return cls(agent, "privileged", agent not in LEARNED_AGENTS)
            return cls._read(agent, resolve_factory(agent))
        return cls._read(getattr(agent, "name", type(agent).__name__), agent)

    @classmethod
    def _read(cls, name: str, agent) -> "AgentTraits":
        return cls(str(name), *declared(agent))

    @classmethod
    def declared(cls, status: Status) -> "AgentTraits":
        return cls(status.agent or "remote agent", status.track or "privileged", status.reads_goal_hint)


def scenario_steps(cfg: EpisodeConfig) -> list[str]:
    """The steps the scenario judges against: the config's own, else those of the command if each
    is a phrasing `lego_protocol.commands` knows; [] for free text only an understanding reads."""
    if cfg.steps:
        return list(cfg.steps)
    try:
        return [step_spec(c) for c in parse_steps(cfg.command)]
    except CommandError:
        return []


def with_traits(cfg: EpisodeConfig, traits: AgentTraits) -> EpisodeConfig:
    """The run's track resolved for the agent (`TrackError` if it needs a richer one than the run
    gives), and the goal hint only for an agent that reads it."""
    return replace(cfg, track=resolve_track(cfg.track, traits.track, traits.name),
                   goal_hint=cfg.goal_hint and traits.reads_goal_hint)


def prepare(cfg: EpisodeConfig, agent, understand=None) -> tuple[EpisodeConfig, str]:
    """The episode as `agent` (a name or an agent) gets it, and the reason if its command is refused
    ("" if not).

    The steps success is judged against come from the scenario, never from the agent
    (`scenario_steps`, `judged_against = "scenario"`). Only free text that nothing but the
    language understanding can read is judged against what it made of the words
    (`judged_against = "agent_understanding"`, which a suite refuses). An agent that reads no goal
    hint gets none; its command is understood here first, by the same code the agent runs, so a
    refused command ends before any simulation starts.
    """
    traits = AgentTraits.of(agent)
    cfg = with_traits(cfg, traits)
    steps = scenario_steps(cfg)
    judged = "scenario" if steps else "agent_understanding"
    if not traits.reads_goal_hint or not steps:
        if understand is None:
            from lego_drive.language import CommandUnderstanding

            understand = CommandUnderstanding()
        u = understand(cfg.command)
        if u.refused:
            return cfg, u.reason
        steps = steps or [step_spec(c) for c in u.steps]
    return replace(cfg, steps=tuple(steps), judged_against=judged), ""


def prepare_remote(cfg: EpisodeConfig) -> tuple[EpisodeConfig, str]:
    """The episode for an agent that joins from elsewhere: the simulator loads no agent and no
    language model, so it judges against the scenario's steps only, and free text needs `steps`."""
    steps = scenario_steps(cfg)
    if not steps:
        return cfg, (f"{cfg.command!r} is no phrasing the simulator reads, and a remote agent's understanding "
                     f"is not the truth it is judged against: give its steps (--steps, e.g. stop_bus_stop)")
    return replace(cfg, steps=tuple(steps), judged_against="scenario"), ""


def refused_result(cfg: EpisodeConfig, agent: str, transport: str, reason: str,
                   termination: str = "refused") -> dict:
    """The result of an episode that never drove: refused, or (termination "crash") one whose
    worker or agent died; `reason` says why."""
    r = EpisodeResult.of(cfg, agent, transport)
    r.termination, r.steps, r.steps_completed = termination, list(cfg.steps), 0
    r.refusal, r.error = (reason, "") if termination == "refused" else ("", reason)
    return r.to_dict()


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
               on_sim_ready=None, on_progress=None, episode_id: str = "", pictures: str = "all",
               recorder=None, video: bool = False) -> dict:
    """One episode; with zenoh the agent runs as a child process that this function starts and stops.

    `agent_options` are keyword arguments for the agent's constructor (JSON-serialisable). A
    refused command gives a result with termination "refused" (and result.json in `out_dir`).
    `on_sim_ready(sim)` is called once the simulator's zenoh session is open (the CLI prints how a
    monitor joins there); the session's config, secrets redacted, goes to `out_dir`/zenoh.json5.
    `on_progress(Progress)` gets the episode's progress at <= 2 Hz (a suite forwards it to its
    monitors); over zenoh without it, the simulator publishes it on `sim/progress` itself.
    `recorder` (a `record.McapRecorder`) gets every observation, plan and event: over zenoh it
    listens as a monitor does; in-process it sits between the loop and the agent. One with a
    `labels(sim_time_s, labels)` method also gets each observation's label image, drawn here.
    """
    if transport not in TRANSPORTS:
        raise RunError(f"unknown transport {transport!r}; use one of {', '.join(TRANSPORTS)}")
    cfg.validate()
    remote = transport == "zenoh" and zenoh.remote_agent
    if remote:  # the agent is built where it runs: this process imports nothing of lego_drive
        local = None
        cfg, refusal = prepare_remote(cfg)
    else:
        # built here for both transports: it drives an in-process episode; over zenoh it fails fast on
        # a bad agent before any process starts. Either way its language understanding reads the command.
        from lego_drive.agents import make_agent

        local = make_agent(agent, **(agent_options or {}))
        cfg, refusal = prepare(cfg, local, understand or getattr(local, "understand", None))
    if refusal:
        result = refused_result(cfg, agent, transport, refusal)
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            (Path(out_dir) / "result.json").write_text(json.dumps(result, indent=2, sort_keys=True))
        return result
    def hooks(emit):
        if emit is None:
            return on_observation, None
        tap = ProgressTap(cfg.run_id, episode_id or cfg.run_id, emit)

        def observed(obs):
            tap.observation(obs)
            if on_observation is not None:
                on_observation(obs)
        return observed, tap.step

    if transport == "inproc":
        seen, stepped = hooks(on_progress)
        t = InProcTransport(_Recorded(local, recorder) if recorder is not None else local)
        result = run_episode(cfg, t, assets, out_dir, seen, agent_name=agent, transport_name="inproc",
                             on_step=stepped, pictures=pictures, video=video,
                             on_labels=getattr(recorder, "labels", None)).to_dict()
        for ev in t.events if recorder is not None else ():
            recorder.event(ev)
        return result
    return _run_zenoh(cfg, agent, out_dir, assets, agent_options, zenoh, on_sim_ready, on_agent_started,
                      on_progress, hooks, pictures, recorder, video)


def _run_zenoh(cfg: EpisodeConfig, agent: str, out_dir, assets, agent_options, zenoh: ZenohOptions, on_sim_ready,
               on_agent_started, on_progress, hooks, pictures: str, recorder, video: bool) -> dict:
    """`run_single` over zenoh: the simulator's session, the agent's process (unless it is remote),
    the wait for its ready status, the episode, and the clean-up whatever happened."""
    remote = zenoh.remote_agent
    sim = ZenohSimTransport(cfg.run_id, zenoh.listen, secure=zenoh.secure, tls=zenoh.tls, insecure=zenoh.insecure)
    proc = listener = None
    try:
        if out_dir is not None:
            dump(sim.config, Path(out_dir) / "zenoh.json5")
        if on_sim_ready is not None:
            on_sim_ready(sim)
        if recorder is not None:
            from lego_protocol.client import MonitorClient

            if sim.secrets is None:
                raise RunError("recording over zenoh joins as a monitor: it needs the secure loop")
            listener = MonitorClient(sim.grant("monitor"), TlsFiles(ca=zenoh.tls.ca) if zenoh.tls else None,
                                    on_message=recorder.on_message)
        if not zenoh.remote_agent:
            proc = start_agent_process(cfg.run_id, sim.endpoint, agent, agent_options, sim.grant("agent"))
        _wait_for_agent(sim, proc, zenoh.agent_wait_s)
        if on_agent_started is not None and proc is not None:
            on_agent_started(proc)
        if remote:  # what the agent that joined declares is all this side knows of it
            traits = AgentTraits.declared(sim.agent_status)
            cfg, agent = with_traits(cfg, traits), traits.name
        seen, stepped = hooks(on_progress or sim.publish_progress)
        result = run_episode(cfg, sim, assets, out_dir, seen, agent_name=agent, transport_name="zenoh",
                             on_step=stepped, pictures=pictures, video=video,
                             on_labels=getattr(recorder, "labels", None)).to_dict()
    finally:
        if listener is not None:
            time.sleep(0.3)  # the last plan and events are on their way to it
        sim.close()
        if listener is not None:
            listener.close()
        if proc is not None:
            stop_process(proc)
    # plans checked on arrival after the last step was read (a forger answering the final frame) count too
    if sim.decoder.rejected_total != result["rejected_messages"]:
        result["rejected_messages"] = sim.decoder.rejected_total
        result["rejected_reasons"] = dict(sorted(sim.decoder.rejected.items()))
        if out_dir is not None:
            (Path(out_dir) / "result.json").write_text(json.dumps(result, indent=2, sort_keys=True))
    return result


def _wait_for_agent(sim: ZenohSimTransport, proc, wait_s: float) -> None:
    """Until the agent reports ready; RunError if its process dies first, or after `wait_s`."""
    t0 = time.monotonic()
    while not sim.wait_agent_ready(0.2):
        if proc is not None and proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace")[-2000:] if proc.stderr else ""
            raise RunError(f"the agent process exited with code {proc.returncode} before it was ready:\n{err}")
        if time.monotonic() - t0 > wait_s:
            who = "no agent joined" if proc is None else "the agent process did not report ready"
            raise RunError(f"{who} within {wait_s:.0f} s")


class _Recorded:
    """An in-process agent with a recorder listening: it sees every frame (so the recording has
    the camera) and every plan."""

    def __init__(self, agent, recorder):
        self.agent, self.recorder = agent, recorder
        self.wants_frames = True
        self.understand = getattr(agent, "understand", None)

    def __call__(self, obs):
        self.recorder.observation(obs)
        plan = self.agent(obs)
        self.recorder.plan(plan)
        return plan
