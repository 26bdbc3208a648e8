"""`lego-drive model curve`: bad requests refused before anything is written; each point's model
measured on held-out suites, written as JSON, a table and a plot, and kept when the run resumes."""
import json
import shutil

import pytest

from scenario_suite.cli import main
from scenario_suite.curve import CurveError, CurveRequest, check, point_recipe, run_curve
from scenario_suite.model_recipe import RECIPES

HELD_OUT = """name = "tiny_test"
split = "test"
agent = "oracle"
transport = "inproc"
towns = ["grid"]
commands = ["Keep the lane"]
traffic = ["light"]
weather = ["day"]
seeds = [10000]
max_sim_s = 40.0
"""


def test_bad_requests_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(CurveError, match="counts of generated towns"):
        check(CurveRequest(points=(0, -3)))
    with pytest.raises(CurveError, match="dev suite"):
        check(CurveRequest(points=(0,), suites=("dev",)))
    with pytest.raises(CurveError, match="unknown recipe"):
        check(CurveRequest(points=(0,), recipe="huge"))
    for argv in (["--points", "0,x"], ["--suites", "smoke"], ["--suites", "nosuchsuite"]):
        assert main(["model", "curve", "--out", str(tmp_path / "c"), *argv]) == 2
    assert not (tmp_path / "c").exists()
    rc = point_recipe(RECIPES["shipped"], 3)
    assert rc.towns[-3:] == ("gen:0", "gen:1", "gen:2") and len(rc.towns) == 9 and rc.train == RECIPES["shipped"].train


@pytest.mark.sim
def test_each_point_is_measured_held_out_and_kept_on_resume(tmp_path, monkeypatch):
    import scenario_suite.model_recipe as mr
    from lego_drive.train import SHIPPED_DIR

    suite = tmp_path / "tiny_test.toml"
    suite.write_text(HELD_OUT)
    made = []

    def trained(out, rc, progress=True, run_dev=True, run_test=True):  # the shipped checkpoint stands in
        assert not run_dev and not run_test  # the curve measures its own suites
        made.append(rc.towns)
        (out / "e2e").mkdir(parents=True)
        shutil.copy(SHIPPED_DIR / "lego_drive_e2e.pt", out / "e2e" / "checkpoint.pt")
        card = {"dataset_hash": f"h{len(rc.towns)}", "train_seconds": {"goal": 1.0, "e2e": 1.0},
                "offline": {"sr_3m": 0.5}, "checkpoint": "e2e/checkpoint.pt"}
        (out / "model_card.json").write_text(json.dumps(card))
        return card

    monkeypatch.setattr(mr, "make_model", trained)
    req = CurveRequest(points=(0, 2), suites=(str(suite),), workers=1)
    curve = run_curve(tmp_path / "curve", req, progress=False)
    assert [p["generated_towns"] for p in curve["points"]] == [0, 2]
    assert [len(t) for t in made] == [6, 8] and made[1][-2:] == ("gen:0", "gen:1")
    for p in curve["points"]:
        r = p["suites"]["tiny_test"]
        assert r["episodes"] == 1 and 0.0 <= r["success_rate"] <= 1.0
        assert r["by_kind"] == {"keep_lane": {"success": int(r["success_rate"]), "episodes": 1}}
    out = tmp_path / "curve"
    assert json.loads((out / "curve.json").read_text()) == curve
    assert "tiny_test" in (out / "curve.md").read_text() and (out / "curve.png").stat().st_size > 1000
    assert "tiny_test: success per command kind" in (out / "curve.md").read_text()
    again = run_curve(out, req, progress=False)  # resumed: both points kept, nothing trained again
    assert again == curve and len(made) == 2
    old = json.loads((out / "curve.json").read_text())  # a curve written before the per-kind figures
    for p in old["points"]:
        del p["suites"]["tiny_test"]["by_kind"]
    (out / "curve.json").write_text(json.dumps(old))
    assert run_curve(out, req, progress=False) == curve and len(made) == 2  # re-read from the results

    second = tmp_path / "tiny_test2.toml"  # a suite added to the request: measured on the kept checkpoints
    second.write_text(HELD_OUT.replace('"tiny_test"', '"tiny_test2"'))
    wider = run_curve(out, CurveRequest(points=(0, 2), suites=(str(suite), str(second)), workers=1), progress=False)
    assert len(made) == 2 and all(sorted(p["suites"]) == ["tiny_test", "tiny_test2"] for p in wider["points"])
    assert all(p["suites"]["tiny_test2"]["episodes"] == 1 for p in wider["points"])
    shutil.rmtree(out / "gen2" / "e2e")  # a kept row whose checkpoint is gone (a curve.json from the docs)
    third = tmp_path / "tiny_test3.toml"
    third.write_text(HELD_OUT.replace('"tiny_test"', '"tiny_test3"'))
    kept = run_curve(out, CurveRequest(points=(0, 2), suites=(str(third),), workers=1), progress=False)
    assert len(made) == 2 and "tiny_test3" in kept["points"][0]["suites"]
    assert "tiny_test3" not in kept["points"][1]["suites"]  # left blank, nothing trained again


def test_a_point_drawn_by_other_dataset_code_is_refused_before_anything_runs(tmp_path):
    from scenario_suite.dataset.make import generator_hash

    out = tmp_path / "curve"
    (out / "gen20" / "data").mkdir(parents=True)
    (out / "gen20" / "data" / "request.json").write_text(json.dumps({"generator": "0123456789abcdef"}))
    with pytest.raises(CurveError, match="point 20 .* other dataset code"):
        run_curve(out, CurveRequest(points=(0, 20)), progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["gen20"]  # nothing trained, no curve written
    (out / "gen20" / "data" / "request.json").write_text(json.dumps({"generator": generator_hash()}))
    from scenario_suite.curve import _same_generator

    _same_generator(out, (0, 20))  # today's code: the point resumes
