"""`lego-drive towns list|build|show|import-osm|generate`: the built-in towns, your own nets, OSM
extracts and generated towns."""
from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    t = sub.add_parser("towns", help="list, build or draw the towns")
    t.add_argument("action", choices=["list", "build", "show", "import-osm", "generate"],
                   help="import-osm FILE.osm[.gz] --name NAME: an OpenStreetMap extract made into a town; "
                        "generate --seed N [--kind K]: a procedurally generated town (its name: gen:N:K)")
    t.add_argument("--seed", type=int, help="generate: the town's seed (>= 0)")
    t.add_argument("--kind", help="generate: grid, spider, random or arterial (default: the seed's own)")
    t.add_argument("--name", help="import-osm: the new town's name")
    t.add_argument("names", nargs="*")
    t.add_argument("--json", action="store_true")
    t.add_argument("--force", action="store_true", help="rebuild even if cached")
    t.add_argument("--out", help="PNG path for `show`")
    t.add_argument("--net")
    t.add_argument("--additional", action="append", default=[])
    t.set_defaults(fn=run)


def run(args) -> int:
    actions = {"import-osm": _import_osm, "list": _list_net if args.net else _list, "build": _build, "show": _show,
               "generate": _generate}
    return actions[args.action](args)


def _import_osm(args) -> int:
    from sumo_scenarios.osm_import import import_osm

    if len(args.names) != 1 or not args.name:
        raise SystemExit("towns import-osm FILE.osm[.gz] --name NAME")
    town = import_osm(args.names[0], args.name, force=args.force)
    print(f"imported {args.names[0]} as town {town.name!r}: {town.net_file} "
          f"({len(town.additional_files)} additional files); sumocfg {town.sumocfg}")
    print(f"what it offers: lego-drive towns list --net {town.net_file}"
          + "".join(f" --additional {a}" for a in town.additional_files))
    return 0


def _generate(args) -> int:
    from sumo_scenarios.generate import generate_town

    if args.seed is None:
        raise SystemExit("towns generate --seed N [--kind grid|spider|random|arterial]")
    town = generate_town(args.seed, args.kind, force=args.force)
    print(f"{town.name}: {town.description}\n  net {town.net_file}\n  landmarks {town.additional_files[0]}")
    return _offers(town, args)


def _car_lanes(nm) -> int:
    return sum(1 for ln in nm.lanes.values() if ln.function == "normal" and ln.allows_car)


def _list_net(args) -> int:
    """What a user's net offers, and what it cannot ground."""
    from sumo_scenarios import resolve_town

    return _offers(resolve_town(None, args.net, tuple(args.additional)), args)


def _offers(town, args) -> int:
    """A town's size and the command kinds it can ground (`cosim.scenario.offered`)."""
    from cosim.scenario import offered
    from sumo_scenarios.netmap import load_netmap

    nm = load_netmap(town)
    kinds = offered(nm)
    row = {"name": town.name, "net": str(town.net_file), "edges": len(nm.edges_lanes), "car_lanes": _car_lanes(nm),
           "traffic_lights": len(nm.tl_junctions), "bus_stops": len(nm.bus_stops),
           "parking_areas": len(nm.parking_areas), "commands": kinds}
    if args.json:
        print(json.dumps(row, indent=2))
        return 0
    print(f"{row['name']}: {row['edges']} edges, {row['car_lanes']} car lanes, {row['traffic_lights']} "
          f"signalised junctions, {row['bus_stops']} bus stops, {row['parking_areas']} parking areas")
    print("can ground: " + ", ".join(f"{k} ({v})" for k, v in kinds.items() if v))
    missing = [k for k, v in kinds.items() if not v]
    if missing:
        print("cannot ground: " + ", ".join(missing))
    if not any(k.startswith("stop_at:") for k in kinds):
        print("no POIs: stop at / slow down at a cafe, food stall or gas station cannot be grounded")
    return 0


def _list(args) -> int:
    from sumo_scenarios import list_town_names, resolve_town
    from sumo_scenarios.netmap import load_netmap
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
                     "traffic_lights": len(nm.tl_junctions), "lanes": _car_lanes(nm)})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        pois = ", ".join(f"{v} {k}" for k, v in sorted(r["pois"].items()))
        print(f"{r['name']:<9} {r['bus_stops']} bus stops, {r['parking_areas']} parking areas, {pois}; "
              f"{r['description']}")
    return 0


def _build(args) -> int:
    from sumo_scenarios import list_town_names
    from sumo_scenarios.build import build_town, default_cache_dir
    from sumo_scenarios.towns import town_source

    for name in args.names or list_town_names():
        town = build_town(town_source(name), force=args.force)
        print(f"{name}: {town.net_file}")
    print(f"cache: {default_cache_dir()}")
    return 0


def _show(args) -> int:
    import cv2

    from sumo_scenarios import resolve_town
    from sumo_scenarios.netmap import load_netmap
    from sumo_scenarios.topdown import town_picture

    if not args.names and not args.net:
        raise SystemExit("towns show: name a town (or pass --net)")
    town = resolve_town(None if args.net else args.names[0], args.net, tuple(args.additional))
    out = Path(args.out or f"{town.name}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), town_picture(load_netmap(town), title=f"{town.name}: {town.description}"))
    print(f"wrote {out}")
    return 0
