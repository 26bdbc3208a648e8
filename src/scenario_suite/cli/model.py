"""`lego-drive model make|ship|card|curve|seeds`: the shipped model's whole recipe from today's code with its model
card, the generalisation curve, and the methods compared over seeds."""
from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    m = sub.add_parser("model", help="make the shipped model from today's code (dataset, training, evaluation, card)")
    m.add_argument("action", choices=["make", "ship", "card", "curve", "seeds"],
                   help="make: the recipe's model and card; ship: copy a made model and its card into the "
                        "package (lego_drive/models/); card: judge a made model's card again against the "
                        "shipped one (and --spread); curve: its held-out success against how many "
                        "generated towns it trains on; seeds: cascade, Decoupled and E2E each from several "
                        "seeds, offline, mean ± spread")
    m.add_argument("--recipe", default="shipped", help="shipped (about an hour on 2 cores), presence (shipped with the presence head), "
                   "frames2x (shipped with twice the training frames) or tiny (a toy run)")
    m.add_argument("--out", help="output folder (default runs/model/<recipe>, runs/curve/<recipe> or "
                                 "runs/seeds/<recipe>)")
    m.add_argument("--points", default="0,20,50,200", help="curve: generated towns beside the six, per point")
    m.add_argument("--suites", default="test,generated_test", help="curve: the held-out suites it is measured on")
    m.add_argument("--workers", type=int, default=2, help="curve: closed-loop episode processes")
    m.add_argument("--seeds", default="0,1,2", help="seeds: the training seeds of every method")
    m.add_argument("--methods", default="cascade,decoupled,e2e", help="seeds: the methods compared")
    m.add_argument("--data", help="seeds: train on this dataset instead of making the recipe's")
    m.add_argument("--spread", help="make, card: a `model seeds` result (seeds.json) of the recipe: the card says "
                                    "whether its distance from the shipped card is within the seeds' range")
    m.add_argument("--shipped-run", action="append", default=[], metavar="SPLIT=DIR",
                   help="make, card: the shipped checkpoint's dev or test suite run under the same code "
                        "(repeatable): the card pairs its loop with it episode by episode")
    m.add_argument("--quiet", action="store_true")
    m.set_defaults(fn=run)


def run(args) -> int:
    if args.action == "curve":
        return _curve(args)
    if args.action == "seeds":
        return _seeds(args)
    from scenario_suite.model_recipe import (RecipeError, judge_card, loop_code_hash, make_model, read_shipped_runs,
                                             read_spread, recipe, ship_model)

    rc = recipe(args.recipe)
    out = args.out or f"runs/model/{rc.name}"
    spread = read_spread(args.spread, rc.name) if args.spread else None  # before anything runs
    shipped_runs = None
    if args.shipped_run:
        if args.action not in ("make", "card"):
            raise RecipeError("--shipped-run pairs the loops of `model make` or `model card`")
        runs = dict(_split_dir(text) for text in args.shipped_run)
        if args.action == "card":
            codes = {s: loop_code_hash(Path(out), s) for s in runs}
        else:
            from scenario_suite.batch import code_hash
            codes = {s: code_hash() for s in runs}
        shipped_runs = read_shipped_runs(runs, codes)
    if args.action == "card":
        card = judge_card(out, spread, shipped_runs)
        s = (card.get("against_shipped") or {}).get("seed_spread")
        print("no shipped card of this recipe to judge it by" if card["against_shipped"] is None else
              f"{s['within']} of {len(s['figures'])} offline figures within the seed spread" if s else
              "judged against the shipped card (no --spread)")
        for split, x in ((card.get("against_shipped") or {}).get("paired") or {}).items():
            print(f"{split}: {x['this']['success']}/{x['episodes']} against the shipped checkpoint's "
                  f"{x['shipped']['success']} under the same code ({len(x['won'])} won, {len(x['lost'])} lost, "
                  f"sign test p = {x['sign_test_p']})")
        print(f"wrote {out}/model_card.json, MODEL_CARD.md")
        return 0
    if args.action == "ship":
        card = ship_model(out)
        print(f"shipped {out} as lego_drive/models/{card['checkpoint']} "
              f"(sha256 {card['checkpoint_sha256'][:12]}...) with its card: dev {card['dev']['success_rate']:.3f}, "
              f"test {card['test']['success_rate']:.3f}")
        return 0
    card = make_model(out, rc, progress=not args.quiet, spread=spread, shipped_runs=shipped_runs)
    print(json.dumps({"dataset_hash": card["dataset_hash"], "sr_3m": card["offline"].get("sr_3m"),
                      "dev_success_rate": card["dev"]["success_rate"],
                      "test_success_rate": card["test"]["success_rate"], "total_s": card["timings"]["total_s"]}))
    print(f"wrote {out}/ (model_card.json, MODEL_CARD.md, e2e/checkpoint.pt); ship it with "
          f"lego-drive model ship --out {out}")
    return 0


def _curve(args) -> int:
    from scenario_suite.curve import CurveError, CurveRequest, check, run_curve

    points = _ints(args.points, CurveError("--points takes counts of generated towns, e.g. 0,20,50, "
                                           f"not {args.points!r}"))
    req = CurveRequest(points=points, recipe=args.recipe, workers=args.workers, suites=_names(args.suites))
    check(req)  # before any folder is made
    out = args.out or f"runs/curve/{args.recipe}"
    curve = run_curve(out, req, progress=not args.quiet)
    print(json.dumps({str(p["generated_towns"]): {k: v["success_rate"] for k, v in p["suites"].items()}
                      for p in curve["points"]}))
    print(f"wrote {out}/curve.json, curve.md, curve.png")
    return 0


def _seeds(args) -> int:
    from scenario_suite.method_seeds import SeedsError, SeedsRequest, check, run_seeds

    seeds = _ints(args.seeds, SeedsError(f"--seeds takes training seeds, e.g. 0,1,2, not {args.seeds!r}"))
    req = SeedsRequest(seeds=seeds, recipe=args.recipe, data=args.data, methods=_names(args.methods))
    check(req)  # before any folder is made
    out = args.out or f"runs/seeds/{args.recipe}"
    result = run_seeds(out, req, progress=not args.quiet)
    overall = {m: t["all"] for m, t in result["stats"].items()}
    print(json.dumps({m: {k: f"{a[k]['mean']:.3f} ± {a[k]['sd']:.3f}" for k in ("sr_3m", "min_fde_m", "mask_iou")}
                      for m, a in overall.items()}))
    print(f"wrote {out}/seeds.json, seeds.md, seeds.png")
    return 0


def _ints(text: str, error: ValueError) -> tuple[int, ...]:
    """A comma-separated list of integers, or `error` raised."""
    try:
        return tuple(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise error from None


def _split_dir(text: str) -> tuple[str, str]:
    """'dev=runs/x' as ('dev', 'runs/x'); RecipeError for anything else."""
    from scenario_suite.model_recipe import RecipeError

    split, eq, folder = text.partition("=")
    if not eq or not split.strip() or not folder.strip():
        raise RecipeError(f"--shipped-run takes SPLIT=DIR (dev=runs/suite/dev), not {text!r}")
    return split.strip(), folder.strip()


def _names(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in text.split(",") if s.strip())
