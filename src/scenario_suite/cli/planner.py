"""`lego-drive planner train|eval`: the NeuralPlanner (the learned warm start of the optimizer)."""
from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    pl = sub.add_parser("planner", help="train or evaluate the NeuralPlanner")
    pl.add_argument("action", choices=["train", "eval"])
    pl.add_argument("--out", help="checkpoint path (default: the shipped lego_drive/models/neural_planner.pt)")
    pl.add_argument("--steps", type=int, default=1500)
    pl.add_argument("--batch", type=int, default=32)
    pl.add_argument("--lr", type=float, default=1e-3)
    pl.add_argument("--seed", type=int, default=0)
    pl.set_defaults(fn=run)


def run(args) -> int:
    import torch

    from lego_drive.planner import neural

    torch.set_num_threads(1)
    out = Path(args.out) if args.out else neural.CHECKPOINT
    if args.action == "train":
        metrics = neural.train(steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed, out=out)
        print(json.dumps(metrics))
        print(f"wrote {out}")
        return 0
    if not out.is_file():
        raise ValueError(f"no checkpoint at {out}; train one with `lego-drive planner train`")
    model = neural.load(out)
    print(json.dumps(neural.evaluate_iterations(model)))
    return 0
