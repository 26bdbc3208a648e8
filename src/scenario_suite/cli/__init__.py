"""`lego-drive`: a thin command-line shell over the packages' functions.

One module per command, each with `register(subparsers)` (its arguments) and `run(args)` (the
exit status); what a command does lives in the library, where tests call it directly.
"""
from __future__ import annotations

import argparse
import sys

from scenario_suite.kernels import pin_kernels

pin_kernels()  # before the commands below import numpy and torch: AVX2's kernels on any x86-64

from scenario_suite.cli import (agent, command, dataset, eval, gallery, model, monitor, planner, record,  # noqa: E402
                                render, replay, run, suite, towns, train)

# in the order `lego-drive --help` lists them
COMMANDS = (towns, render, run, agent, monitor, record, replay, suite, planner, dataset, train, eval, model, command,
            gallery)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="lego-drive", description="LeGo-Drive on SUMO: language-guided driving testbed")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for module in COMMANDS:
        module.register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    from lego_protocol.commands import CommandError
    from scenario_suite.suite import SuiteError
    from sumo_scenarios.towns import TownError

    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except (TownError, CommandError, SuiteError, ValueError, FileNotFoundError) as e:
        print(f"lego-drive: error: {e}", file=sys.stderr)
        return 2
