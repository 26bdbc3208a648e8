"""Real SUMO networks from the installed eclipse-sumo wheel (located at run time, nothing copied in)."""
import collections
from pathlib import Path

import pytest
import sumo

from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig
from cosim.transport import InProcTransport
from lego_drive.agents import make_agent
from scenario_suite.cli import main
from scenario_suite.batch import run_suite
from scenario_suite.suite import SuiteError, load_suite, summarise

GAME = Path(sumo.SUMO_HOME) / "tools" / "game"
NETS = {"ingolstadt": GAME / "fkk_in" / "ingolstadt.net.xml.gz", "braunschweig": GAME / "fokr_bs_demo" / "fokr_bs.net.xml.gz",
        "berlin-a10": GAME / "A10KW" / "osm.net.xml", "drt": GAME / "DRT" / "osm.net.xml"}


@pytest.mark.sim
def test_the_oracle_drives_the_wheel_nets(tmp_path):
    """20 seeded episodes of groundable commands per net: >= 85 % each, no error termination."""
    suite = load_suite("suites/real_nets_oracle.toml")
    results = run_suite(suite, tmp_path, workers=2, progress=False)
    by = collections.defaultdict(list)
    for r in results:
        by[r["town"]].append(r)
    assert set(by) == set(NETS) and all(len(v) == 20 for v in by.values())
    s = summarise(results)
    assert s["errors"] == 0, [r["error"] for r in results if r["error"]]
    for net, rs in by.items():
        assert sum(r["success"] for r in rs) / len(rs) >= 0.85, (net, [(r["command"], r["termination"]) for r in rs])
    assert s["collisions"] == 0


@pytest.mark.sim
@pytest.mark.parametrize("name", sorted(NETS))
def test_render_writes_a_frame_on_each_net(name, tmp_path):
    import cv2

    out = tmp_path / f"{name}.png"
    assert main(["render", "--net", str(NETS[name]), "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img.shape == (480, 640, 3) and img.std() > 5.0


def test_a_missing_landmark_says_which_and_in_which_net():
    r = run_episode(EpisodeConfig(net=str(NETS["ingolstadt"]), command="Park in the parking area"),
                    InProcTransport(make_agent("oracle"))).to_dict()
    assert r["termination"] == "step_ungroundable"  # what a net cannot offer is no error
    assert "no parking areas" in r["error"] and "ingolstadt.net.xml.gz" in r["error"]


def test_suite_nets_are_validated(tmp_path):
    base = 'name = "x"\ncommands = ["Keep the lane"]\n'
    cases = {'[[nets]]\nfile = "missing.net.xml"\n': "file not found",
             '[[nets]]\nfile = "sumo:tools/game/A10KW/osm.net.xml"\nlanes = 3\n': "unknown key 'lanes'",
             '[[nets]]\nadditional = []\n': "give file = ",
             '[[nets]]\nfile = "sumo:tools/game/A10KW/osm.net.xml"\n[[nets]]\nfile = "sumo:tools/game/DRT/osm.net.xml"\n':
                 "two places are called 'osm.net.xml'",
             "": "give towns"}
    for body, msg in cases.items():
        f = tmp_path / "s.toml"
        f.write_text(base + body)
        with pytest.raises(SuiteError, match=msg):
            load_suite(f)


@pytest.mark.sim
def test_towns_list_shows_what_a_net_offers(capsys):
    import json

    assert main(["towns", "list", "--net", str(NETS["drt"]), "--additional", str(GAME / "DRT" / "drtstops.xml"),
                 "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["edges"] > 8000 and row["bus_stops"] == 8 and row["commands"]["stop_bus_stop"] == 8
    assert row["commands"]["park_area"] == 0 and row["commands"]["turn_left"] > 0
    assert main(["towns", "list", "--net", str(NETS["ingolstadt"])]) == 0
    out = capsys.readouterr().out
    assert "cannot ground: stop_bus_stop, park_area, park_behind" in out


@pytest.mark.training
def test_a_small_dataset_made_on_a_real_net_passes_its_check(tmp_path, capsys):
    # the nets above are held out for the test split (no dataset draws them): the wheel's 3D Braunschweig demo
    out = tmp_path / "bs3d"
    assert main(["dataset", "make", "--out", str(out), "--net", str(GAME / "bs3d" / "bs.net.xml"),
                 "--train", "16", "--val", "4", "--workers", "2", "--quiet"]) == 0
    assert main(["dataset", "check", str(out), "--quiet"]) == 0
    assert "0 bad records" in capsys.readouterr().out
    import json

    recs = [json.loads(x) for x in (out / "train" / "index.jsonl").read_text().splitlines()]
    assert len(recs) == 16 and {r["town"] for r in recs} == {"bs"}


@pytest.mark.sim
def test_an_osm_extract_imports_byte_identically_and_drives(tmp_path, monkeypatch, capsys):
    """The wheel's spreewaldring.osm (a racing circuit: its car roads offer lane keeping, going
    straight and two bus stops) through `towns import-osm`, twice; then 20 oracle episodes."""
    import hashlib

    monkeypatch.setenv("LEGO_DRIVE_CACHE", str(tmp_path / "cache"))
    osm = GAME / "racing" / "spreewaldring.osm"
    assert main(["towns", "import-osm", str(osm), "--name", "spreewald"]) == 0
    folder = tmp_path / "cache" / "osm" / "spreewald"

    def digests():
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}

    first = digests()
    assert main(["towns", "import-osm", str(osm), "--name", "spreewald", "--force"]) == 0
    assert digests() == first and {"spreewald.net.xml", "spreewald.sumocfg", "town.json"} <= set(first)
    assert main(["towns", "list"]) == 0 and "spreewald" in capsys.readouterr().out
    assert main(["render", "--town", "spreewald", "--out", str(tmp_path / "f.png")]) == 0
    from cosim.episode import TownAssets

    assets = TownAssets.load("spreewald")
    assert len(assets.netmap.bus_stops) == 2
    cmds = ["Keep the lane", "Go straight at the intersection", "Stop at the bus stop"]
    results = [run_episode(EpisodeConfig(town="spreewald", command=cmds[i % 3], seed=i),
                           InProcTransport(make_agent("oracle")), assets).to_dict() for i in range(20)]
    assert not [r["error"] for r in results if r["termination"] == "error"]
    assert sum(r["success"] for r in results) >= 17, [(r["command"], r["termination"]) for r in results]
    # a one-net suite on the imported town's files
    suite_file = tmp_path / "one.toml"
    suite_file.write_text(f'name = "one-net"\ncommands = ["Keep the lane", "Stop at the bus stop"]\nseeds = [0]\n'
                          f'[[nets]]\nname = "spreewald"\nfile = "{folder / "spreewald.net.xml"}"\n'
                          f'additional = ["{folder / "spreewald.stops.add.xml"}"]\n')
    s = summarise(run_suite(load_suite(suite_file), tmp_path / "suite", workers=1, progress=False))
    assert s["episodes"] == 2 and s["errors"] == 0 and s["success_rate"] == 1.0
    capsys.readouterr()
    assert main(["towns", "import-osm", str(osm), "--name", "grid"]) == 2
    assert "built-in town" in capsys.readouterr().err


@pytest.mark.sim
def test_left_hand_traffic(tmp_path):
    """The grid converted to left-hand traffic: lane 0 is the kerb lane on the driver's left, so "the
    left lane" is a lower index, parking lies left of its lane, and the oracle still drives it."""
    import subprocess


    from scenario_suite.suite import Suite
    from lego_protocol import geometry as geo
    from sumo_scenarios.netmap import load_netmap
    from sumo_scenarios.towns import resolve_town

    grid = resolve_town("grid", None, ())
    lh = tmp_path / "grid-lh.net.xml"
    subprocess.run([str(Path(sumo.SUMO_HOME) / "bin" / "netconvert"), "-s", str(grid.net_file), "--lefthand", "true",
                    "-o", str(lh), "--no-warnings"], check=True, capture_output=True)
    adds = tuple(str(a) for a in grid.additional_files)
    nm = load_netmap(resolve_town(None, str(lh), adds))
    assert nm.lefthand and nm.left_index_step == -1 and not load_netmap(grid).lefthand
    pa = next(iter(nm.parking_areas.values()))
    ln = nm.lanes[pa.lane]
    _, d = geo.project(ln.shape, nm.parking_polygon(pa))
    assert (d > 0).all()  # the bays lie left of their lane
    suite = Suite(name="lh", towns=[], commands=["Switch to the left lane", "Switch to the right lane",
                                                 "Park in the parking area", "Turn left at the next intersection"],
                  seeds=[0, 1], nets=[{"file": str(lh), "name": "grid-lh", "additional": list(adds)}])
    results = run_suite(suite, tmp_path / "run", workers=2, progress=False)
    assert all(r["success"] for r in results), [(r["command"], r["termination"], r["error"]) for r in results]
    for r in results:
        if r["command_kind"] in ("lane_left", "lane_right"):
            spawn, goal = nm.lanes[r["spawn"]["lane"]], nm.lanes[r["goal"]["lane"]]
            step = -1 if r["command_kind"] == "lane_left" else 1
            assert goal.index - spawn.index == step
            _, d = geo.project(spawn.shape, [(r["goal"]["x_m"], r["goal"]["y_m"])])
            assert (d[0] > 0) == (r["command_kind"] == "lane_left")


def test_elevation_is_read_and_dropped(tmp_path):
    """A net with z in every shape and junction (none in the wheel has elevation) maps to the same
    plane geometry as the flat one."""
    import re

    import numpy as np

    from sumo_scenarios.netmap import load_netmap
    from sumo_scenarios.towns import resolve_town

    grid = resolve_town("grid", None, ())

    def with_z(m):
        return 'shape="' + " ".join(f"{p},{0.02 * float(p.split(',')[0]):.2f}" for p in m.group(1).split()) + '"'

    text = re.sub(r'shape="([^"]*)"', with_z, Path(grid.net_file).read_text())
    elev = tmp_path / "grid-z.net.xml"
    elev.write_text(re.sub(r'(<junction [^>]*?y="[-0-9.]+")', r'\1 z="3.00"', text))
    flat, hilly = load_netmap(grid), load_netmap(resolve_town(None, str(elev), ()))
    assert flat.lanes.keys() == hilly.lanes.keys()
    assert all(np.allclose(flat.lanes[k].shape, hilly.lanes[k].shape) for k in flat.lanes)
    r = run_episode(EpisodeConfig(net=str(elev), additional=tuple(map(str, grid.additional_files)),
                                  command="Switch to the left lane", seed=1), InProcTransport(make_agent("oracle"))).to_dict()
    assert r["success"], (r["termination"], r["error"])
