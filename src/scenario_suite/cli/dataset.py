"""`lego-drive dataset make|check|show`: the language-driving dataset (frames, goals, commands)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from scenario_suite.cli.common import names


def register(sub) -> None:
    ds = sub.add_parser("dataset", help="make, check or show the language-driving dataset")
    ds.add_argument("action", choices=["make", "check", "show"])
    ds.add_argument("dir", nargs="?", help="dataset folder (for make also --out)")
    ds.add_argument("--out", help="make: the dataset folder; show: the PNG to write")
    ds.add_argument("--train", type=int, default=4500, help="frames in the train split")
    ds.add_argument("--val", type=int, default=1000, help="frames in the val split")
    ds.add_argument("--seed", type=int, default=0)
    ds.add_argument("--workers", type=int, default=2, help="parallel drive processes (one libsumo each)")
    ds.add_argument("--width", type=int, default=640)
    ds.add_argument("--height", type=int, default=480)
    ds.add_argument("--towns", help="comma-separated towns (default: all six); `six` for the built-in ones, "
                                     "`gen:0-199` for generated towns 0 to 199")
    ds.add_argument("--net", help="make: drive on your own SUMO net instead of the towns")
    ds.add_argument("--additional", action="append", default=[], help="make: additional file(s) for --net")
    ds.add_argument("--traffic", help="comma-separated densities (default: empty,light,medium,dense)")
    ds.add_argument("--looks", help="comma-separated looks (default: day,dusk,night,fog,rain)")
    ds.add_argument("--force", action="store_true", help="replace a folder that holds another dataset")
    ds.add_argument("--split", default="val", choices=["train", "val"], help="show: which split")
    ds.add_argument("-n", type=int, default=12, help="show: how many samples")
    ds.add_argument("--json", action="store_true", help="check: also print the statistics as JSON")
    ds.add_argument("--quiet", action="store_true", help="no progress bar")
    ds.set_defaults(fn=run)


def run(args) -> int:
    if args.action == "make":
        args.dir = args.out or args.dir or "data/legodrive"
    elif not args.dir:
        raise ValueError("dataset check/show need the dataset folder")
    return {"make": _make, "check": _check, "show": _show}[args.action](args)


def _make(args) -> int:
    from scenario_suite.dataset.make import DatasetRequest, make_dataset
    from sumo_scenarios.towns import expand_towns

    base = DatasetRequest()
    towns = expand_towns(names(args.towns, base.towns))
    net = str(Path(args.net).resolve()) if args.net else ""
    if net:  # one place: the user's net, named by its file
        towns = (Path(net).name.split(".net.xml")[0],)
    req = DatasetRequest(train=args.train, val=args.val, seed=args.seed, width_px=args.width,
                         height_px=args.height, towns=towns,
                         traffic=names(args.traffic, base.traffic), looks=names(args.looks, base.looks),
                         net=net, additional=tuple(str(Path(a).resolve()) for a in args.additional))
    m = make_dataset(args.dir, req, workers=args.workers, force=args.force, progress=not args.quiet)
    c = m["counts"]
    print(json.dumps({"train": c["train"]["frames"], "val": c["val"]["frames"],
                      "type_share": {s: c[s]["type_share"] for s in c}, "content_hash": m["content_hash"],
                      "generation_s": m["generation_s"]}))
    print(f"wrote {args.dir}/ (manifest.json, train/index.jsonl, val/index.jsonl); check it with "
          f"`lego-drive dataset check {args.dir}`")
    return 0


def _check(args) -> int:
    from scenario_suite.dataset.check import check_dataset

    rep = check_dataset(args.dir, progress=not args.quiet)
    for split, st in rep.stats.items():
        print(f"{split}: {st['frames']} frames, {st['commands']} commands from {st['drives']} drives; "
              f"types {st['by_type']} (shares {st['type_share']}); {len(st['by_town'])} towns, "
              f"{len(st['by_traffic'])} densities, {len(st['by_look'])} looks; {len(st['by_kind'])} kinds; "
              f"{st['forms']} forms, {st['val_only_wording']} commands in val-only wording")
    if args.json:
        print(json.dumps({"stats": rep.stats, "bad": rep.bad, "hash_ok": rep.hash_ok}))
    if not rep.hash_ok:
        print("content hash does not match the manifest: files changed after generation", file=sys.stderr)
    for rid, reason in rep.bad[:200]:
        print(f"bad record {rid}: {reason}", file=sys.stderr)
    if len(rep.bad) > 200:
        print(f"... and {len(rep.bad) - 200} more", file=sys.stderr)
    print(f"{len(rep.bad)} bad records")
    return 0 if rep.ok else 1


def _show(args) -> int:
    from scenario_suite.dataset.show import show_dataset

    out = show_dataset(args.dir, args.out or "dataset.png", split=args.split, n=args.n, seed=args.seed)
    print(f"wrote {out}")
    return 0
