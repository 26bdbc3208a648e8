"""What several commands share: the town arguments, agent options, TLS files."""
from __future__ import annotations

import argparse
import json


def town_args(p: argparse.ArgumentParser, default: str | None = "grid") -> None:
    p.add_argument("--town", default=default, help="built-in town name (see `towns list`)")
    p.add_argument("--net", help="your own SUMO net (.net.xml or .net.xml.gz) instead of a town")
    p.add_argument("--additional", action="append", default=[], help="additional file(s) with bus stops, "
                   "parking areas and POIs for --net (repeatable)")


def assets(args):
    from cosim.episode import TownAssets

    return TownAssets.load(None if args.net else args.town, args.net, args.additional)


def scene_args(p: argparse.ArgumentParser) -> None:
    """A town and what an episode in it looks like (`render`, `run`)."""
    from cosim.looks import LOOK_NAMES
    from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM

    town_args(p)
    p.add_argument("--command", default="Keep the lane")
    p.add_argument("--traffic", default="light", choices=list(DENSITIES_VEH_PER_LANE_KM))
    p.add_argument("--weather", default="day", choices=list(LOOK_NAMES))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)


def agent_options(args) -> dict:
    """`--checkpoint` and every `--agent-option KEY=VALUE` (VALUE read as JSON where it is JSON:
    numbers, true/false, lists; otherwise the text), the keyword arguments of the agent's factory."""
    out = {"checkpoint": args.checkpoint} if getattr(args, "checkpoint", None) else {}
    for item in getattr(args, "agent_option", None) or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip().isidentifier():
            raise ValueError(f"--agent-option {item!r}: expected KEY=VALUE with KEY a Python name")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def tls_files(args, side: str):
    from lego_protocol.access import TlsFiles

    cert, key, ca = getattr(args, "tls_cert", None), getattr(args, "tls_key", None), getattr(args, "tls_ca", None)
    if not (cert or key or ca):
        return None
    tls = TlsFiles(cert or "", key or "", ca or "", bool(getattr(args, "mtls", False)))
    tls.check(side)
    return tls


def names(text: str | None, default: tuple) -> tuple:
    return tuple(x.strip() for x in text.split(",") if x.strip()) if text else default
