"""`lego-drive train`: the goal network and planner, Decoupled, E2E or cascade (the paper's models)."""
from __future__ import annotations

import json
from pathlib import Path

# the preset's fields a flag of the same name (dashes for underscores) overrides
OVERRIDES = ("seed", "threads", "goal_epochs", "planner_epochs", "planner_lr", "e2e_px_grad_clip", "absent_batch")


def register(sub) -> None:
    tr = sub.add_parser("train", help="train the goal network and planner (Decoupled, E2E, cascade)")
    tr.add_argument("--mode", required=True, choices=["goal", "decoupled", "e2e", "cascade", "all"])
    tr.add_argument("--data", default="data/legodrive")
    tr.add_argument("--out", help="output folder (default runs/train/<preset>; for --mode all one folder per model)")
    tr.add_argument("--preset", default="cpu-small", choices=["cpu-small", "paper", "tiny"])
    tr.add_argument("--init", help="start the goal network from this checkpoint (a shared goal module)")
    tr.add_argument("--seed", type=int)
    tr.add_argument("--threads", type=int, help="torch threads (default 2; keep 1 beside a simulator)")
    tr.add_argument("--goal-epochs", type=int, help="override the preset's goal-module epochs")
    tr.add_argument("--planner-epochs", type=int, help="override the preset's planner-phase epochs")
    tr.add_argument("--planner-lr", type=float, help="override the preset's planner learning rate")
    tr.add_argument("--e2e-px-grad-clip", type=float,
                    help="E2E: clip the planner's gradient on each goal pixel to this multiple of the goal "
                         "loss's largest pull (default 1; 0 = unclipped, the paper's plain sum)")
    tr.add_argument("--absent-batch", type=int,
                    help="this many absent commands (a place the frame does not show: lego_drive.data.absent) "
                         "beside each batch of the goal network, for a presence head that learns to say "
                         "'not in view' (default 0: none, and no head)")
    tr.add_argument("--restart", action="store_true", help="ignore last.pt and start over")
    tr.add_argument("--quiet", action="store_true")
    tr.set_defaults(fn=run)


def run(args) -> int:
    from lego_drive.train import preset, train, train_all

    cfg = preset(args.preset, **{k: getattr(args, k) for k in OVERRIDES if getattr(args, k) is not None})
    out = Path(args.out or f"runs/train/{args.preset}")
    if args.mode == "all":
        res = train_all(args.data, out, cfg, progress=not args.quiet)
    else:
        res = train(args.mode, args.data, out, cfg, init=args.init, resume=not args.restart, progress=not args.quiet)
    print(json.dumps(res))
    print(f"wrote {out}/")
    return 0
