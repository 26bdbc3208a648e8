"""`lego-drive record`: join a live run as a monitor and record it as MCAP until it ends."""
from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    rc = sub.add_parser("record", help="record a live run as MCAP (Foxglove) by joining it as a monitor")
    rc.add_argument("--run", metavar="ID", help="the run id or run folder name under --runs (default: the newest)")
    rc.add_argument("--runs", default="runs")
    rc.add_argument("--join", metavar="FILE", help="the monitor grant the run wrote (instead of --run)")
    rc.add_argument("--out", required=True, metavar="FILE.mcap")
    rc.add_argument("--tls-ca")
    rc.add_argument("--for-s", type=float, default=0.0, help="stop after this many seconds (default: when the run ends)")
    rc.set_defaults(fn=run)


def run(args) -> int:
    from scenario_suite.monitor import find_grant
    from scenario_suite.record import record_live

    grant = Path(args.join) if args.join else find_grant(args.run, Path(args.runs))
    counts = record_live(grant, args.out, args.tls_ca, args.for_s)
    print(json.dumps({"file": args.out, "messages": counts}))
    return 0
