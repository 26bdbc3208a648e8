import hashlib

import pytest

from sumo_scenarios import TownError, list_town_names, resolve_town
from sumo_scenarios.build import build_town
from sumo_scenarios.netmap import load_netmap
from sumo_scenarios.towns import TownSource, town_source

SIX = ["arterial", "downtown", "grid", "highway", "suburb", "village"]


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_six_towns_are_listed():
    assert list_town_names() == SIX


@pytest.mark.slow
@pytest.mark.parametrize("name", SIX)
def test_build_is_byte_identical_across_caches(name, tmp_path):
    a = build_town(town_source(name), cache_dir=tmp_path / "a")
    b = build_town(town_source(name), cache_dir=tmp_path / "b", force=True)
    assert a.net_file.read_bytes() == b.net_file.read_bytes()
    assert digest(a.sumocfg) == digest(b.sumocfg)
    assert "generated on" not in a.net_file.read_text()[:500]


@pytest.mark.parametrize("name", SIX)
def test_each_town_has_the_landmarks_commands_need(name):
    nm = load_netmap(resolve_town(name))
    assert len(nm.bus_stops) >= 2
    assert len(nm.parking_areas) >= 2
    kinds = {p.type for p in nm.pois.values()}
    assert {"food_stall", "gas_station", "cafe"} <= kinds


def test_town_kinds_differ_as_designed():
    nets = {n: load_netmap(resolve_town(n)) for n in SIX}
    assert len(nets["grid"].tl_junctions) >= 9  # signalised grid
    assert len(nets["arterial"].tl_junctions) == 3
    assert max(len(nets["arterial"].car_lanes_of_edge(e)) for e in nets["arterial"].edges_lanes) == 3  # pockets
    assert max(len(nets["highway"].car_lanes_of_edge(e)) for e in nets["highway"].edges_lanes) == 3
    assert "RE_RN" in nets["suburb"].edges_lanes  # roundabout
    assert max(l.length_m for l in nets["village"].lanes.values()) > 650  # the bridge
    sidewalks = [l for l in nets["downtown"].lanes.values() if l.function == "normal" and not l.allows_car]
    crossings = [l for l in nets["downtown"].lanes.values() if l.function == "crossing"]
    assert sidewalks and crossings


def test_unknown_town_is_a_clear_error():
    with pytest.raises(TownError, match="unknown town 'atlantis'.*known towns"):
        resolve_town("atlantis")


def test_missing_user_net_is_a_clear_error(tmp_path):
    with pytest.raises(TownError, match="net file not found"):
        resolve_town(net=tmp_path / "nope.net.xml")


def test_broken_source_fails_with_the_tool_message(tmp_path):
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "town.toml").write_text('name = "broken"\n[build]\ntool = "netconvert"\n')
    (folder / "x.nod.xml").write_text("<nodes><node id='a' x='0' y='0'/></nodes>")
    (folder / "x.edg.xml").write_text("<edges><edge id='e' from='a' to='missing'/></edges>")
    with pytest.raises(TownError, match="netconvert failed"):
        build_town(TownSource.load(folder), cache_dir=tmp_path / "cache")


def test_landmark_on_a_missing_lane_is_rejected(tmp_path):
    import shutil

    folder = tmp_path / "village2"
    shutil.copytree(town_source("village").folder, folder)
    (folder / "town.toml").write_text((folder / "town.toml").read_text().replace('"village"', '"village2"'))
    (folder / "bad.add.xml").write_text('<additional><busStop id="b" lane="nowhere_0" startPos="1" endPos="5"/></additional>')
    with pytest.raises(TownError, match="nowhere_0"):
        build_town(TownSource.load(folder), cache_dir=tmp_path / "cache")


def test_a_foreign_gzipped_net_loads(tmp_path):
    import gzip

    src = resolve_town("village")
    gz = tmp_path / "mine.net.xml.gz"
    gz.write_bytes(gzip.compress(src.net_file.read_bytes()))
    town = resolve_town(net=gz)
    nm = load_netmap(town)
    assert town.name == "mine" and len(nm.lanes) > 10 and not nm.bus_stops
