"""`lego-drive agent`: serve an agent over zenoh, started by `run` or joining a run with its grant."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from scenario_suite.cli.common import agent_options, tls_files


def register(sub) -> None:
    a = sub.add_parser("agent", help="serve an agent over zenoh (started by `run`)")
    a.add_argument("--run-id", help="the run to serve (with --join: read from the grant)")
    a.add_argument("--connect", help="zenoh endpoint of the simulator, e.g. tcp/127.0.0.1:7447 "
                   "(with --join: read from the grant)")
    a.add_argument("--join", metavar="FILE", help="the agent grant a `run --remote-agent` wrote (credentials and "
                   "plan key; copy it over a private channel)")
    a.add_argument("--grant-stdin", action="store_true", help="read the grant from stdin (how `run` hands it over)")
    a.add_argument("--tls-ca", help="PEM CA to check the simulator's certificate against (default: the grant's)")
    a.add_argument("--tls-cert", help="mutual TLS: this agent's PEM certificate")
    a.add_argument("--tls-key", help="mutual TLS: its PEM private key")
    a.add_argument("--agent", default="oracle")
    a.add_argument("--idle-timeout-s", type=float, default=60.0)
    a.add_argument("--options", help='agent constructor options as JSON, e.g. \'{"wants_frames": true}\'')
    a.add_argument("--agent-option", action="append", metavar="KEY=VALUE", help="as for `run` (repeatable)")
    a.set_defaults(fn=run)


def run(args) -> int:
    from lego_drive.agents import make_agent
    from lego_protocol.access import Grant
    from lego_protocol.client import AgentClient

    try:
        options = json.loads(args.options) if args.options else {}
    except json.JSONDecodeError as e:
        raise ValueError(f"--options is not JSON: {e}") from None
    options.update(agent_options(args))
    grant = None
    if args.grant_stdin:
        grant = Grant.from_json(sys.stdin.readline())
    elif args.join:
        grant = Grant.from_json(Path(args.join).read_text())
    run_id = args.run_id or (grant.run_id if grant else None)
    connect = args.connect or (grant.endpoint if grant else None)
    if not run_id or not connect:
        raise ValueError("agent: give --join FILE (or --run-id and --connect)")
    tls = tls_files(args, "client")
    agent = make_agent(args.agent, **options)
    if "torch" in sys.modules:  # learned agents share the cores with the simulator
        sys.modules["torch"].set_num_threads(1)
    t = AgentClient(run_id, connect, grant, tls)
    try:
        t.serve(agent, idle_timeout_s=args.idle_timeout_s)
    finally:
        t.close()
    return 0
