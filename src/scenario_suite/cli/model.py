"""`lego-drive model make`: the shipped model's whole recipe from today's code, with its model card."""
from __future__ import annotations

import json


def register(sub) -> None:
    m = sub.add_parser("model", help="make the shipped model from today's code (dataset, training, evaluation, card)")
    m.add_argument("action", choices=["make", "curve"],
                   help="make: the recipe's model and card; curve: its held-out success against how many "
                        "generated towns it trains on")
    m.add_argument("--recipe", default="shipped", help="shipped (about an hour on 2 cores) or tiny (a toy run)")
    m.add_argument("--out", help="output folder (default runs/model/<recipe> or runs/curve/<recipe>)")
    m.add_argument("--points", default="0,20,50,200", help="curve: generated towns beside the six, per point")
    m.add_argument("--suites", default="test,generated_test", help="curve: the held-out suites it is measured on")
    m.add_argument("--workers", type=int, default=2, help="curve: closed-loop episode processes")
    m.add_argument("--quiet", action="store_true")
    m.set_defaults(fn=run)


def run(args) -> int:
    if args.action == "curve":
        return _curve(args)
    from scenario_suite.model_recipe import make_model, recipe

    rc = recipe(args.recipe)
    out = args.out or f"runs/model/{rc.name}"
    card = make_model(out, rc, progress=not args.quiet)
    print(json.dumps({"dataset_hash": card["dataset_hash"], "sr_3m": card["offline"].get("sr_3m"),
                      "dev_success_rate": card["dev"]["success_rate"], "total_s": card["timings"]["total_s"]}))
    print(f"wrote {out}/ (model_card.json, MODEL_CARD.md, e2e/checkpoint.pt); ship it with "
          f"cp {out}/e2e/checkpoint.pt src/lego_drive/models/lego_drive_e2e.pt")
    return 0


def _curve(args) -> int:
    from scenario_suite.curve import CurveError, CurveRequest, check, run_curve

    try:
        points = tuple(int(p) for p in args.points.split(",") if p.strip())
    except ValueError:
        raise CurveError(f"--points takes counts of generated towns, e.g. 0,20,50, not {args.points!r}") from None
    req = CurveRequest(points=points, recipe=args.recipe, workers=args.workers,
                       suites=tuple(s.strip() for s in args.suites.split(",") if s.strip()))
    check(req)  # before any folder is made
    out = args.out or f"runs/curve/{args.recipe}"
    curve = run_curve(out, req, progress=not args.quiet)
    print(json.dumps({str(p["generated_towns"]): {k: v["success_rate"] for k, v in p["suites"].items()}
                      for p in curve["points"]}))
    print(f"wrote {out}/curve.json, curve.md, curve.png")
    return 0
