"""Procedurally generated towns: a seed (and a kind) in, a runnable town out, byte-identical per seed.

`gen:7` is town seed 7 of the kind its seed picks (`KINDS[seed % 4]`); `gen:7:spider` names the
kind. netgenerate draws the streets (an irregular grid, a spider net, a random net, or an
arterial with side streets and left-turn pockets: lanes, lengths, speeds, junction control and
perturbation drawn from the seed), with sidewalks and crossings on every street up to 50 km/h;
then none, 15 % or 30 % of the two-way streets of a grid, spider or random net are made one-way
(`one_way_streets`: netconvert drops one direction wherever every junction still reaches every
other); then the landmarks are placed by rule on the built net (`place_landmarks`): bus stops and
parking areas mid-block on the kerb lane of streets long enough to hold them, the food stalls,
gas stations and cafes beside others. Built into the cache like the built-in towns and reused.
"""
from __future__ import annotations

import hashlib
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sumo_scenarios.towns import Town, TownError

KINDS = ("grid", "spider", "random", "arterial")
GENERATOR_FORMAT = 1  # bump when what a seed draws changes: every generated town is rebuilt
NAME = re.compile(r"^gen:(\d{1,6})(?::([a-z]+))?$")
URBAN_MAX_MPS = 13.9  # streets this fast or slower are lined and get sidewalks
LANDMARKS = {"bus_stop": 3, "parking_area": 3, "food_stall": 2, "gas_station": 2, "cafe": 2}
BAY_END_CLEAR_M = 25.0  # a bus stop or parking area keeps this far from either end of its street
ONE_WAY_SHARES = (0.0, 0.15, 0.3)  # drawn per town (not arterials): the share of two-way streets made one-way
LOT_M = 10.0  # a parking lot's length: a car swerves into one behind which one lot is free (cosim.annotate)
# how far beside its street's kerb lane a POI's centre stands: the gas station's forecourt is 10 m deep
POI_SETBACK_M = {"food_stall": (8.0, 12.0), "gas_station": (13.0, 17.0), "cafe": (10.0, 14.0)}


@dataclass(frozen=True)
class GeneratedSource:
    """What a seed draws: netgenerate's arguments and how the town looks."""

    name: str  # gen:SEED:KIND
    seed: int
    kind: str
    description: str
    args: tuple[str, ...]
    style: str
    cyclists: bool
    one_way_share: float = 0.0  # of the two-way streets, made one-way after netgenerate (`one_way_streets`)


def _kind(seed: int, kind: str | None, where: str = "") -> str:
    """`kind`, or the seed's own when it names none; TownError for an unknown one."""
    kind = kind or KINDS[seed % len(KINDS)]
    if kind not in KINDS:
        raise TownError(f"unknown generated town kind {kind!r}{where}; kinds: {', '.join(KINDS)}")
    return kind


def parse_name(name: str) -> tuple[int, str] | None:
    """(seed, kind) of a generated town's name, None for any other name; TownError for a bad kind."""
    m = NAME.match(name)
    if not m:
        return None
    seed = int(m.group(1))
    return seed, _kind(seed, m.group(2), f" in {name!r}")


def generated_source(seed: int, kind: str | None = None) -> GeneratedSource:
    """The recipe seed `seed` draws for `kind` (default: the seed's own kind)."""
    if seed < 0:
        raise TownError(f"a generated town's seed is a non-negative integer, not {seed}")
    kind = _kind(seed, kind)
    rng = np.random.default_rng([GENERATOR_FORMAT, seed, KINDS.index(kind)])
    args, what = _DRAW[kind](rng)
    control = "traffic_light" if rng.random() < 0.5 else "priority"
    speed = float(rng.choice([11.11, 13.89]))
    common = ["--seed", str(seed), f"--default.speed={speed}", f"--default.junctions.type={control}",
              "--no-turnarounds=true", "--junctions.corner-detail=5", "--sidewalks.guess=true",
              "--crossings.guess=true", "--roundabouts.guess=true"]
    style = str(rng.choice(["city", "suburb", "village"]))
    cyclists = bool(rng.random() < 0.5)
    # an arterial keeps its two-way pockets; the other kinds make some streets one-way
    one_way = 0.0 if kind == "arterial" else float(rng.choice(ONE_WAY_SHARES))
    desc = f"generated {kind}: {what}, {control.replace('_', ' ')} junctions, {speed * 3.6:.0f} km/h, {style} streets"
    if one_way:
        desc += f", {one_way:.0%} of the streets one-way"
    return GeneratedSource(f"gen:{seed}:{kind}", seed, kind, desc, tuple(args + common), style, cyclists, one_way)


def _grid(rng) -> tuple[list[str], str]:
    nx, ny = int(rng.integers(3, 6)), int(rng.integers(3, 6))
    lx, ly = float(rng.integers(12, 23) * 10), float(rng.integers(12, 23) * 10)
    lanes = int(rng.integers(1, 3))
    jitter = float(rng.integers(0, 4) * 8)
    args = ["--grid", f"--grid.x-number={nx}", f"--grid.y-number={ny}", f"--grid.x-length={lx}",
            f"--grid.y-length={ly}", f"--default.lanenumber={lanes}", f"--perturb-x={jitter}", f"--perturb-y={jitter}"]
    return args, f"{nx}x{ny} irregular grid, {lx:.0f} x {ly:.0f} m blocks, {lanes} lane(s) per direction"


def _spider(rng) -> tuple[list[str], str]:
    arms, circles = int(rng.integers(4, 7)), int(rng.integers(2, 4))
    radius = float(rng.integers(10, 16) * 10)
    lanes = int(rng.integers(1, 3))
    args = ["--spider", f"--spider.arm-number={arms}", f"--spider.circle-number={circles}",
            f"--spider.space-radius={radius}", f"--default.lanenumber={lanes}"]
    if rng.random() < 0.5:
        args.append("--spider.omit-center=true")
    return args, f"spider net, {arms} arms x {circles} rings {radius:.0f} m apart, {lanes} lane(s) per direction"


def _random(rng) -> tuple[list[str], str]:
    iterations = int(rng.integers(25, 60))
    lanes = int(rng.integers(1, 3))
    args = ["--rand", f"--rand.iterations={iterations}", "--rand.min-distance=110", "--rand.max-distance=230",
            "--rand.min-angle=60", "--rand.connectivity=0.95", f"--default.lanenumber={lanes}", "--random-lanenumber"]
    return args, f"random net of {iterations} iterations, 1-{lanes} lane(s) per direction"


def _arterial(rng) -> tuple[list[str], str]:
    blocks = int(rng.integers(4, 7))
    lx, ly = float(rng.integers(15, 26) * 10), float(rng.integers(12, 20) * 10)
    lanes = int(rng.integers(2, 4))
    args = ["--grid", f"--grid.x-number={blocks}", "--grid.y-number=2", f"--grid.x-length={lx}",
            f"--grid.y-length={ly}", f"--grid.attach-length={ly}", f"--default.lanenumber={lanes}",
            "--random-lanenumber", "--turn-lanes=1", "--turn-lanes.length=60"]
    return args, f"arterial of {blocks} blocks, 1-{lanes} lanes, left-turn pockets, side streets"


_DRAW = {"grid": _grid, "spider": _spider, "random": _random, "arterial": _arterial}


def _digest(src: GeneratedSource) -> str:
    from sumo_scenarios.build import sumo_version

    h = hashlib.sha256(f"gen={GENERATOR_FORMAT};args={src.args!r};landmarks={LANDMARKS!r};lot={LOT_M};"
                       f"poi={POI_SETBACK_M!r};one_way={src.one_way_share}".encode())
    h.update(sumo_version().encode())
    return h.hexdigest()[:16]


def generate_town(seed: int, kind: str | None = None, cache_dir: Path | None = None, force: bool = False) -> Town:
    """Build (or reuse) generated town `seed` of `kind` in the cache and return it."""
    from sumo_scenarios.build import (_check_landmark_lanes, _normalise_header, _sumocfg, build_folder,
                                      default_cache_dir, sumo_binary)

    src = generated_source(seed, kind)
    digest = _digest(src)
    root = (cache_dir or default_cache_dir()) / "towns"
    stem = f"gen{seed}-{src.kind}"
    out_dir = root / f"{stem}-{digest}"
    town = Town(src.name, out_dir / f"{stem}.net.xml", (out_dir / "landmarks.add.xml",), out_dir / f"{stem}.sumocfg",
                src.description, src.style, cyclists=src.cyclists)
    if out_dir.is_dir() and town.net_file.is_file() and not force:
        return town

    def fill(tmp: Path) -> None:
        net = tmp / town.net_file.name
        cmd = [str(sumo_binary("netgenerate")), *src.args, "-o", str(net), "--no-warnings", "true"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0 or not net.is_file():
            raise TownError(f"netgenerate failed for {src.name}:\n{proc.stderr.strip()[-2000:]}")
        if src.one_way_share:
            drop = one_way_streets(net, src.one_way_share, np.random.default_rng([GENERATOR_FORMAT, seed, 11]))
            _one_way(net, drop, src)
        net.write_text(_normalise_header(net.read_text(), digest, "netgenerate"))
        adds = tmp / "landmarks.add.xml"
        adds.write_text(landmarks_xml(net, np.random.default_rng([GENERATOR_FORMAT, seed, 7])))
        (tmp / town.sumocfg.name).write_text(_sumocfg(net.name, [adds.name]))
        _check_landmark_lanes(net, [adds])
    build_folder(out_dir, fill, force)
    return town


def one_way_streets(net_file: Path, share: float, rng: np.random.Generator) -> list[str]:
    """The edges whose removal makes `share` of the net's two-way streets one-way: streets drawn by
    `rng`, the direction too, each removal kept only if every junction still reaches every other."""
    import xml.etree.ElementTree as ET

    edges = {e.get("id"): (e.get("from"), e.get("to")) for e in ET.parse(net_file).getroot().findall("edge")
             if e.get("function") is None}
    by_ends = {ends: eid for eid, ends in edges.items()}
    pairs = sorted({tuple(sorted((eid, by_ends[(b, a)]))) for eid, (a, b) in edges.items() if (b, a) in by_ends})
    kept = set(edges)
    drop: list[str] = []
    for i in rng.permutation(len(pairs))[:int(round(share * len(pairs)))]:
        gone = pairs[i][int(rng.integers(2))]
        if _strongly_connected([edges[e] for e in kept - {gone}]):
            kept.discard(gone)
            drop.append(gone)
    return sorted(drop)


def _strongly_connected(arcs: list[tuple[str, str]]) -> bool:
    """Whether every junction of `arcs` (from, to) reaches every other."""
    from sumo_scenarios.demand import _reachable

    nodes = {n for arc in arcs for n in arc}
    if not nodes:
        return False
    fwd: dict[str, set[str]] = {}
    back: dict[str, set[str]] = {}
    for a, b in arcs:
        fwd.setdefault(a, set()).add(b)
        back.setdefault(b, set()).add(a)
    start = min(nodes)
    rest = nodes - {start}
    return _reachable(fwd, start) >= rest and _reachable(back, start) >= rest


def _one_way(net: Path, drop: list[str], src: GeneratedSource) -> None:
    """Rebuild `net` without the edges `drop` (netconvert re-guesses the crossings of its junctions)."""
    from sumo_scenarios.build import sumo_binary

    if not drop:
        return
    out = net.with_name("one_way." + net.name)
    keep = [a for a in src.args if a.startswith(("--no-turnarounds", "--junctions.corner-detail", "--sidewalks.guess",
                                                 "--crossings.guess"))]
    cmd = [str(sumo_binary("netconvert")), "-s", str(net), "--remove-edges.explicit", ",".join(drop), *keep,
           "-o", str(out), "--no-warnings", "true"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not out.is_file():
        raise TownError(f"netconvert failed making {src.name}'s one-way streets:\n{proc.stderr.strip()[-2000:]}")
    out.replace(net)


def _kerb_lanes(nm) -> list:
    """The kerb car lane of every urban street, longest streets first (ties by id)."""
    out = []
    for edge, lanes in sorted(nm.edges_lanes.items()):
        if edge.startswith(":"):
            continue
        car = [nm.lanes[l] for l in lanes if nm.lanes[l].allows_car and nm.lanes[l].function == "normal"]
        if car and car[0].speed_mps <= URBAN_MAX_MPS + 0.1:
            out.append(car[0])
    return sorted(out, key=lambda ln: (-round(ln.length_m, 1), ln.id))


def place_landmarks(nm, rng: np.random.Generator) -> list[str]:
    """The landmark elements (SUMO additional XML) placed by rule: each bus stop and parking area on
    its own street's kerb lane, centred, `BAY_END_CLEAR_M` from the ends; each POI beside another
    street, set back from the kerb; streets drawn by `rng` among those long enough."""
    kerb = _kerb_lanes(nm)
    bays = [ln for ln in kerb if ln.length_m >= 2 * BAY_END_CLEAR_M + 30.0]
    order = list(rng.permutation(len(bays)))
    used: set[str] = set()
    out: list[str] = []
    for kind in ("bus_stop", "parking_area"):
        for k in range(LANDMARKS[kind]):
            ln = next((bays[i] for i in order if bays[i].edge_id not in used), None)
            if ln is None:
                break
            used.add(ln.edge_id)
            mid, half = ln.length_m / 2, 15.0 if kind == "bus_stop" else min(30.0, ln.length_m / 2 - BAY_END_CLEAR_M)
            a, b = round(mid - half, 1), round(mid + half, 1)
            if kind == "bus_stop":
                out.append(f'<busStop id="bs{k}_{ln.edge_id}" name="Stop {k + 1}" lane="{ln.id}" startPos="{a}" endPos="{b}"/>')
            else:
                cap = max(int((b - a) // LOT_M), 2)
                out.append(f'<parkingArea id="pa{k}_{ln.edge_id}" lane="{ln.id}" startPos="{a}" endPos="{b}" '
                           f'roadsideCapacity="{cap}"/>')
    sites = [ln for ln in kerb if ln.length_m >= 40.0 and ln.edge_id not in used]
    order = list(rng.permutation(len(sites)))
    side = nm.kerb_sign
    for kind in ("food_stall", "gas_station", "cafe"):
        for k in range(LANDMARKS[kind]):
            ln = next((sites[i] for i in order if sites[i].edge_id not in used), None)
            if ln is None:
                break
            used.add(ln.edge_id)
            pos = round(float(rng.uniform(0.35, 0.65)) * ln.length_m, 1)
            lat = round(side * float(rng.uniform(*POI_SETBACK_M[kind])), 1)
            out.append(f'<poi id="{kind}{k}_{ln.edge_id}" type="{kind}" lane="{ln.id}" pos="{pos}" posLat="{lat}"/>')
    return out


def landmarks_xml(net_file: Path, rng: np.random.Generator) -> str:
    from sumo_scenarios.netmap import load_netmap

    nm = load_netmap(Town("generated", Path(net_file)))
    body = "\n".join(f"    {el}" for el in place_landmarks(nm, rng))
    return ("<!-- Placed by rule by sumo_scenarios.generate: bus stops and parking areas mid-block on kerb lanes, "
            "the POIs beside other streets. -->\n<additional>\n" + body + "\n</additional>\n")
