"""`lego-drive replay`: what an MCAP recording holds: channels, counts, time span, events."""
from __future__ import annotations

import json


def register(sub) -> None:
    rp = sub.add_parser("replay", help="what an MCAP recording holds: channels, counts, time span, events")
    rp.add_argument("file")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(fn=run)


def run(args) -> int:
    from scenario_suite.record import summarise_mcap

    s = summarise_mcap(args.file)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['file']}: {s['messages']} messages, t = {s['start_s']:.1f} .. {s['end_s']:.1f} s")
    for topic, c in s["channels"].items():
        print(f"  {topic:<12} {c['schema']:<26} {c['messages']:>6}")
    if s["events"]:
        print("  events: " + ", ".join(f"{k} {v}" for k, v in sorted(s["events"].items())))
    return 0
