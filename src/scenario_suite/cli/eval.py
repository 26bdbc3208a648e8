"""`lego-drive eval`: the paper's tables for trained models on a dataset split."""
from __future__ import annotations

import json


def register(sub) -> None:
    ev = sub.add_parser("eval", help="the paper's tables for trained models on a dataset split")
    ev.add_argument("--data", default="data/legodrive")
    ev.add_argument("--split", default="val", choices=["train", "val"])
    ev.add_argument("--models", default="cascade,decoupled,e2e",
                    help="comma-separated model names (folders under --runs) or checkpoint paths")
    ev.add_argument("--runs", default="runs/train/cpu-small", help="where named models live")
    ev.add_argument("--out", default="runs/eval/latest")
    ev.add_argument("--limit", type=int, help="evaluate only the first N samples")
    ev.set_defaults(fn=run)


def run(args) -> int:
    from lego_drive.evaluate import evaluate, resolve_models

    m = evaluate(args.data, resolve_models(args.models, args.runs), args.out, split=args.split, limit=args.limit)
    print(json.dumps({k: {"sr_3m": v["all"]["sr_3m"], "min_fde_m": v["all"]["min_fde_m"],
                          "min_fde_gt_m": v["all"]["min_fde_gt_m"]} for k, v in m.items()}))
    print(f"wrote {args.out}/report.md, metrics.json, qualitative.png")
    return 0
