"""`lego-drive towns import-osm`: an OpenStreetMap extract made into a town like ours.

netconvert with SUMO's OSM type maps (urban German defaults, sidewalks and crossings guessed,
public-transport stops written as bus stops, parking areas where OSM maps them), polyconvert
for buildings, and the amenities our command kinds name (cafe; fast food -> food stall; fuel
-> gas station) written as POIs in the net's coordinates. The result lives in the cache
(`osm/NAME/`: net, additional files, `.sumocfg`, `town.json`), is listed by `towns list` and
found by name wherever a town is. Every output's "generated on" header (a date and absolute
paths) is replaced by a stable one, so a second import of the same file is byte-identical.
"""
from __future__ import annotations

import gzip
import hashlib
import json
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from sumo_scenarios.build import _HEADER, _sumocfg, default_cache_dir, sumo_binary, sumo_home, sumo_version
from sumo_scenarios.towns import Town, TownError

AMENITY_KIND = {"cafe": "cafe", "fast_food": "food_stall", "fuel": "gas_station"}
NETCONVERT_OPTS = ["--sidewalks.guess", "--crossings.guess", "--geometry.remove", "--roundabouts.guess",
                   "--ramps.guess", "--junctions.join", "--tls.guess-signals", "--tls.discard-simple", "--tls.join",
                   "--output.street-names", "--osm.stop-output.length", "20", "--no-warnings", "true"]


def osm_towns(cache_dir: Path | None = None) -> dict[str, Path]:
    """Imported towns in the cache: name -> folder."""
    root = (cache_dir or default_cache_dir()) / "osm"
    return {p.name: p for p in sorted(root.glob("*")) if (p / "town.json").is_file()} if root.is_dir() else {}


def load_osm_town(folder: Path) -> Town:
    meta = json.loads((folder / "town.json").read_text())
    polys = folder / f"{meta['name']}.poly.xml"
    return Town(meta["name"], folder / meta["net"], tuple(folder / a for a in meta["additional"]),
                folder / meta["sumocfg"], meta["description"], building_file=polys if polys.is_file() else None)


def building_outlines(path: Path) -> list:
    """The outlines ((N, 2) arrays, net coordinates) of the buildings in a polygon file."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise TownError(f"cannot read polygons {path}: {e}") from None
    out = []
    for poly in root.iter("poly"):
        if poly.get("type", "").startswith("building"):
            pts = [tuple(map(float, p.split(",")[:2])) for p in poly.get("shape", "").split()]
            if len(pts) >= 3:
                out.append(np.array(pts))
    return out


def _read_osm(path: Path) -> ET.Element:
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rb") as f:
            root = ET.parse(f).getroot()
    except (ET.ParseError, OSError) as e:
        raise TownError(f"cannot read OSM file {path}: {e}") from None
    if root.tag != "osm":
        raise TownError(f"{path} is not an OpenStreetMap file (root element <{root.tag}>)")
    return root


def amenity_pois(osm: ET.Element) -> list[tuple[str, str, float, float]]:
    """(id, our kind, lon, lat) of every cafe, fast-food place and fuel station, nodes and ways."""
    nodes = {n.get("id"): (float(n.get("lon")), float(n.get("lat"))) for n in osm.iter("node")}
    out = []
    for el in list(osm.iter("node")) + list(osm.iter("way")):
        tags = {t.get("k"): t.get("v") for t in el.iter("tag")}
        kind = AMENITY_KIND.get(tags.get("amenity", ""))
        if kind is None:
            continue
        if el.tag == "node":
            lon, lat = nodes[el.get("id")]
        else:
            pts = [nodes[nd.get("ref")] for nd in el.iter("nd") if nd.get("ref") in nodes]
            if not pts:
                continue
            lon, lat = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
        out.append((f"{el.tag}{el.get('id')}", kind, lon, lat))
    return sorted(out)


def _stable(path: Path, digest: str, tool: str) -> None:
    if not path.is_file():
        return
    text = path.read_text()
    stable = f"<!-- imported by lego-drive with {tool} (SUMO {sumo_version()}) from OSM {digest} -->\n"
    path.write_text(_HEADER.sub(stable, text, count=1))


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise TownError(f"{what} failed:\n{proc.stderr.strip()[-2000:]}")


def import_osm(osm_file: str | Path, name: str, cache_dir: Path | None = None, force: bool = False) -> Town:
    """Convert `osm_file` into the cached town `name` (reused when it exists, unless `force`)."""
    src = Path(osm_file)
    if not src.is_file():
        raise TownError(f"OSM file not found: {src}")
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        raise TownError(f"town name {name!r} must be letters, digits, '-' or '_'")
    from sumo_scenarios import list_town_names

    if name in list_town_names():
        raise TownError(f"{name!r} is a built-in town; choose another name")
    root = (cache_dir or default_cache_dir()) / "osm"
    out = root / name
    if (out / "town.json").is_file() and not force:
        return load_osm_town(out)
    osm = _read_osm(src)
    digest = hashlib.sha256(src.read_bytes()).hexdigest()[:16]
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    try:
        net = tmp / f"{name}.net.xml"
        types = ",".join(str(sumo_home() / "data" / "typemap" / t)
                         for t in ("osmNetconvert.typ.xml", "osmNetconvertUrbanDe.typ.xml"))
        _run([str(sumo_binary("netconvert")), "--osm-files", str(src), "--type-files", types, *NETCONVERT_OPTS,
              "--ptstop-output", str(tmp / f"{name}.stops.add.xml"),
              "--parking-output", str(tmp / f"{name}.parking.add.xml"), "-o", str(net)], "netconvert")
        _run([str(sumo_binary("polyconvert")), "--osm-files", str(src), "--net-file", str(net),
              "--type-file", str(sumo_home() / "data" / "typemap" / "osmPolyconvert.typ.xml"),
              "-o", str(tmp / f"{name}.poly.xml"), "--no-warnings", "true"], "polyconvert")
        for f in tmp.glob("*.xml"):
            _stable(f, digest, f.name.split(".")[-2] if f.name.endswith(".add.xml") else "netconvert")
        import sumolib

        snet = sumolib.net.readNet(str(net))
        lines = ['<?xml version="1.0" encoding="UTF-8"?>', f"<!-- amenities of OSM {digest} as lego-drive POIs -->",
                 "<additional>"]
        for pid, kind, lon, lat in amenity_pois(osm):
            x, y = snet.convertLonLat2XY(lon, lat)
            lines.append(f'    <poi id="{pid}" type="{kind}" x="{x:.2f}" y="{y:.2f}"/>')
        (tmp / f"{name}.pois.add.xml").write_text("\n".join(lines + ["</additional>", ""]))
        adds = sorted(f.name for f in tmp.glob("*.add.xml") if _has_elements(f))
        for f in tmp.glob("*.add.xml"):
            if f.name not in adds:
                f.unlink()
        cfg = f"{name}.sumocfg"
        (tmp / cfg).write_text(_sumocfg(net.name, adds + [f"{name}.poly.xml"]))
        (tmp / "town.json").write_text(json.dumps({"name": name, "net": net.name, "additional": adds,
                                                   "sumocfg": cfg, "source_sha256": digest,
                                                   "description": f"imported from {src.name}"}, indent=2) + "\n")
        if out.exists():
            shutil.rmtree(out)
        tmp.chmod(0o755)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return load_osm_town(out)


def _has_elements(path: Path) -> bool:
    try:
        return len(ET.parse(path).getroot()) > 0
    except ET.ParseError:
        return False
