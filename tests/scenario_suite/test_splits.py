"""The dev and test splits: what each may hold, that results record theirs, and that they are never compared."""
import json

import pytest

from lego_protocol.commands import parse_steps
from cosim.scenario import offered
from scenario_suite.batch import run_suite
from scenario_suite.cli import main
from scenario_suite.regression import compare_runs
from scenario_suite.splits import TEST_SEED_MIN, is_test_net
from scenario_suite.suite import SuiteError, load_suite
from sumo_scenarios.netmap import load_netmap
from sumo_scenarios.towns import resolve_town


def _suite(tmp_path, body: str, name: str = "s.toml"):
    f = tmp_path / name
    f.write_text('name = "s"\ncommands = ["Keep the lane"]\n' + body)
    return f


@pytest.mark.parametrize("body, message", [
    ('towns = ["grid"]\nseeds = [10000]\n', "is a test seed"),
    ('split = "dev"\n[[nets]]\nname = "a10"\nfile = "sumo:tools/game/A10KW/osm.net.xml"\n', "held out for the test"),
    ('split = "test"\ntowns = ["grid"]\nseeds = [3]\n', "is a dev seed"),
    ('split = "holdout"\ntowns = ["grid"]\n', "split = 'holdout'"),
    ('towns = ["grid"]\ndesign = "latin"\n', "design = 'latin'"),
    ('towns = ["grid"]\ntrack = "lidar"\n', "track = 'lidar'"),
    ('towns = ["grid"]\ntrack = "sensors"\n', "reads the privileged track"),
    ('towns = ["grid"]\n[town_commands]\nsuburb = ["Keep the lane"]\n', "not one of the suite's towns"),
    ('towns = ["grid"]\n[town_commands]\ngrid = ["Take me home"]\n', "has no steps to judge it against"),
    ('[[nets]]\nosm = "sumo:tools/game/racing/spreewaldring.osm"\n', "takes a name"),
])
def test_a_suite_that_mixes_splits_or_cannot_be_judged_is_refused(tmp_path, body, message):
    with pytest.raises(SuiteError, match=message):
        load_suite(_suite(tmp_path, body))


def test_the_library_benchmarks_hold_what_their_split_allows_and_every_place_grounds_its_commands():
    dev, test = load_suite("dev"), load_suite("test")
    assert dev.split == "dev" and test.split == "test"
    assert all(s < TEST_SEED_MIN for s in dev.seeds) and all(s >= TEST_SEED_MIN for s in test.seeds)
    assert not dev.nets and {n["name"] for n in test.nets} >= {"ingolstadt", "braunschweig", "berlin-a10", "drt",
                                                               "spreewaldring"}
    assert all(is_test_net(n.get("osm") or n["file"]) for n in test.nets)
    eps = test.episodes()
    assert len({e[0] for e in eps}) == len(eps)
    # each (place, command) meets every look once; the traffic turns too
    looks = {}
    for eid, cfg in eps:
        looks.setdefault((cfg.town, cfg.command), set()).add(cfg.weather)
    assert all(v == set(test.weather) for v in looks.values())
    assert {cfg.traffic for _, cfg in eps if cfg.weather == "night"} == set(test.traffic)
    for name, net, adds, cmds in dev.places():  # a command a town cannot ground would fail every agent
        have = offered(load_netmap(resolve_town(name)))
        for c in cmds:
            (step,) = parse_steps(c)
            key = f"{step.kind}:{step.target}" if step.kind in ("stop_at", "slow_at") else step.kind
            assert have.get(key, 0) > 0, (name, c)


def test_results_record_their_split_and_runs_of_two_splits_are_not_compared(tmp_path, capsys):
    for split, seed in (("dev", 1), ("test", 10001)):
        f = _suite(tmp_path, f'split = "{split}"\ntowns = ["village"]\nseeds = [{seed}]\nmax_sim_s = 20.0\n',
                   f"{split}.toml")
        assert main(["suite", "run", str(f), "--out", str(tmp_path / split), "--quiet", "--no-monitor"]) == 0
        out = capsys.readouterr().out
        assert f"## {split} split: oracle, track privileged" in out and "| kind \\ look |" in out
        assert (tmp_path / split / "tables.md").read_text().startswith("# s")
        (r,) = [json.loads(x) for x in (tmp_path / split / "results.jsonl").read_text().splitlines()]
        assert r["split"] == split and r["track"] == "privileged" and r["judged_against"] == "scenario"
        assert json.loads((tmp_path / split / "summary.json").read_text())["split"] == split
    with pytest.raises(ValueError, match="is a test run and .* a dev run"):
        compare_runs(tmp_path / "test", tmp_path / "dev")
    assert main(["suite", "compare", str(tmp_path / "test"), str(tmp_path / "dev")]) == 2
    assert "not comparable" in capsys.readouterr().err
    assert compare_runs(tmp_path / "dev", tmp_path / "dev")["regressions"] == []


def test_seeds_from_the_command_line_may_not_reach_into_the_test_split(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["suite", "run", "dev", "--seeds", "10000", "--out", str(out), "--quiet"]) == 2
    assert "is a test seed" in capsys.readouterr().err and not out.exists()


def test_no_dataset_draws_a_test_net(tmp_path, capsys):
    import sumo

    net = f"{sumo.SUMO_HOME}/tools/game/A10KW/osm.net.xml"
    out = tmp_path / "ds"
    assert main(["dataset", "make", "--net", net, "--out", str(out), "--train", "4", "--val", "2", "--quiet"]) == 2
    assert "held out for the test split" in capsys.readouterr().err and not out.exists()


@pytest.mark.sim
def test_an_osm_entry_is_imported_when_the_suite_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGO_DRIVE_CACHE", str(tmp_path / "cache"))  # the import lands in this cache
    f = _suite(tmp_path, 'split = "test"\nseeds = [0]\nmax_sim_s = 15.0\n[[nets]]\nname = "spreewaldring"\n'
                         'osm = "sumo:tools/game/racing/spreewaldring.osm"\n', "osm.toml")
    suite = load_suite(f)
    assert suite.nets[0]["file"] == ""  # loading writes nothing
    (r,) = run_suite(suite, tmp_path / "run", progress=False, monitor=False)
    assert r["town"] == "spreewaldring" and r["termination"] != "error" and r["split"] == "test"
    assert (tmp_path / "cache" / "osm" / "spreewaldring" / "spreewaldring.net.xml").is_file()
