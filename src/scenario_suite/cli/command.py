"""`lego-drive command`: what the learned agent understands of a command, no simulator needed."""
from __future__ import annotations

import json


def register(sub) -> None:
    c = sub.add_parser("command", help="what the learned agent understands of a command (no simulator)")
    c.add_argument("text", nargs="?", help="the command, in quotes")
    c.add_argument("--json", action="store_true", help='print {"steps": [...], "refused", "reason"}')
    c.add_argument("--heldout", nargs="?", const="", metavar="FILE",
                   help="score the held-out phrasings (the shipped set, or FILE) instead")
    c.set_defaults(fn=run)


def run(args) -> int:
    from lego_drive.language import CommandUnderstanding
    from lego_drive.language.heldout import HELDOUT, load_cases, score

    if args.heldout is None and args.text is None:
        raise ValueError("give a command text, or --heldout [FILE] to score the held-out phrasings")
    understand = CommandUnderstanding()
    if args.heldout is not None:
        res = score(understand, load_cases(args.heldout or HELDOUT))
        if args.json:
            print(json.dumps(res, indent=2))
        else:
            print(f"{res['n']} phrasings: exact steps {res['exact_steps']:.1%} of {res['n_commands']} commands "
                  f"(composite {res['composite_exact']:.1%} of {res['n_composite']}), refused "
                  f"{res['refused']:.1%} of {res['n_refusals']} refusals, {res['false_refusals']} false refusals")
            for m in res["misses"]:
                print(f"  miss: {m['text']!r}: want {m['want']}, got {m['got']}")
        return 0
    u = understand(args.text)
    if args.json:
        print(json.dumps(u.to_json()))
    elif u.refused:
        print(f"refused: {u.reason}")
    else:
        for i, s in enumerate(u.steps, 1):
            print(f"{i}. {s.kind}" + (f" target={s.target}" if s.target else "")
                  + (f" side={s.side}" if s.side else ""))
    return 2 if u.refused else 0
