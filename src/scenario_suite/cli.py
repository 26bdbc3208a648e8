"""`lego-drive`: a thin command-line shell over the packages' functions."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _town_args(p: argparse.ArgumentParser, default: str | None = "grid") -> None:
    p.add_argument("--town", default=default, help="built-in town name (see `towns list`)")
    p.add_argument("--net", help="your own SUMO net (.net.xml or .net.xml.gz) instead of a town")
    p.add_argument("--additional", action="append", default=[], help="additional file(s) with bus stops, "
                   "parking areas and POIs for --net (repeatable)")


def _assets(args):
    from cosim.episode import TownAssets

    return TownAssets.load(None if args.net else args.town, args.net, args.additional)


def cmd_towns(args) -> int:
    from sumo_scenarios import list_town_names, resolve_town
    from sumo_scenarios.build import build_town, default_cache_dir
    from sumo_scenarios.netmap import load_netmap
    from sumo_scenarios.towns import town_source

    if args.action == "import-osm":
        from sumo_scenarios.osm_import import import_osm

        if len(args.names) != 1 or not args.name:
            raise SystemExit("towns import-osm FILE.osm[.gz] --name NAME")
        town = import_osm(args.names[0], args.name, force=args.force)
        print(f"imported {args.names[0]} as town {town.name!r}: {town.net_file} "
              f"({len(town.additional_files)} additional files); sumocfg {town.sumocfg}")
        print(f"what it offers: lego-drive towns list --net {town.net_file}"
              + "".join(f" --additional {a}" for a in town.additional_files))
        return 0
    if args.action == "list" and args.net:  # what a user's net offers, and what it cannot ground
        from cosim.scenario import offered

        town = resolve_town(None, args.net, tuple(args.additional))
        nm = load_netmap(town)
        kinds = offered(nm)
        row = {"name": town.name, "net": str(town.net_file), "edges": len(nm.edges_lanes),
               "car_lanes": sum(1 for l in nm.lanes.values() if l.function == "normal" and l.allows_car),
               "traffic_lights": len(nm.tl_junctions), "bus_stops": len(nm.bus_stops),
               "parking_areas": len(nm.parking_areas), "commands": kinds}
        if args.json:
            print(json.dumps(row, indent=2))
        else:
            print(f"{row['name']}: {row['edges']} edges, {row['car_lanes']} car lanes, {row['traffic_lights']} "
                  f"signalised junctions, {row['bus_stops']} bus stops, {row['parking_areas']} parking areas")
            print("can ground: " + ", ".join(f"{k} ({v})" for k, v in kinds.items() if v))
            missing = [k for k, v in kinds.items() if not v]
            if missing:
                print("cannot ground: " + ", ".join(missing))
            if not any(k.startswith("stop_at:") for k in kinds):
                print("no POIs: stop at / slow down at a cafe, food stall or gas station cannot be grounded")
        return 0
    if args.action == "list":
        from sumo_scenarios.osm_import import osm_towns

        rows = []
        for name in list_town_names() + [n for n in osm_towns() if n not in list_town_names()]:
            town = resolve_town(name)
            nm = load_netmap(town)
            kinds: dict[str, int] = {}
            for poi in nm.pois.values():
                kinds[poi.type] = kinds.get(poi.type, 0) + 1
            rows.append({"name": name, "description": town.description, "net": str(town.net_file),
                         "sumocfg": str(town.sumocfg), "bus_stops": len(nm.bus_stops),
                         "parking_areas": len(nm.parking_areas), "pois": kinds,
                         "traffic_lights": len(nm.tl_junctions),
                         "lanes": sum(1 for l in nm.lanes.values() if l.function == "normal" and l.allows_car)})
        if args.json:
            print(json.dumps(rows, indent=2))
        else:
            for r in rows:
                pois = ", ".join(f"{v} {k}" for k, v in sorted(r["pois"].items()))
                print(f"{r['name']:<9} {r['bus_stops']} bus stops, {r['parking_areas']} parking areas, {pois}; "
                      f"{r['description']}")
        return 0
    if args.action == "build":
        names = args.names or list_town_names()
        for name in names:
            town = build_town(town_source(name), force=args.force)
            print(f"{name}: {town.net_file}")
        print(f"cache: {default_cache_dir()}")
        return 0
    if args.action == "show":
        import cv2

        from sumo_scenarios.topdown import town_picture

        if not args.names and not args.net:
            raise SystemExit("towns show: name a town (or pass --net)")
        town = resolve_town(None if args.net else args.names[0], args.net, tuple(args.additional))
        out = Path(args.out or f"{town.name}.png")
        out.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out), town_picture(load_netmap(town), title=f"{town.name}: {town.description}"))
        print(f"wrote {out}")
        return 0
    raise SystemExit(f"unknown towns action {args.action!r}")


def cmd_render(args) -> int:
    import cv2
    import numpy as np

    from cosim.preview import preview

    pv = preview(_assets(args), args.command, args.traffic, args.weather, args.seed, args.width, args.height)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), pv.frame.image)
    stem = out.with_suffix("")
    cv2.imwrite(f"{stem}_labels.png", pv.frame.labels)
    colour = cv2.applyColorMap((pv.frame.labels.astype(np.uint16) * 9 % 256).astype(np.uint8), cv2.COLORMAP_JET)
    cv2.imwrite(f"{stem}_labels_colour.png", colour)
    cv2.imwrite(f"{stem}_goal_mask.png", pv.goal_mask)
    print(f"wrote {out}, {stem}_labels.png (ids: cosim.labels), {stem}_labels_colour.png, {stem}_goal_mask.png")
    return 0


def _episode_config(args):
    from cosim.episode import EpisodeConfig

    steps = tuple(x.strip() for x in (getattr(args, "steps", None) or "").split(";") if x.strip())
    return EpisodeConfig(town=args.town, net=args.net, additional=tuple(args.additional), command=args.command,
                         steps=steps, track=getattr(args, "track", ""),
                         traffic=args.traffic, weather=args.weather, seed=args.seed, width_px=args.width,
                         height_px=args.height, max_sim_s=args.max_sim_s, agent_timeout_s=args.agent_timeout_s,
                         run_id=args.run_id or "run")


def cmd_run(args) -> int:
    from scenario_suite.runner import new_run_id, run_single

    if not args.run_id:
        args.run_id = new_run_id()
    cfg = _episode_config(args).validate()
    out = Path(args.out) if args.out else None
    if args.video and out is None:
        raise ValueError("--video writes episode.mp4 into the run folder: give --out DIR")
    options = _agent_options(args)
    recorder = None
    if args.record:
        from scenario_suite.record import McapRecorder

        if not args.remote_agent:  # a remote simulator imports nothing of lego_drive
            from lego_drive.agents import AGENTS, LEARNED_AGENTS

            if args.agent in AGENTS and args.agent not in LEARNED_AGENTS:  # they skip frames unless asked
                options["wants_frames"] = True
        recorder = McapRecorder(args.record)
    # a bad checkpoint or text encoder ends run_single while it builds the agent, before any simulation
    try:
        result = run_single(cfg, args.agent, args.transport, out, agent_options=options,
                            zenoh=_zenoh_options(args), on_sim_ready=lambda sim: _announce(sim, out, args.remote_agent),
                            recorder=recorder, video=args.video)
    finally:
        if recorder is not None:
            counts = recorder.close()
            print(f"recorded {sum(counts.values())} messages to {args.record} (lego-drive replay {args.record})")
    if result["termination"] == "refused":
        print(f"refused: {result['refusal']}", file=sys.stderr)
        return 2
    if result.get("steps") and (len(result["steps"]) > 1 or not result.get("goal_hint")):
        print(f"steps: {'; '.join(result['steps'])}")
    keys = ["success", "success_2m", "final_goal_distance_m", "collisions", "offroad", "termination",
            "steps_completed", "sim_seconds", "wall_seconds"]
    print(json.dumps({k: result.get(k) for k in keys}))
    if result.get("error"):
        print(f"error: {result['error']}", file=sys.stderr)
    if out:
        print(f"artefacts in {out}/ (result.json, config.json, camera_strip.png, topdown.png"
              f"{', episode.mp4' if args.video else ''})")
    never_drove = result["termination"] == "step_ungroundable" and not result.get("sim_seconds")
    return 2 if result["termination"] == "error" or never_drove else 0


def _tls(args, side: str):
    from lego_protocol.access import TlsFiles

    cert, key, ca = getattr(args, "tls_cert", None), getattr(args, "tls_key", None), getattr(args, "tls_ca", None)
    if not (cert or key or ca):
        return None
    tls = TlsFiles(cert or "", key or "", ca or "", bool(getattr(args, "mtls", False)))
    tls.check(side)
    return tls


def _zenoh_options(args):
    from cosim.access import check_listen
    from scenario_suite.runner import ZenohOptions

    tls = _tls(args, "sim")
    if args.mtls and not args.remote_agent:
        raise ValueError("--mtls needs --remote-agent: the agent presents its own certificate "
                         "(lego-drive agent --join FILE --tls-cert AGENT.pem --tls-key AGENT.key)")
    if args.listen:  # before any agent or simulator is built
        check_listen(args.listen, args.insecure or tls is not None)
    return ZenohOptions(listen=args.listen, tls=tls, insecure=args.insecure,
                        remote_agent=args.remote_agent, agent_wait_s=args.agent_wait_s)


def _announce(sim, out: Path | None, remote_agent: bool) -> None:
    """How others join this run: a monitor always; the agent too when it runs elsewhere."""
    if sim.secrets is None:
        return
    mon = sim.write_grant("monitor", out / "monitor.grant.json" if out else None)
    print(f"monitor this run (read-only): lego-drive monitor --join {mon}", flush=True)
    if remote_agent:
        ag = sim.write_grant("agent", out / "agent.grant.json" if out else None)
        print(f"waiting for the agent: copy {ag} to its machine over a private channel (it holds the run's "
              f"credentials and plan key), then run: lego-drive agent --join agent.grant.json --agent NAME", flush=True)


def _agent_options(args) -> dict:
    """`--checkpoint` and every `--agent-option KEY=VALUE` (VALUE read as JSON where it is JSON:
    numbers, true/false, lists; otherwise the text), the keyword arguments of the agent's factory."""
    out = {"checkpoint": args.checkpoint} if getattr(args, "checkpoint", None) else {}
    for item in getattr(args, "agent_option", None) or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip().isidentifier():
            raise ValueError(f"--agent-option {item!r}: expected KEY=VALUE with KEY a Python name")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def cmd_agent(args) -> int:
    from lego_protocol.client import AgentClient
    from lego_drive.agents import make_agent

    try:
        options = json.loads(args.options) if args.options else {}
    except json.JSONDecodeError as e:
        raise ValueError(f"--options is not JSON: {e}") from None
    options.update(_agent_options(args))
    from lego_protocol.access import Grant

    grant = None
    if args.grant_stdin:
        grant = Grant.from_json(sys.stdin.readline())
    elif args.join:
        grant = Grant.from_json(Path(args.join).read_text())
    run_id = args.run_id or (grant.run_id if grant else None)
    connect = args.connect or (grant.endpoint if grant else None)
    if not run_id or not connect:
        raise ValueError("agent: give --join FILE (or --run-id and --connect)")
    tls = _tls(args, "client")
    agent = make_agent(args.agent, **options)
    if "torch" in sys.modules:  # learned agents share the cores with the simulator
        sys.modules["torch"].set_num_threads(1)
    t = AgentClient(run_id, connect, grant, tls)
    try:
        t.serve(agent, idle_timeout_s=args.idle_timeout_s)
    finally:
        t.close()
    return 0


def cmd_monitor(args) -> int:
    from scenario_suite.monitor import find_grant, watch

    grant = Path(args.join) if args.join else find_grant(args.run, Path(args.runs))
    return watch(grant, args.tls_ca, args.for_s, args.json)


def cmd_record(args) -> int:
    """Join a live run as a monitor and record it until it ends."""
    from scenario_suite.monitor import find_grant
    from scenario_suite.record import record_live

    grant = Path(args.join) if args.join else find_grant(args.run, Path(args.runs))
    counts = record_live(grant, args.out, args.tls_ca, args.for_s)
    print(json.dumps({"file": args.out, "messages": counts}))
    return 0


def cmd_replay(args) -> int:
    from scenario_suite.record import summarise_mcap

    s = summarise_mcap(args.file)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"{s['file']}: {s['messages']} messages, t = {s['start_s']:.1f} .. {s['end_s']:.1f} s")
    for topic, c in s["channels"].items():
        print(f"  {topic:<12} {c['schema']:<26} {c['messages']:>6}")
    if s["events"]:
        print("  events: " + ", ".join(f"{k} {v}" for k, v in sorted(s["events"].items())))
    return 0


def cmd_gallery(args) -> int:
    from scenario_suite.gallery import make_gallery

    make_gallery(Path(args.out), seed=args.seed)
    print(f"wrote {args.out}")
    return 0


def cmd_suite(args) -> int:
    if args.action == "list":
        return _suite_list(args)
    if args.action == "compare":
        from scenario_suite.regression import compare_runs, format_table

        if len(args.file) != 2:
            raise ValueError("suite compare needs two arguments: RUN BASELINE")
        rep = compare_runs(args.file[0], args.file[1], baselines_dir=Path(args.baselines))
        print(format_table(rep))
        if args.json:
            print(json.dumps(rep))
        return 1 if rep["regressions"] else 0
    if args.action == "baseline":
        from scenario_suite.regression import store_baseline

        if len(args.file) != 1 or not args.name:
            raise ValueError("suite baseline needs RUN and --name NAME")
        print(f"baseline {args.name}: {store_baseline(args.file[0], args.name, Path(args.baselines))}")
        return 0
    if args.action == "report":
        from scenario_suite.report import write_report

        if len(args.file) != 1:
            raise ValueError("suite report needs the run folder")
        print(f"wrote {write_report(Path(args.file[0]), Path(args.out) if args.out else None)}")
        return 0
    return _suite_run(args)


def _suite_list(args) -> int:
    from scenario_suite.suite import library_suites, load_suite

    for name, path in library_suites().items():
        s = load_suite(path)
        print(f"{name:<12} {len(s.episodes()):>5} episodes  {s.description}")
    return 0


def _suite_run(args) -> int:
    from scenario_suite.batch import run_suite
    from scenario_suite.suite import check_track, finish_run, load_suite

    from dataclasses import replace

    if len(args.file) != 1:
        raise ValueError("suite run takes one suite file (or a library name: smoke, regression, full)")
    suite = load_suite(args.file[0])
    if args.seeds:
        try:
            suite = replace(suite, seeds=[int(x) for x in args.seeds.split(",") if x.strip()])
        except ValueError:
            raise ValueError(f"--seeds must be comma-separated integers, not {args.seeds!r}") from None
    if args.agent:
        from lego_drive.agents import resolve_factory

        resolve_factory(args.agent)  # a bad name or import path: AgentLoadError, exit 2
        suite = replace(suite, agent=args.agent)
    if getattr(args, "agent_option", None):
        suite = replace(suite, agent_options={**suite.agent_options, **_agent_options(args)})
    if getattr(args, "track", ""):
        suite = replace(suite, track=args.track)
    from scenario_suite.splits import check_split
    from scenario_suite.suite import SuiteError

    check_split(suite, SuiteError, f"{args.file[0]}: ")  # --seeds may not reach into the other split
    check_track(suite, f"{args.file[0]}: ")
    if args.workers < 1:
        raise ValueError(f"--workers {args.workers}: expected 1 or more")
    out = Path(args.out or f"runs/{suite.name}")
    results = run_suite(suite, out, workers=args.workers, progress=not args.quiet, resume=args.resume,
                        force=args.force, executor=args.executor, address=args.address,
                        monitor=not args.no_monitor)
    summary, tables, fails = finish_run(suite, out, results)
    print(json.dumps(summary))
    print(tables)
    for f in fails:
        print(f"threshold failed: {f}", file=sys.stderr)
    return 1 if fails else 0


def cmd_planner(args) -> int:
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


def _names(text: str | None, default: tuple) -> tuple:
    return tuple(x.strip() for x in text.split(",") if x.strip()) if text else default


def cmd_dataset(args) -> int:
    if args.action == "make":
        from scenario_suite.dataset.make import DatasetRequest, make_dataset

        base = DatasetRequest()
        towns = _names(args.towns, base.towns)
        net = str(Path(args.net).resolve()) if args.net else ""
        if net:  # one place: the user's net, named by its file
            towns = (Path(net).name.split(".net.xml")[0],)
        req = DatasetRequest(train=args.train, val=args.val, seed=args.seed, width_px=args.width,
                             height_px=args.height, towns=towns,
                             traffic=_names(args.traffic, base.traffic), looks=_names(args.looks, base.looks),
                             net=net, additional=tuple(str(Path(a).resolve()) for a in args.additional))
        m = make_dataset(args.dir, req, workers=args.workers, force=args.force, progress=not args.quiet)
        c = m["counts"]
        print(json.dumps({"train": c["train"]["frames"], "val": c["val"]["frames"],
                          "type_share": {s: c[s]["type_share"] for s in c}, "content_hash": m["content_hash"],
                          "generation_s": m["generation_s"]}))
        print(f"wrote {args.dir}/ (manifest.json, train/index.jsonl, val/index.jsonl); check it with "
              f"`lego-drive dataset check {args.dir}`")
        return 0
    if args.action == "check":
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
    if args.action == "show":
        from scenario_suite.dataset.show import show_dataset

        out = show_dataset(args.dir, args.out or "dataset.png", split=args.split, n=args.n, seed=args.seed)
        print(f"wrote {out}")
        return 0
    raise SystemExit(f"unknown dataset action {args.action!r}")


def cmd_train(args) -> int:
    from lego_drive.train import preset, train, train_all

    overrides = {"seed": args.seed} if args.seed is not None else {}
    for key in ("threads", "goal_epochs", "planner_epochs", "planner_lr", "e2e_px_grad_clip"):
        if getattr(args, key) is not None:
            overrides[key] = getattr(args, key)
    cfg = preset(args.preset, **overrides)
    if args.device != "cpu":
        raise ValueError("training runs on the CPU here (--device cpu); CUDA is not wired in yet")
    out = Path(args.out or f"runs/train/{args.preset}")
    if args.mode == "all":
        res = train_all(args.data, out, cfg, progress=not args.quiet)
    else:
        res = train(args.mode, args.data, out, cfg, init=args.init, resume=not args.restart, progress=not args.quiet)
    print(json.dumps(res))
    print(f"wrote {out}/")
    return 0


def cmd_eval(args) -> int:
    from lego_drive.evaluate import evaluate

    models = {}
    for item in (x.strip() for x in args.models.split(",") if x.strip()):
        if item.endswith(".pt"):  # a checkpoint path: named by its folder (runs/train/x/e2e/checkpoint.pt -> e2e)
            path = Path(item)
            name = path.parent.name if path.stem == "checkpoint" else path.stem
        else:
            path, name = Path(args.runs) / item / "checkpoint.pt", item
            if not path.is_file():  # a model shipped with the package
                from lego_drive.train import SHIPPED_DIR

                shipped = SHIPPED_DIR / f"lego_drive_{item}.pt"
                path = shipped if shipped.is_file() else path
        models[name] = path
    m = evaluate(args.data, models, args.out, split=args.split, limit=args.limit)
    print(json.dumps({k: {"sr_3m": v["all"]["sr_3m"], "min_fde_m": v["all"]["min_fde_m"],
                          "min_fde_gt_m": v["all"]["min_fde_gt_m"]} for k, v in m.items()}))
    print(f"wrote {args.out}/report.md, metrics.json, qualitative.png")
    return 0


def cmd_command(args) -> int:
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


def build_parser() -> argparse.ArgumentParser:
    from cosim.looks import LOOK_NAMES
    from lego_protocol.tracks import TRACKS
    from sumo_scenarios.demand import DENSITIES_VEH_PER_LANE_KM

    ap = argparse.ArgumentParser(prog="lego-drive", description="LeGo-Drive on SUMO: language-guided driving testbed")
    sub = ap.add_subparsers(dest="cmd", required=True)

    t = sub.add_parser("towns", help="list, build or draw the towns")
    t.add_argument("action", choices=["list", "build", "show", "import-osm"],
                   help="import-osm FILE.osm[.gz] --name NAME: an OpenStreetMap extract made into a town")
    t.add_argument("--name", help="import-osm: the new town's name")
    t.add_argument("names", nargs="*")
    t.add_argument("--json", action="store_true")
    t.add_argument("--force", action="store_true", help="rebuild even if cached")
    t.add_argument("--out", help="PNG path for `show`")
    t.add_argument("--net")
    t.add_argument("--additional", action="append", default=[])
    t.set_defaults(fn=cmd_towns)

    def scene_opts(p):
        _town_args(p)
        p.add_argument("--command", default="Keep the lane")
        p.add_argument("--traffic", default="light", choices=list(DENSITIES_VEH_PER_LANE_KM))
        p.add_argument("--weather", default="day", choices=list(LOOK_NAMES))
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--width", type=int, default=640)
        p.add_argument("--height", type=int, default=480)

    r = sub.add_parser("render", help="write one camera frame, its label image and goal mask")
    scene_opts(r)
    r.add_argument("--out", default="frame.png")
    r.set_defaults(fn=cmd_render)

    e = sub.add_parser("run", help="run one closed-loop episode")
    scene_opts(e)
    e.add_argument("--agent", default="oracle", help="oracle, planner (both read the goal hint), lego-drive "
                   "(the learned agent: no goal hint), or your own: package.module:factory (README, Your own agent)")
    e.add_argument("--agent-option", action="append", metavar="KEY=VALUE",
                   help="a keyword argument for the agent's factory (repeatable; VALUE as JSON where it parses)")
    e.add_argument("--checkpoint", help="lego-drive: the model checkpoint (default: the shipped E2E model)")
    e.add_argument("--steps", help="the steps success is judged against, e.g. 'turn_right;stop_at:cafe' "
                   "(default: the command's own)")
    e.add_argument("--transport", default="zenoh", choices=["zenoh", "inproc"])
    e.add_argument("--track", default="", choices=["", *TRACKS],
                   help="what the agent may read (docs/benchmark.md, tracks; default: the track the agent declares); "
                   "an agent that needs more is refused")
    e.add_argument("--out", help="output folder (result.json and pictures)")
    e.add_argument("--run-id")
    e.add_argument("--record", metavar="FILE.mcap", help="record the episode as MCAP for Foxglove (docs/recording.md)")
    e.add_argument("--video", action="store_true", help="write episode.mp4 (camera beside a top-down view) to --out")
    e.add_argument("--max-sim-s", type=float, default=60.0)
    e.add_argument("--agent-timeout-s", type=float, default=5.0)
    z = e.add_argument_group("zenoh (see README, Security)")
    z.add_argument("--listen", help="the simulator's endpoint (default: a free loopback port); "
                   "off loopback it must be tls/HOST:PORT")
    z.add_argument("--tls-cert", help="PEM certificate the simulator presents on a tls/ endpoint")
    z.add_argument("--tls-key", help="its PEM private key")
    z.add_argument("--tls-ca", help="PEM CA the agent checks the simulator against (and, with --mtls, the "
                   "simulator checks clients against)")
    z.add_argument("--mtls", action="store_true", help="mutual TLS: clients must present certificates too")
    z.add_argument("--insecure", action="store_true", help="allow a non-loopback listener without TLS")
    z.add_argument("--remote-agent", action="store_true", help="start no agent: write the agent's grant to the "
                   "run folder and wait for one to join (`lego-drive agent --join FILE`)")
    z.add_argument("--agent-wait-s", type=float, default=30.0, help="how long to wait for the agent to join")
    e.set_defaults(fn=cmd_run)

    a = sub.add_parser("agent", help="serve an agent over zenoh (started by `run`)")
    a.add_argument("--run-id", help="the run to serve (with --join: read from the grant)")
    a.add_argument("--connect", help="zenoh endpoint of the simulator, e.g. tcp/127.0.0.1:7447 "
                   "(with --join: read from the grant)")
    a.add_argument("--join", metavar="FILE", help="the agent grant a `run --remote-agent` wrote (credentials and "
                   "plan key; copy it over a private channel)")
    a.add_argument("--grant-stdin", action="store_true", help="read the grant from stdin (how `run` hands it over)")
    a.add_argument("--tls-ca", help="PEM CA to check the simulator's certificate against (default: the grant's)")
    a.add_argument("--tls-cert", help="mutual TLS: this agent's PEM certificate")
    a.add_argument("--tls-key", help="mutual TLS: its PEM private key")
    a.add_argument("--agent", default="oracle")
    a.add_argument("--idle-timeout-s", type=float, default=60.0)
    a.add_argument("--options", help='agent constructor options as JSON, e.g. \'{"wants_frames": true}\'')
    a.add_argument("--agent-option", action="append", metavar="KEY=VALUE", help="as for `run` (repeatable)")
    a.set_defaults(fn=cmd_agent)

    mo = sub.add_parser("monitor", help="watch a run or a suite live over zenoh, read-only")
    mo.add_argument("--run", metavar="ID", help="the run id or run folder name under --runs (default: the newest)")
    mo.add_argument("--runs", default="runs", help="where run folders are (default runs/)")
    mo.add_argument("--join", metavar="FILE", help="the monitor grant the run wrote (instead of --run)")
    mo.add_argument("--tls-ca", help="PEM CA to check the simulator's certificate against (default: the grant's)")
    mo.add_argument("--for-s", type=float, default=0.0, help="stop after this many seconds (default: when the run ends)")
    mo.add_argument("--json", action="store_true", help="one JSON line per message")
    mo.set_defaults(fn=cmd_monitor)

    rc = sub.add_parser("record", help="record a live run as MCAP (Foxglove) by joining it as a monitor")
    rc.add_argument("--run", metavar="ID", help="the run id or run folder name under --runs (default: the newest)")
    rc.add_argument("--runs", default="runs")
    rc.add_argument("--join", metavar="FILE", help="the monitor grant the run wrote (instead of --run)")
    rc.add_argument("--out", required=True, metavar="FILE.mcap")
    rc.add_argument("--tls-ca")
    rc.add_argument("--for-s", type=float, default=0.0, help="stop after this many seconds (default: when the run ends)")
    rc.set_defaults(fn=cmd_record)

    rp = sub.add_parser("replay", help="what an MCAP recording holds: channels, counts, time span, events")
    rp.add_argument("file")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(fn=cmd_replay)

    su = sub.add_parser("suite", help="run a suite of episodes from a TOML file")
    su.add_argument("action", choices=["run", "list", "compare", "baseline", "report"],
                    help="run FILE|NAME; list (the shipped library); compare RUN BASELINE; baseline RUN --name N; "
                         "report RUN")
    su.add_argument("file", nargs="*", help="run: a suite file or a library name; compare: RUN BASELINE; "
                                            "baseline/report: RUN")
    su.add_argument("--out", help="run: output folder (default runs/<suite name>); report: the report's folder")
    su.add_argument("--workers", type=int, default=1, help="parallel episode processes")
    su.add_argument("--resume", action="store_true", help="finish the run in --out (only the missing episodes)")
    su.add_argument("--force", action="store_true", help="with --resume: even if the suite file or the code changed")
    su.add_argument("--executor", default="pool", choices=["pool", "ray"], help="where episodes run")
    su.add_argument("--address", help="ray: the cluster's address (default: a local cluster of --workers CPUs)")
    su.add_argument("--no-monitor", action="store_true", help="serve no live progress over zenoh")
    su.add_argument("--name", help="baseline: its name")
    su.add_argument("--baselines", default="runs/baselines", help="where baselines are stored")
    su.add_argument("--json", action="store_true", help="compare: also print the comparison as JSON")
    su.add_argument("--seeds", help="comma-separated seeds instead of the suite file's, e.g. 0,1,2")
    su.add_argument("--agent", help="run the suite with this agent instead of the file's (a name or "
                    "package.module:factory)")
    su.add_argument("--agent-option", action="append", metavar="KEY=VALUE",
                    help="a keyword argument for the agent's factory (repeatable), over the file's [agent_options]")
    su.add_argument("--track", default="", choices=["", *TRACKS],
                    help="the observation track instead of the file's (default: the agent's own)")
    su.add_argument("--quiet", action="store_true")
    su.set_defaults(fn=cmd_suite)

    pl = sub.add_parser("planner", help="train or evaluate the NeuralPlanner")
    pl.add_argument("action", choices=["train", "eval"])
    pl.add_argument("--out", help="checkpoint path (default: the shipped lego_drive/models/neural_planner.pt)")
    pl.add_argument("--steps", type=int, default=1500)
    pl.add_argument("--batch", type=int, default=32)
    pl.add_argument("--lr", type=float, default=1e-3)
    pl.add_argument("--seed", type=int, default=0)
    pl.set_defaults(fn=cmd_planner)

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
    ds.add_argument("--towns", help="comma-separated towns (default: all six)")
    ds.add_argument("--net", help="make: drive on your own SUMO net instead of the towns")
    ds.add_argument("--additional", action="append", default=[], help="make: additional file(s) for --net")
    ds.add_argument("--traffic", help="comma-separated densities (default: empty,light,medium,dense)")
    ds.add_argument("--looks", help="comma-separated looks (default: day,dusk,night,fog,rain)")
    ds.add_argument("--force", action="store_true", help="replace a folder that holds another dataset")
    ds.add_argument("--split", default="val", choices=["train", "val"], help="show: which split")
    ds.add_argument("-n", type=int, default=12, help="show: how many samples")
    ds.add_argument("--json", action="store_true", help="check: also print the statistics as JSON")
    ds.add_argument("--quiet", action="store_true", help="no progress bar")
    ds.set_defaults(fn=cmd_dataset)

    tr = sub.add_parser("train", help="train the goal network and planner (Decoupled, E2E, cascade)")
    tr.add_argument("--mode", required=True, choices=["goal", "decoupled", "e2e", "cascade", "all"])
    tr.add_argument("--data", default="data/legodrive")
    tr.add_argument("--out", help="output folder (default runs/train/<preset>; for --mode all one folder per model)")
    tr.add_argument("--preset", default="cpu-small", choices=["cpu-small", "paper", "tiny"])
    tr.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    tr.add_argument("--init", help="start the goal network from this checkpoint (a shared goal module)")
    tr.add_argument("--seed", type=int)
    tr.add_argument("--threads", type=int, help="torch threads (default 2; keep 1 beside a simulator)")
    tr.add_argument("--goal-epochs", type=int, help="override the preset's goal-module epochs")
    tr.add_argument("--planner-epochs", type=int, help="override the preset's planner-phase epochs")
    tr.add_argument("--planner-lr", type=float, help="override the preset's planner learning rate")
    tr.add_argument("--e2e-px-grad-clip", type=float,
                    help="E2E: clip the planner's gradient on each goal pixel to this multiple of the goal "
                         "loss's largest pull (default 1; 0 = unclipped, the paper's plain sum)")
    tr.add_argument("--restart", action="store_true", help="ignore last.pt and start over")
    tr.add_argument("--quiet", action="store_true")
    tr.set_defaults(fn=cmd_train)

    ev = sub.add_parser("eval", help="the paper's tables for trained models on a dataset split")
    ev.add_argument("--data", default="data/legodrive")
    ev.add_argument("--split", default="val", choices=["train", "val"])
    ev.add_argument("--models", default="cascade,decoupled,e2e",
                    help="comma-separated model names (folders under --runs) or checkpoint paths")
    ev.add_argument("--runs", default="runs/train/cpu-small", help="where named models live")
    ev.add_argument("--out", default="runs/eval/latest")
    ev.add_argument("--limit", type=int, help="evaluate only the first N samples")
    ev.set_defaults(fn=cmd_eval)

    c = sub.add_parser("command", help="what the learned agent understands of a command (no simulator)")
    c.add_argument("text", nargs="?", help="the command, in quotes")
    c.add_argument("--json", action="store_true", help='print {"steps": [...], "refused", "reason"}')
    c.add_argument("--heldout", nargs="?", const="", metavar="FILE",
                   help="score the held-out phrasings (the shipped set, or FILE) instead")
    c.set_defaults(fn=cmd_command)

    g = sub.add_parser("gallery", help="one frame of each town in each look")
    g.add_argument("--out", default="docs/gallery.png")
    g.add_argument("--seed", type=int, default=0)
    g.set_defaults(fn=cmd_gallery)
    return ap


def main(argv: list[str] | None = None) -> int:
    from lego_protocol.commands import CommandError
    from scenario_suite.suite import SuiteError
    from sumo_scenarios.towns import TownError

    args = build_parser().parse_args(argv)
    if args.cmd == "dataset":
        if args.action == "make":
            args.dir = args.out or args.dir or "data/legodrive"
        elif not args.dir:
            print("lego-drive: error: dataset check/show need the dataset folder", file=sys.stderr)
            return 2
    try:
        return args.fn(args)
    except (TownError, CommandError, SuiteError, ValueError, FileNotFoundError) as e:
        print(f"lego-drive: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
