"""`lego-drive model seeds`: bad requests refused before anything is written; the spread and the
differences that exceed it computed right; every method trained from each seed on the same data,
written as JSON, a table and a plot, kept when the run resumes, and refused when trained on other data."""
import json

import pytest

from scenario_suite.cli import main
from scenario_suite.method_seeds import SeedsError, SeedsRequest, check, compare


def test_bad_requests_are_refused_before_anything_is_written(tmp_path):
    for req, msg in ((SeedsRequest(seeds=(0,)), "two or more distinct seeds"),
                     (SeedsRequest(seeds=(1, 1)), "two or more distinct seeds"),
                     (SeedsRequest(methods=("e2e", "goal")), "unknown method"),
                     (SeedsRequest(recipe="huge"), "unknown recipe"),
                     (SeedsRequest(data=str(tmp_path)), "no dataset")):
        with pytest.raises(SeedsError, match=msg):
            check(req)
    for argv in (["--seeds", "0,x"], ["--seeds", "3"], ["--methods", "e2e,lstm"], ["--data", str(tmp_path / "no")]):
        assert main(["model", "seeds", "--out", str(tmp_path / "s"), *argv]) == 2
    assert not (tmp_path / "s").exists()


def test_a_difference_exceeds_the_spread_only_when_the_seeds_ranges_part():
    def run(sr, fde):
        return {"all": {"sr_3m": sr, "min_fde_m": fde}}

    runs = {0: {"cascade": run(0.50, 3.0), "e2e": run(0.70, 2.9)},
            1: {"cascade": run(0.60, 2.0), "e2e": run(0.80, 3.1)},
            2: {"cascade": run(0.55, 2.5), "e2e": run(0.75, 2.0)}}
    out = compare(runs)
    sr = out["stats"]["e2e"]["all"]["sr_3m"]
    assert sr["mean"] == 0.75 and sr["sd"] == 0.05 and (sr["min"], sr["max"]) == (0.7, 0.8)
    assert sr["values"] == [0.7, 0.8, 0.75]
    by = {d["metric"]: d for d in out["differences"]}
    assert set(by) == {"sr_3m", "min_fde_m"}  # only the figures both methods have
    assert by["sr_3m"]["exceeds_spread"] and by["sr_3m"]["better"] == "e2e" and by["sr_3m"]["delta"] == -0.2
    assert not by["min_fde_m"]["exceeds_spread"] and by["min_fde_m"]["better"] is None
    lower = compare({0: {"a": run(0.5, 1.0), "b": run(0.5, 2.0)}, 1: {"a": run(0.6, 1.2), "b": run(0.6, 2.5)}})
    fde = next(d for d in lower["differences"] if d["metric"] == "min_fde_m")
    assert fde["exceeds_spread"] and fde["better"] == "a"  # lower is better for a distance
    sr_tie = next(d for d in lower["differences"] if d["metric"] == "sr_3m")
    assert not sr_tie["exceeds_spread"]
    assert out["chance_apart"] == 0.1 and lower["chance_apart"] == 0.3333  # 2 (n!)^2 / (2n)!


def test_the_chance_that_ranges_part_with_no_difference_is_what_shuffling_gives():
    """Counted over every way to split 2n distinct figures into two methods of n seeds each."""
    from itertools import combinations

    from scenario_suite.method_seeds import chance_apart

    for n in (2, 3, 4):
        splits = list(combinations(range(2 * n), n))
        parted = sum(max(a) < min(set(range(2 * n)) - set(a)) or min(a) > max(set(range(2 * n)) - set(a))
                     for a in splits)
        assert chance_apart(n) == pytest.approx(parted / len(splits))


@pytest.mark.training
def test_each_method_is_trained_from_each_seed_on_the_same_data_and_kept_on_resume(small_dataset, tmp_path,
                                                                                   monkeypatch):
    out = tmp_path / "seeds"
    argv = ["model", "seeds", "--recipe", "tiny", "--data", str(small_dataset), "--seeds", "0,1",
            "--methods", "cascade,e2e", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    result = json.loads((out / "seeds.json").read_text())
    manifest = json.loads((small_dataset / "manifest.json").read_text())
    assert result["dataset_hash"] == manifest["content_hash"] and result["seeds"] == [0, 1]
    assert set(result["stats"]) == {"cascade", "e2e"}
    for m in ("cascade", "e2e"):
        s = result["stats"][m]["all"]["sr_3m"]
        assert len(s["values"]) == 2 and s["min"] <= s["mean"] <= s["max"] and 0.0 <= s["min"] <= s["max"] <= 1.0
        for seed in (0, 1):
            ck = out / f"seed{seed}" / m / "checkpoint.pt"
            assert ck.is_file()
            assert json.loads((out / f"seed{seed}" / m / "config.json").read_text())["seed"] == seed
    seeds_of_e2e = result["stats"]["e2e"]["all"]["goal_px_err"]["values"]
    assert seeds_of_e2e[0] != seeds_of_e2e[1]  # the seed moved the model
    assert {(d["a"], d["b"]) for d in result["differences"]} == {("cascade", "e2e")}
    assert "## All types" in (out / "seeds.md").read_text() and (out / "seeds.png").stat().st_size > 1000

    def no_training(*a, **k):
        raise AssertionError("a finished seed was trained again")

    monkeypatch.setattr("lego_drive.train.train_all", no_training)
    assert main(argv) == 0
    assert json.loads((out / "seeds.json").read_text()) == result
    # killed while training a third seed: the two finished ones' comparison is on disk, and says so
    three = argv[:argv.index("--seeds") + 1] + ["0,1,2"] + argv[argv.index("--seeds") + 2:]
    def killed(*a, **k):
        raise RuntimeError("killed")

    monkeypatch.setattr("lego_drive.train.train_all", killed)  # seeds 0 and 1 are done: only seed 2 trains
    with pytest.raises(RuntimeError, match="killed"):
        main(three)
    partial = json.loads((out / "seeds.json").read_text())
    assert partial["seeds"] == [0, 1] and partial["seeds_requested"] == [0, 1, 2]
    assert partial["stats"] == result["stats"]
    assert "1 of the 3 requested still to train" in (out / "seeds.md").read_text()
    monkeypatch.undo()
    more = argv[:argv.index("--methods") + 1] + ["cascade,decoupled,e2e"] + argv[argv.index("--methods") + 2:]
    assert main(more) == 0  # a method asked for later is trained beside the finished ones
    wider = json.loads((out / "seeds.json").read_text())
    assert set(wider["stats"]) == {"cascade", "decoupled", "e2e"}
    assert wider["stats"]["e2e"] == result["stats"]["e2e"]  # the finished models were not trained again

    # a seed trained on other data is refused, not averaged in, and nothing is written
    record = out / "seed1" / "dataset.json"
    assert json.loads(record.read_text()) == {"dataset_hash": manifest["content_hash"]}
    record.write_text(json.dumps({"dataset_hash": "0" * 64}))
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert main(more) == 2
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before
