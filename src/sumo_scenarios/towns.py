"""The town catalogue: our six built-in towns, or a user's own net, as one `Town` value."""
from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

TOWNS_DIR = Path(__file__).parent / "towns"


class TownError(ValueError):
    """A town that does not exist, does not build, or lacks what a command needs."""


@dataclass(frozen=True)
class TownSource:
    """A built-in town's source folder and its `town.toml`."""

    name: str
    description: str
    folder: Path
    tool: str  # "netconvert" or "netgenerate"
    args: tuple[str, ...]
    style: str = "city"  # how its streets are lined: [streetscape] style (cosim.streetscape.STYLES)
    cyclists: bool = False  # cyclists ride in its traffic: [demand] cyclists

    @staticmethod
    def load(folder: Path) -> "TownSource":
        cfg = tomllib.loads((folder / "town.toml").read_text())
        build = cfg.get("build", {})
        tool = build.get("tool", "netconvert")
        if tool not in ("netconvert", "netgenerate"):
            raise TownError(f"{folder}/town.toml: build.tool must be netconvert or netgenerate, not {tool!r}")
        style = cfg.get("streetscape", {}).get("style", "city")
        cyclists = cfg.get("demand", {}).get("cyclists", False)
        if not isinstance(cyclists, bool):
            raise TownError(f"{folder}/town.toml: demand.cyclists must be true or false, not {cyclists!r}")
        return TownSource(cfg["name"], cfg.get("description", ""), folder, tool, tuple(build.get("args", [])), style,
                          cyclists)


@dataclass(frozen=True)
class Town:
    """A runnable SUMO network: a net file plus additional files (landmarks)."""

    name: str
    net_file: Path
    additional_files: tuple[Path, ...] = field(default_factory=tuple)
    sumocfg: Path | None = None
    description: str = ""
    style: str = "city"  # how its streets are lined (cosim.streetscape.STYLES)
    building_file: Path | None = None  # polygons with the net's buildings (an OSM import's polyconvert output)
    cyclists: bool | None = None  # cyclists ride in its traffic; None: where the net has bike lanes


def list_town_names() -> list[str]:
    return sorted(p.name for p in TOWNS_DIR.iterdir() if (p / "town.toml").is_file())


def expand_towns(items) -> tuple[str, ...]:
    """Town names with two shorthands expanded: `six` (the built-in towns) and `gen:A-B` (generated
    towns A to B, both included)."""
    out: list[str] = []
    for item in items:
        rng = re.fullmatch(r"gen:(\d+)-(\d+)", item)
        if item == "six":
            out += list_town_names()
        elif rng:
            a, b = int(rng.group(1)), int(rng.group(2))
            if b < a:
                raise TownError(f"{item}: the range's end is below its start")
            out += [f"gen:{s}" for s in range(a, b + 1)]
        else:
            out.append(item)
    return tuple(dict.fromkeys(out))


def check_town_names(names, error: type[Exception] = TownError, where: str = "") -> None:
    """Raise `error` naming the first of `names` that is neither a built-in town nor a generated one
    (`gen:SEED[:KIND]`); imported towns are checked where they are loaded."""
    from sumo_scenarios.generate import parse_name

    known = list_town_names()
    for name in names:
        try:
            if name in known or parse_name(name) is not None:
                continue
        except TownError as e:
            raise error(f"{where}{e}") from None
        raise error(f"{where}unknown town {name!r}; known: {', '.join(known)}, or gen:SEED[:KIND] for a generated one")


def town_source(name: str) -> TownSource:
    folder = TOWNS_DIR / name
    if not (folder / "town.toml").is_file():
        raise TownError(f"unknown town {name!r}; known towns: {', '.join(list_town_names())} "
                        "(or pass --net FILE.net.xml [--additional FILE.add.xml])")
    return TownSource.load(folder)


def resolve_town(name: str | None = None, net: str | Path | None = None,
                 additional: tuple[str | Path, ...] | list = (), cache_dir: Path | None = None) -> Town:
    """A built-in town by name (built into the cache on first use), a generated one (`gen:SEED` or
    `gen:SEED:KIND`, `sumo_scenarios.generate`), an imported one, or a user's own net."""
    if net is not None:
        net_path = Path(net)
        if not net_path.is_file():
            raise TownError(f"net file not found: {net_path}")
        adds = tuple(Path(a) for a in additional)
        for a in adds:
            if not a.is_file():
                raise TownError(f"additional file not found: {a}")
        stem = net_path.name.split(".net.xml")[0]
        return Town(name or stem, net_path, adds, None, f"user net {net_path}")
    if name is None:
        raise TownError("give a town name or --net FILE.net.xml")
    from sumo_scenarios.build import build_town
    from sumo_scenarios.generate import generate_town, parse_name

    generated = parse_name(name)
    if generated is not None:
        return generate_town(*generated, cache_dir=cache_dir)
    if name not in list_town_names():  # a town imported from OpenStreetMap into the cache
        from sumo_scenarios.osm_import import load_osm_town, osm_towns

        imported = osm_towns(cache_dir)
        if name in imported:
            return load_osm_town(imported[name])
    return build_town(town_source(name), cache_dir=cache_dir)
