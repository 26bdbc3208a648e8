"""`lego-drive render`: one camera frame of a town, its label image and the goal mask."""
from __future__ import annotations

from pathlib import Path

from scenario_suite.cli.common import assets, scene_args


def register(sub) -> None:
    r = sub.add_parser("render", help="write one camera frame, its label image and goal mask")
    scene_args(r)
    r.add_argument("--out", default="frame.png")
    r.set_defaults(fn=run)


def run(args) -> int:
    import cv2

    from cosim.labels import colourise
    from cosim.preview import preview

    pv = preview(assets(args), args.command, args.traffic, args.weather, args.seed, args.width, args.height)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), pv.frame.image)
    stem = out.with_suffix("")
    cv2.imwrite(f"{stem}_labels.png", pv.frame.labels)
    cv2.imwrite(f"{stem}_labels_colour.png", colourise(pv.frame.labels)[:, :, ::-1])
    cv2.imwrite(f"{stem}_goal_mask.png", pv.goal_mask)
    print(f"wrote {out}, {stem}_labels.png (ids: cosim.labels), {stem}_labels_colour.png, {stem}_goal_mask.png")
    return 0
