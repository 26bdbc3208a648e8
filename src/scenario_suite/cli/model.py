"""`lego-drive model make`: the shipped model's whole recipe from today's code, with its model card."""
from __future__ import annotations

import json


def register(sub) -> None:
    m = sub.add_parser("model", help="make the shipped model from today's code (dataset, training, evaluation, card)")
    m.add_argument("action", choices=["make"])
    m.add_argument("--recipe", default="shipped", help="shipped (about an hour on 2 cores) or tiny (a toy run)")
    m.add_argument("--out", help="output folder (default runs/model/<recipe>)")
    m.add_argument("--quiet", action="store_true")
    m.set_defaults(fn=run)


def run(args) -> int:
    from scenario_suite.model_recipe import make_model, recipe

    rc = recipe(args.recipe)
    out = args.out or f"runs/model/{rc.name}"
    card = make_model(out, rc, progress=not args.quiet)
    print(json.dumps({"dataset_hash": card["dataset_hash"], "sr_3m": card["offline"].get("sr_3m"),
                      "dev_success_rate": card["dev"]["success_rate"], "total_s": card["timings"]["total_s"]}))
    print(f"wrote {out}/ (model_card.json, MODEL_CARD.md, e2e/checkpoint.pt); ship it with "
          f"cp {out}/e2e/checkpoint.pt src/lego_drive/models/lego_drive_e2e.pt")
    return 0
