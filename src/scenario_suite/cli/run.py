"""`lego-drive run`: one closed-loop episode, the agent in-process or as its own process over zenoh."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from scenario_suite.cli.common import agent_options, scene_args, tls_files

# what `run` prints of the result, in this order
SHOWN = ("success", "success_2m", "final_goal_distance_m", "collisions", "offroad", "termination",
         "steps_completed", "sim_seconds", "wall_seconds")


def register(sub) -> None:
    from lego_protocol.tracks import TRACKS

    e = sub.add_parser("run", help="run one closed-loop episode")
    scene_args(e)
    e.add_argument("--agent", default="oracle", help="oracle, planner (both read the goal hint), lego-drive "
                   "(the learned agent: no goal hint), or your own: package.module:factory (README, Your own agent)")
    e.add_argument("--agent-option", action="append", metavar="KEY=VALUE",
                   help="a keyword argument for the agent's factory (repeatable; VALUE as JSON where it parses)")
    e.add_argument("--checkpoint", help="lego-drive: the model checkpoint (default: the shipped E2E model)")
    e.add_argument("--steps", help="the steps success is judged against, e.g. 'turn_right;stop_at:cafe' "
                   "(default: the command's own)")
    e.add_argument("--transport", default="zenoh", choices=["zenoh", "inproc"])
    e.add_argument("--track", default="", choices=["", *TRACKS],
                   help="what the agent may read (docs/benchmark.md, tracks; default: the track the agent declares); "
                   "an agent that needs more is refused")
    e.add_argument("--out", help="output folder (result.json and pictures)")
    e.add_argument("--run-id")
    e.add_argument("--record", metavar="FILE.mcap", help="record the episode as MCAP for Foxglove (docs/recording.md)")
    e.add_argument("--video", action="store_true", help="write episode.mp4 (camera beside a top-down view) to --out")
    e.add_argument("--max-sim-s", type=float, default=60.0)
    e.add_argument("--agent-timeout-s", type=float, default=5.0)
    z = e.add_argument_group("zenoh (see README, Security)")
    z.add_argument("--listen", help="the simulator's endpoint (default: a free loopback port); "
                   "off loopback it must be tls/HOST:PORT")
    z.add_argument("--tls-cert", help="PEM certificate the simulator presents on a tls/ endpoint")
    z.add_argument("--tls-key", help="its PEM private key")
    z.add_argument("--tls-ca", help="PEM CA the agent checks the simulator against (and, with --mtls, the "
                   "simulator checks clients against)")
    z.add_argument("--mtls", action="store_true", help="mutual TLS: clients must present certificates too")
    z.add_argument("--insecure", action="store_true", help="allow a non-loopback listener without TLS")
    z.add_argument("--remote-agent", action="store_true", help="start no agent: write the agent's grant to the "
                   "run folder and wait for one to join (`lego-drive agent --join FILE`)")
    z.add_argument("--agent-wait-s", type=float, default=30.0, help="how long to wait for the agent to join")
    e.set_defaults(fn=run)


def episode_config(args):
    from cosim.episode import EpisodeConfig

    steps = tuple(x.strip() for x in (getattr(args, "steps", None) or "").split(";") if x.strip())
    return EpisodeConfig(town=args.town, net=args.net, additional=tuple(args.additional), command=args.command,
                         steps=steps, track=getattr(args, "track", ""),
                         traffic=args.traffic, weather=args.weather, seed=args.seed, width_px=args.width,
                         height_px=args.height, max_sim_s=args.max_sim_s, agent_timeout_s=args.agent_timeout_s,
                         run_id=args.run_id or "run")


def zenoh_options(args):
    from cosim.access import check_listen
    from scenario_suite.runner import ZenohOptions

    tls = tls_files(args, "sim")
    if args.mtls and not args.remote_agent:
        raise ValueError("--mtls needs --remote-agent: the agent presents its own certificate "
                         "(lego-drive agent --join FILE --tls-cert AGENT.pem --tls-key AGENT.key)")
    if args.listen:  # before any agent or simulator is built
        check_listen(args.listen, args.insecure or tls is not None)
    return ZenohOptions(listen=args.listen, tls=tls, insecure=args.insecure,
                        remote_agent=args.remote_agent, agent_wait_s=args.agent_wait_s)


def announce(sim, out: Path | None, remote_agent: bool) -> None:
    """How others join this run: a monitor always; the agent too when it runs elsewhere."""
    if sim.secrets is None:
        return
    mon = sim.write_grant("monitor", out / "monitor.grant.json" if out else None)
    print(f"monitor this run (read-only): lego-drive monitor --join {mon}", flush=True)
    if remote_agent:
        ag = sim.write_grant("agent", out / "agent.grant.json" if out else None)
        print(f"waiting for the agent: copy {ag} to its machine over a private channel (it holds the run's "
              f"credentials and plan key), then run: lego-drive agent --join agent.grant.json --agent NAME", flush=True)


def _recorder(args, options: dict):
    if not args.record:
        return None
    from scenario_suite.record import McapRecorder

    if not args.remote_agent:  # a remote simulator imports nothing of lego_drive
        from lego_drive.agents import AGENTS, LEARNED_AGENTS

        if args.agent in AGENTS and args.agent not in LEARNED_AGENTS:  # they skip frames unless asked
            options["wants_frames"] = True
    return McapRecorder(args.record)


def run(args) -> int:
    from scenario_suite.runner import new_run_id, run_single

    if not args.run_id:
        args.run_id = new_run_id()
    cfg = episode_config(args).validate()
    out = Path(args.out) if args.out else None
    if args.video and out is None:
        raise ValueError("--video writes episode.mp4 into the run folder: give --out DIR")
    options = agent_options(args)
    recorder = _recorder(args, options)
    # a bad checkpoint or text encoder ends run_single while it builds the agent, before any simulation
    try:
        result = run_single(cfg, args.agent, args.transport, out, agent_options=options,
                            zenoh=zenoh_options(args), on_sim_ready=lambda sim: announce(sim, out, args.remote_agent),
                            recorder=recorder, video=args.video)
    finally:
        if recorder is not None:
            counts = recorder.close()
            print(f"recorded {sum(counts.values())} messages to {args.record} (lego-drive replay {args.record})")
    return report(result, out, args.video)


def report(result: dict, out: Path | None, video: bool) -> int:
    """Print what the episode did; the exit status (2: refused, broken, or never drove)."""
    if result["termination"] == "refused":
        print(f"refused: {result['refusal']}", file=sys.stderr)
        return 2
    if result.get("steps") and (len(result["steps"]) > 1 or not result.get("goal_hint")):
        print(f"steps: {'; '.join(result['steps'])}")
    print(json.dumps({k: result.get(k) for k in SHOWN}))
    if result.get("error"):
        print(f"error: {result['error']}", file=sys.stderr)
    if out:
        print(f"artefacts in {out}/ (result.json, config.json, camera_strip.png, topdown.png"
              f"{', episode.mp4' if video else ''})")
    never_drove = result["termination"] == "step_ungroundable" and not result.get("sim_seconds")
    return 2 if result["termination"] == "error" or never_drove else 0
