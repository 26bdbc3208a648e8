"""`lego-drive gallery`: one frame of each town in each look, in one picture."""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    g = sub.add_parser("gallery", help="one frame of each town in each look")
    g.add_argument("--out", default="docs/gallery.png")
    g.add_argument("--seed", type=int, default=0)
    g.set_defaults(fn=run)


def run(args) -> int:
    from scenario_suite.gallery import make_gallery

    make_gallery(Path(args.out), seed=args.seed)
    print(f"wrote {args.out}")
    return 0
