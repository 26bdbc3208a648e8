"""Generated towns: seeded, byte-identical per seed, every kind buildable with its landmarks, held
out from the dev split above `TEST_GEN_SEED_MIN`."""
import pytest

from sumo_scenarios.generate import KINDS, generate_town, generated_source, parse_name
from sumo_scenarios.netmap import load_netmap
from sumo_scenarios.towns import TownError, check_town_names


def test_names_say_seed_and_kind():
    assert parse_name("gen:7") == (7, KINDS[7 % len(KINDS)])
    assert parse_name("gen:12:spider") == (12, "spider")
    assert parse_name("grid") is None and parse_name("gen:x") is None
    with pytest.raises(TownError, match="unknown generated town kind 'bogus'"):
        parse_name("gen:3:bogus")
    check_town_names(["grid", "gen:3", "gen:4:random"])
    from sumo_scenarios.towns import expand_towns, list_town_names

    assert expand_towns(["six", "gen:2-4", "gen:3"]) == (*list_town_names(), "gen:2", "gen:3", "gen:4")
    with pytest.raises(TownError, match="unknown town 'atlantis'"):
        check_town_names(["atlantis"])


def test_a_seed_gives_the_same_town_byte_for_byte(tmp_path):
    a = generate_town(7, cache_dir=tmp_path / "a")
    b = generate_town(7, cache_dir=tmp_path / "b")
    assert a.net_file.read_bytes() == b.net_file.read_bytes()
    assert [f.read_bytes() for f in a.additional_files] == [f.read_bytes() for f in b.additional_files]
    assert generate_town(7, cache_dir=tmp_path / "a") == a  # cached
    other = generate_town(8, cache_dir=tmp_path / "a")
    assert other.net_file.read_bytes() != a.net_file.read_bytes()
    assert generated_source(7) == generated_source(7) and generated_source(7) != generated_source(7, "spider")


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_builds_with_its_landmarks_sidewalks_and_crossings(tmp_path, kind):
    from cosim.scenario import offered

    town = generate_town(3, kind, cache_dir=tmp_path)
    nm = load_netmap(town)
    assert town.name == f"gen:3:{kind}"
    assert len(nm.bus_stops) == 3 and len(nm.parking_areas) == 3
    assert sorted(p.type for p in nm.pois.values()) == ["cafe", "cafe", "food_stall", "food_stall", "gas_station",
                                                       "gas_station"]
    assert any(ln.is_sidewalk for ln in nm.lanes.values()) and nm.crossings()
    have = offered(nm)
    for k in ("keep_lane", "straight", "stop_bus_stop", "park_area", "stop_crossing", "stop_at:cafe"):
        assert have[k] > 0, (kind, k)
    # each bay lies within its lane, clear of the street's ends
    for bay in list(nm.bus_stops.values()) + list(nm.parking_areas.values()):
        ln = nm.lanes[bay.lane]
        assert 20.0 <= bay.start_m < bay.end_m <= ln.length_m - 20.0


def test_some_towns_have_one_way_streets_and_every_junction_still_reaches_every_other(tmp_path):
    from sumo_scenarios.generate import _strongly_connected

    src = generated_source(8)
    assert src.kind == "grid" and src.one_way_share > 0 and "one-way" in src.description
    assert generated_source(3).one_way_share == 0.0  # an arterial keeps its two-way pockets
    import xml.etree.ElementTree as ET

    town = generate_town(8, cache_dir=tmp_path)
    arcs = [(e.get("from"), e.get("to")) for e in ET.parse(town.net_file).getroot().findall("edge")
            if e.get("function") is None]
    one_way = [a for a in arcs if (a[1], a[0]) not in set(arcs)]
    assert len(one_way) >= 3 and _strongly_connected(arcs)
    assert not _strongly_connected(arcs + [("X", "Y")])  # a junction nothing leads back from
    nm = load_netmap(town)
    assert nm.crossings() and len(nm.parking_areas) == 3


def test_generated_test_towns_are_held_out():
    from scenario_suite.splits import TEST_GEN_SEED_MIN, check_split
    from scenario_suite.suite import Suite

    def suite(split, towns, seeds):
        return Suite(name="s", commands=["Keep the lane"], towns=towns, traffic=["light"], weather=["day"],
                     seeds=seeds, split=split)

    check_split(suite("dev", ["gen:3"], [0]))
    with pytest.raises(ValueError, match="generated test town"):
        check_split(suite("dev", [f"gen:{TEST_GEN_SEED_MIN}"], [0]))
    with pytest.raises(ValueError, match="generated dev town"):
        check_split(suite("test", ["gen:3"], [10_000]))
    check_split(suite("test", [f"gen:{TEST_GEN_SEED_MIN + 1}"], [10_000]))


def test_a_dataset_refuses_a_generated_test_town():
    from scenario_suite.dataset.make import DatasetError, DatasetRequest
    from scenario_suite.splits import TEST_GEN_SEED_MIN

    with pytest.raises(DatasetError, match="held out for the test split"):
        DatasetRequest(towns=("grid", f"gen:{TEST_GEN_SEED_MIN}")).validate()


def test_the_unseen_dev_towns_are_dev_towns_no_dataset_or_curve_trains_on(tmp_path, capsys):
    from scenario_suite.cli import main
    from scenario_suite.curve import CurveError, CurveRequest, check
    from scenario_suite.dataset.make import DatasetError, DatasetRequest
    from scenario_suite.splits import TEST_GEN_SEED_MIN, UNSEEN_DEV_GEN_MIN, check_split, is_unseen_dev_town
    from scenario_suite.suite import load_suite

    assert is_unseen_dev_town(f"gen:{UNSEEN_DEV_GEN_MIN}") and is_unseen_dev_town(f"gen:{TEST_GEN_SEED_MIN - 1}")
    assert not is_unseen_dev_town(f"gen:{UNSEEN_DEV_GEN_MIN - 1}") and not is_unseen_dev_town(f"gen:{TEST_GEN_SEED_MIN}")
    assert not is_unseen_dev_town("grid")
    with pytest.raises(DatasetError, match="a dev town no dataset draws"):
        DatasetRequest(towns=("grid", f"gen:{UNSEEN_DEV_GEN_MIN + 5}")).validate()
    DatasetRequest(towns=("grid", f"gen:{UNSEEN_DEV_GEN_MIN - 1}")).validate()
    out = tmp_path / "ds"
    assert main(["dataset", "make", "--towns", "gen:895-905", "--out", str(out), "--train", "4", "--val", "2",
                 "--quiet"]) == 2
    assert "a dev town no dataset draws" in capsys.readouterr().err and not out.exists()
    with pytest.raises(CurveError, match="at most 900 generated towns"):
        check(CurveRequest(points=(0, UNSEEN_DEV_GEN_MIN + 1)))
    unseen = load_suite("generated_unseen")
    assert unseen.split == "dev" and all(is_unseen_dev_town(t) for t in unseen.towns) and len(unseen.towns) == 12
    check_split(unseen)


def test_only_offered_keeps_the_commands_each_place_grounds(tmp_path):
    from scenario_suite.suite import load_suite

    text = '''name = "offered"
towns = ["suburb", "grid"]
only_offered = true
commands = ["Turn left at the next intersection", "Stop at the bus stop", "Slow down at the cafe"]
'''
    (tmp_path / "s.toml").write_text(text)
    suite = load_suite(tmp_path / "s.toml")
    places = {name: cmds for name, _, _, cmds in suite.places()}
    assert places["suburb"] == ["Stop at the bus stop", "Slow down at the cafe"]  # suburb has no left turn
    assert places["grid"] == ["Turn left at the next intersection", "Stop at the bus stop", "Slow down at the cafe"]
    assert {cfg.town for _, cfg in suite.episodes()} == {"suburb", "grid"}
    (tmp_path / "bad.toml").write_text(text.replace("only_offered = true", 'only_offered = "yes"'))
    with pytest.raises(ValueError, match="only_offered = 'yes': expected true or false"):
        load_suite(tmp_path / "bad.toml")
