"""`lego-drive monitor`: watch a run or a suite live over zenoh, read-only."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    mo = sub.add_parser("monitor", help="watch a run or a suite live over zenoh, read-only")
    mo.add_argument("--run", metavar="ID", help="the run id or run folder name under --runs (default: the newest)")
    mo.add_argument("--runs", default="runs", help="where run folders are (default runs/)")
    mo.add_argument("--join", metavar="FILE", help="the monitor grant the run wrote (instead of --run)")
    mo.add_argument("--tls-ca", help="PEM CA to check the simulator's certificate against (default: the grant's)")
    mo.add_argument("--for-s", type=float, default=0.0, help="stop after this many seconds (default: when the run ends)")
    mo.add_argument("--json", action="store_true", help="one JSON line per message")
    mo.set_defaults(fn=run)


def run(args) -> int:
    from scenario_suite.monitor import find_grant, watch

    grant = Path(args.join) if args.join else find_grant(args.run, Path(args.runs))
    return watch(grant, args.tls_ca, args.for_s, args.json)
