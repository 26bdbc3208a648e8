"""`lego-drive suite run|list|compare|baseline|report`: batches of episodes from a TOML file."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from scenario_suite.cli.common import agent_options


def register(sub) -> None:
    from lego_protocol.tracks import TRACKS

    su = sub.add_parser("suite", help="run a suite of episodes from a TOML file")
    su.add_argument("action", choices=["run", "list", "compare", "baseline", "report"],
                    help="run FILE|NAME; list (the shipped library); compare RUN BASELINE; baseline RUN --name N; "
                         "report RUN")
    su.add_argument("file", nargs="*", help="run: a suite file or a library name; compare: RUN BASELINE; "
                                            "baseline/report: RUN")
    su.add_argument("--out", help="run: output folder (default runs/<suite name>); report: the report's folder")
    su.add_argument("--workers", type=int, default=1, help="parallel episode processes")
    su.add_argument("--resume", action="store_true", help="finish the run in --out (only the missing episodes)")
    su.add_argument("--force", action="store_true", help="with --resume: even if the suite file or the code changed")
    su.add_argument("--executor", default="pool", choices=["pool", "ray"], help="where episodes run")
    su.add_argument("--address", help="ray: the cluster's address (default: a local cluster of --workers CPUs)")
    su.add_argument("--no-monitor", action="store_true", help="serve no live progress over zenoh")
    su.add_argument("--name", help="baseline: its name")
    su.add_argument("--baselines", default="runs/baselines", help="where baselines are stored")
    su.add_argument("--json", action="store_true", help="compare: also print the comparison as JSON")
    su.add_argument("--seeds", help="comma-separated seeds instead of the suite file's, e.g. 0,1,2")
    su.add_argument("--agent", help="run the suite with this agent instead of the file's (a name or "
                    "package.module:factory)")
    su.add_argument("--agent-option", action="append", metavar="KEY=VALUE",
                    help="a keyword argument for the agent's factory (repeatable), over the file's [agent_options]")
    su.add_argument("--track", default="", choices=["", *TRACKS],
                    help="the observation track instead of the file's (default: the agent's own)")
    su.add_argument("--quiet", action="store_true")
    su.set_defaults(fn=run)


def run(args) -> int:
    return {"list": _list, "compare": _compare, "baseline": _baseline, "report": _report, "run": _run}[args.action](args)


def _list(args) -> int:
    from scenario_suite.suite import library_suites, load_suite

    for name, path in library_suites().items():
        s = load_suite(path)
        print(f"{name:<12} {len(s.episodes()):>5} episodes  {s.description}")
    return 0


def _compare(args) -> int:
    from scenario_suite.regression import compare_runs, format_table

    if len(args.file) != 2:
        raise ValueError("suite compare needs two arguments: RUN BASELINE")
    rep = compare_runs(args.file[0], args.file[1], baselines_dir=Path(args.baselines))
    print(format_table(rep))
    if args.json:
        print(json.dumps(rep))
    return 1 if rep["regressions"] else 0


def _baseline(args) -> int:
    from scenario_suite.regression import store_baseline

    if len(args.file) != 1 or not args.name:
        raise ValueError("suite baseline needs RUN and --name NAME")
    print(f"baseline {args.name}: {store_baseline(args.file[0], args.name, Path(args.baselines))}")
    return 0


def _report(args) -> int:
    from scenario_suite.report import write_report

    if len(args.file) != 1:
        raise ValueError("suite report needs the run folder")
    print(f"wrote {write_report(Path(args.file[0]), Path(args.out) if args.out else None)}")
    return 0


def _run(args) -> int:
    from scenario_suite.batch import run_suite
    from scenario_suite.suite import finish_run, load_suite, with_overrides

    if len(args.file) != 1:
        raise ValueError("suite run takes one suite file (or a library name: smoke, regression, full)")
    if args.workers < 1:
        raise ValueError(f"--workers {args.workers}: expected 1 or more")
    suite = with_overrides(load_suite(args.file[0]), args.file[0], args.seeds or "", args.agent or "",
                           agent_options(args) if args.agent_option else None, args.track)
    out = Path(args.out or f"runs/{suite.name}")
    results = run_suite(suite, out, workers=args.workers, progress=not args.quiet, resume=args.resume,
                        force=args.force, executor=args.executor, address=args.address,
                        monitor=not args.no_monitor)
    summary, tables, fails = finish_run(suite, out, results)
    print(json.dumps(summary))
    print(tables)
    for f in fails:
        print(f"threshold failed: {f}", file=sys.stderr)
    return 1 if fails else 0
