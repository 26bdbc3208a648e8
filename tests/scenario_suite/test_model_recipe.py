"""`lego-drive model make`: the recipe's steps end to end at toy size, and its card says what it is."""
import json

import pytest

from scenario_suite.cli import main
from scenario_suite.model_recipe import RECIPES, RecipeError, recipe


def test_an_unknown_recipe_is_refused_before_anything_runs(tmp_path, capsys):
    with pytest.raises(RecipeError, match="unknown recipe 'huge'"):
        recipe("huge")
    assert main(["model", "make", "--recipe", "huge", "--out", str(tmp_path / "m")]) == 2
    assert not (tmp_path / "m").exists()
    # thresholds are chosen on the dev loop; test is reported beside it
    assert RECIPES["shipped"].dev_suite == "dev" and RECIPES["shipped"].test_suite == "test"


def test_the_presence_recipe_is_the_shipped_one_with_absent_commands_and_their_head():
    from dataclasses import replace as dc_replace

    from scenario_suite.model_recipe import recipe_train_config

    shipped, presence = recipe_train_config(RECIPES["shipped"]), recipe_train_config(RECIPES["presence"])
    assert shipped.absent_batch == 0 and not shipped.goal_net.presence_head
    assert presence.absent_batch == 4 and presence.goal_net.presence_head
    # nothing else differs: the comparison on dev is of the presence head alone
    assert dc_replace(presence, absent_batch=0, goal_net=shipped.goal_net) == shipped
    assert dc_replace(RECIPES["presence"], name="shipped", absent_batch=0) == RECIPES["shipped"]


def test_the_frames2x_recipe_is_the_shipped_one_with_twice_the_training_frames():
    """The frame-budget candidate differs from the shipped recipe in its training frames alone: its
    comparison on dev is of the frames, at the same epochs and validation frames."""
    from dataclasses import replace as dc_replace

    assert RECIPES["frames2x"].train == 2 * RECIPES["shipped"].train
    assert dc_replace(RECIPES["frames2x"], name="shipped", train=RECIPES["shipped"].train) == RECIPES["shipped"]


@pytest.mark.training
def test_the_tiny_recipe_makes_a_model_and_its_card(tmp_path, capsys):
    out = tmp_path / "tiny"
    assert main(["model", "make", "--recipe", "tiny", "--out", str(out), "--quiet"]) == 0
    card = json.loads((out / "model_card.json").read_text())
    manifest = json.loads((out / "data" / "manifest.json").read_text())
    assert card["dataset_hash"] == manifest["content_hash"]
    assert (out / "e2e" / "checkpoint.pt").is_file() and card["checkpoint"].endswith("e2e/checkpoint.pt")
    assert card["train_seconds"]["goal"] > 0 and card["train_seconds"]["e2e"] > 0
    assert 0.0 <= card["offline"]["sr_3m"] <= 1.0
    assert card["dev"]["suite"] == "smoke" and card["dev"]["episodes"] > 0
    # the held-out figure, on the test split's seeds (grid alone at toy size): every kind grid grounds
    test = card["test"]
    assert test["suite"] == "test" and test["episodes"] == sum(k["episodes"] for k in test["by_kind"].values()) > 5
    assert {"park_behind", "slow_at", "stop_at"} <= set(test["by_kind"]) and test["collisions_pedestrian"] >= 0
    assert (out / "test" / "tables.md").is_file() and (out / "dev" / "tables.md").is_file()
    assert card["code_commit"]
    import torch

    assert card["libraries"] == {**manifest["libraries"], "torch": torch.__version__}
    md = (out / "MODEL_CARD.md").read_text()
    assert f"torch {torch.__version__}" in md and f"numpy {manifest['libraries']['numpy']}" in md
    from scenario_suite.kernels import kernels_in_use

    assert card["kernels"] == kernels_in_use() and f"torch {card['kernels']['torch']}" in md  # which kernels ran
    assert card["dataset_hash"] in md and "Closed loop (smoke, dev split)" in md and "Closed loop (test, test split" in md
    assert "| slow_at | - |" in md  # a kind the dev loop did not drive
    assert card["against_shipped"] is None  # the shipped card is another recipe's

    # shipping copies the checkpoint and a card that names it; a card that is not the checkpoint's is refused
    import hashlib

    from scenario_suite.model_recipe import ship_model

    shipped = ship_model(out, tmp_path / "pkg")
    ck = (tmp_path / "pkg" / "lego_drive_e2e.pt").read_bytes()
    assert ck == (out / "e2e" / "checkpoint.pt").read_bytes()
    assert shipped["checkpoint_sha256"] == hashlib.sha256(ck).hexdigest()
    assert json.loads((tmp_path / "pkg" / "model_card.json").read_text())["checkpoint"] == "lego_drive_e2e.pt"
    assert "Closed loop (test, test split" in (tmp_path / "pkg" / "MODEL_CARD.md").read_text()
    (out / "model_card.json").write_text(json.dumps({**card, "dataset_hash": "other"}))
    with pytest.raises(RecipeError, match="trained on"):
        ship_model(out, tmp_path / "pkg2")
    (out / "model_card.json").write_text(json.dumps({**card, "test": {"success_rate": None}}))
    with pytest.raises(RecipeError, match="no test closed loop"):
        ship_model(out, tmp_path / "pkg2")
    assert not (tmp_path / "pkg2").exists()
    assert main(["model", "ship", "--out", str(tmp_path / "nothing")]) == 2
    assert "holds no model card" in capsys.readouterr().err


def test_a_card_says_how_close_it_came_to_the_shipped_one(monkeypatch):
    import scenario_suite.model_recipe as mr

    mine = {"recipe": {"name": "shipped"}, "dataset_hash": "abc", "offline": {"sr_3m": 0.70, "mask_iou": 0.5},
            "dev": {"success_rate": 0.80}}
    monkeypatch.setattr(mr, "shipped_card", lambda: {"recipe": {"name": "shipped"}, "code_commit": "c0",
                                                     "dataset_hash": "abc", "offline": {"sr_3m": 0.75},
                                                     "dev": {"success_rate": 0.85}})
    a = mr.against_shipped(mine)
    assert a["same_dataset"] and a["offline_delta"] == {"sr_3m": -0.05} and a["dev_success_delta"] == -0.05
    assert "Against the shipped checkpoint" in mr._against_markdown(a)
    monkeypatch.setattr(mr, "shipped_card", lambda: None)
    assert mr.against_shipped(mine) is None


def test_a_card_counts_the_tensors_that_differ_from_the_shipped_checkpoint(monkeypatch, tmp_path):
    import torch

    import scenario_suite.model_recipe as mr

    def save(name, w, bias, seconds):
        path = tmp_path / name
        torch.save({"kind": "lego-drive", "goal_net": {"w": w, "b": bias}, "planner": None,
                    "train_seconds": seconds}, path)
        return path

    w = torch.arange(6, dtype=torch.float32).reshape(2, 3)
    shipped = save("lego_drive_e2e.pt", w, torch.zeros(2), 10.0)
    same = save("same.pt", w.clone(), torch.zeros(2), 99.0)  # trained as long again: other bytes, same weights
    other = save("other.pt", w, torch.tensor([0.0, 0.25]), 10.0)
    assert mr.weights_difference(same, shipped) == {"tensors": 2, "differ": 0, "max_abs": 0.0}
    assert mr.weights_difference(other, shipped) == {"tensors": 2, "differ": 1, "max_abs": 0.25}

    monkeypatch.setattr(mr, "shipped_card", lambda: {"recipe": {"name": "shipped"}, "code_commit": "c0",
                                                     "dataset_hash": "abc", "offline": {}, "dev": {}})
    monkeypatch.setattr("lego_drive.train.SHIPPED_DIR", tmp_path)  # where the package's checkpoint is looked for
    mine = {"recipe": {"name": "shipped"}, "dataset_hash": "abc", "offline": {}, "dev": {}}
    a = mr.against_shipped(mine, checkpoint=same)
    assert a["weights"]["differ"] == 0
    assert "none of the 2 tensors differs from the shipped checkpoint's: the same model" in mr._against_markdown(a)
    assert "1 of the 2 tensors differ" in mr._against_markdown(mr.against_shipped(mine, checkpoint=other))
    assert "weights" not in mr.against_shipped(mine, checkpoint=tmp_path / "gone.pt")  # nothing to compare


def test_a_card_names_runs_of_generated_towns_as_ranges():
    from scenario_suite.model_recipe import towns_text

    towns = ("grid", "suburb") + tuple(f"gen:{i}" for i in range(200)) + ("gen:500", "gen:7", "osm:x")
    assert towns_text(towns) == "grid, suburb, gen:0-199, gen:500, gen:7, osm:x"
    assert towns_text(("gen:3", "grid", "gen:4")) == "gen:3, grid, gen:4"  # only neighbours in order join


def _seeds_result(sr_3m_values, iou_values, recipe="shipped"):
    from scenario_suite.method_seeds import compare

    runs = {s: {"e2e": {"all": {"sr_3m": sr, "mask_iou": iou}}} for s, (sr, iou) in
            enumerate(zip(sr_3m_values, iou_values))}
    return {"recipe": recipe, "dataset_hash": "d" * 64, "seeds": sorted(runs), **compare(runs)}


def test_a_card_says_whether_it_is_within_the_seed_spread_of_the_shipped_one(monkeypatch, tmp_path, capsys):
    import scenario_suite.model_recipe as mr

    monkeypatch.setattr(mr, "shipped_card", lambda: {"recipe": {"name": "shipped"}, "code_commit": "c0",
                                                     "dataset_hash": "abc",
                                                     "offline": {"sr_3m": 0.75, "mask_iou": 0.60, "smoothness": 0.1},
                                                     "dev": {"success_rate": 0.85}})
    mine = {"recipe": {"name": "shipped"}, "dataset_hash": "xyz", "dev": {"success_rate": 0.80},
            "offline": {"sr_3m": 0.73, "mask_iou": 0.55, "smoothness": 0.2}}
    spread = _seeds_result([0.72, 0.74, 0.75], [0.58, 0.60, 0.61])  # sr_3m spans 0.03, mask IoU 0.03
    s = mr.against_shipped(mine, spread)["seed_spread"]
    # sr_3m is 0.02 off, inside the seeds' 0.03; mask IoU 0.05 off, outside; smoothness has no seeds' figure
    assert s["figures"] == {"mask_iou": {"delta": -0.05, "range": 0.03, "within": False},
                            "sr_3m": {"delta": -0.02, "range": 0.03, "within": True}}
    assert s["within"] == 1 and s["seeds"] == [0, 1, 2]
    md = mr._against_markdown(mr.against_shipped(mine, spread))
    assert "Within the seed spread: 1 of 2 offline figures" in md and "| mask_iou | -0.0500 | 0.0300 | no |" in md

    # `model card` judges a made model again once the seeds are in; bad spreads are refused, nothing written
    out = tmp_path / "made"
    out.mkdir()
    (out / "model_card.json").write_text(json.dumps(
        {**mine, "recipe": {"name": "shipped", "train": 1, "val": 1, "towns": ["grid"], "data_seed": 0,
                            "preset": "tiny"}, "code_commit": "c1", "checkpoint": "e2e/checkpoint.pt",
         "train_seconds": {"goal": 1.0, "e2e": 1.0}, "test": {"suite": "test", "success_rate": None},
         "timings": {"total_s": 1.0, "dataset_s": 0.0, "offline_eval_s": 0.0, "dev_closed_loop_s": 0.0},
         "dev": {"suite": "dev", "success_rate": None}}))
    good = tmp_path / "seeds.json"
    good.write_text(json.dumps(spread))
    before = (out / "model_card.json").read_text()
    for text, msg in (("{not json", "not a `model seeds` result"), (json.dumps({"stats": {}, "recipe": "shipped"}),
                                                                      "no e2e figures"),
                      (json.dumps(_seeds_result([0.7, 0.8], [0.5, 0.6], recipe="tiny")), "recipe 'tiny'")):
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        assert main(["model", "card", "--out", str(out), "--spread", str(bad)]) == 2
        assert msg in capsys.readouterr().err
    assert main(["model", "card", "--out", str(out), "--spread", str(tmp_path / "none.json")]) == 2
    assert "run `lego-drive model seeds` first" in capsys.readouterr().err
    assert main(["model", "make", "--out", str(tmp_path / "m"), "--spread", str(tmp_path / "none.json")]) == 2
    assert not (tmp_path / "m").exists() and (out / "model_card.json").read_text() == before
    assert main(["model", "card", "--out", str(tmp_path / "nothing")]) == 2
    assert main(["model", "card", "--out", str(out), "--spread", str(good)]) == 0
    assert "1 of 2 offline figures within the seed spread" in capsys.readouterr().out
    card = json.loads((out / "model_card.json").read_text())
    assert card["against_shipped"]["seed_spread"]["within"] == 1
    assert "Within the seed spread: 1 of 2" in (out / "MODEL_CARD.md").read_text()


def test_the_held_out_loop_must_be_a_test_suite_and_the_dev_loop_a_dev_suite(tmp_path):
    from dataclasses import replace

    import scenario_suite.model_recipe as mr

    with pytest.raises(RecipeError, match="held-out loop must be a test suite, and dev is dev"):
        mr._recipe_loop(replace(RECIPES["tiny"], test_suite="dev"), "test", tmp_path / "x.pt", tmp_path / "t", False)
    with pytest.raises(RecipeError, match="closed loop must be a dev suite, and test is test"):
        mr._recipe_loop(replace(RECIPES["tiny"], dev_suite="test"), "dev", tmp_path / "x.pt", tmp_path / "d", False)
    assert not (tmp_path / "t").exists() and not (tmp_path / "d").exists()


def _run_folder(folder, split, rows, code="c" * 16, agent="lego-drive", options=None, episodes=None):
    """A suite run's two files as `run_suite` writes them: results.jsonl and suite.json."""
    folder.mkdir(parents=True)
    (folder / "results.jsonl").write_text("".join(json.dumps(
        {"episode_id": eid, "split": split, "success": ok, "collisions": hit, "infractions":
         {"collisions_pedestrian": person}}) + "\n" for eid, ok, hit, person in rows))
    (folder / "suite.json").write_text(json.dumps(
        {"name": split, "episodes": len(rows) if episodes is None else episodes, "code_hash": code, "agent": agent,
         "agent_options": options or {}, "split": split}))
    return folder


def test_a_card_pairs_its_loops_with_the_shipped_checkpoints_under_the_same_code(monkeypatch, tmp_path, capsys):
    import scenario_suite.model_recipe as mr

    monkeypatch.setattr(mr, "shipped_card", lambda: {"recipe": {"name": "shipped"}, "code_commit": "c0",
                                                     "dataset_hash": "abc", "offline": {}, "dev": {"success_rate": 0.5}})
    out = tmp_path / "made"
    mine = [("a", True, 0, 0), ("b", False, 1, 1), ("c", True, 0, 0), ("d", False, 0, 0)]
    theirs = [("a", True, 0, 0), ("b", True, 0, 0), ("c", False, 1, 0), ("d", True, 0, 0)]
    _run_folder(out / "dev", "dev", mine)
    (out / "model_card.json").write_text(json.dumps(
        {"recipe": {"name": "shipped", "train": 1, "val": 1, "towns": ["grid"], "data_seed": 0, "preset": "tiny"},
         "code_commit": "c1", "dataset_hash": "xyz", "checkpoint": "e2e/checkpoint.pt", "offline": {},
         "train_seconds": {"goal": 1.0, "e2e": 1.0},
         "timings": {"total_s": 1.0, "dataset_s": 0.0, "offline_eval_s": 0.0, "dev_closed_loop_s": 0.0},
         "dev": {"suite": "dev", "success_rate": 0.5, "episodes": 4, "collisions": 1, "driving_score": 0.9},
         "test": {"suite": "test", "success_rate": None}}))
    shipped = _run_folder(tmp_path / "shipped-dev", "dev", theirs)
    assert main(["model", "card", "--out", str(out), "--shipped-run", f"dev={shipped}"]) == 0
    assert "dev: 2/4 against the shipped checkpoint's 3 under the same code (1 won, 2 lost" in capsys.readouterr().out
    card = json.loads((out / "model_card.json").read_text())
    p = card["against_shipped"]["paired"]["dev"]
    assert p["episodes"] == 4 and p["won"] == ["c"] and sorted(p["lost"]) == ["b", "d"]
    assert p["this"] == {"success": 2, "collisions": 1, "collisions_pedestrian": 1}
    assert p["shipped"] == {"success": 3, "collisions": 1, "collisions_pedestrian": 0}
    assert card["against_shipped"]["same_code"] is False  # the shipped card's loops ran at c0, these at c1
    md = (out / "MODEL_CARD.md").read_text()
    assert "| dev | 4 | 2 (1, 1) | 3 (1, 0) | 1 | 2 | 1.0 |" in md and "mix the agent's changes" in md

    # refused before anything is written: another code, split, agent or checkpoint, a half-finished run
    before = (out / "model_card.json").read_text()
    bad = {"code": _run_folder(tmp_path / "b1", "dev", theirs, code="d" * 16),
           "split": _run_folder(tmp_path / "b2", "test", theirs),
           "agent": _run_folder(tmp_path / "b3", "dev", theirs, agent="oracle"),
           "checkpoint": _run_folder(tmp_path / "b4", "dev", theirs, options={"checkpoint": str(tmp_path / "x.pt")}),
           "half": _run_folder(tmp_path / "b5", "dev", theirs, episodes=320)}
    for why, arg in (("ran under code", f"dev={bad['code']}"), ("is a test run, not dev", f"dev={bad['split']}"),
                     ("agent 'oracle'", f"dev={bad['agent']}"), ("not the shipped one", f"dev={bad['checkpoint']}"),
                     ("holds 4 of its 320 episodes", f"dev={bad['half']}"), ("takes SPLIT=DIR", str(shipped)),
                     ("not 'val'", f"val={shipped}"), ("no test loop", f"test={bad['split']}"),
                     ("no results.jsonl", f"dev={tmp_path / 'none'}")):
        assert main(["model", "card", "--out", str(out), "--shipped-run", arg]) == 2
        assert why in capsys.readouterr().err
    assert (out / "model_card.json").read_text() == before


# The shipped recipe's own dataset (4500 / 1000 frames of the six towns), pinned as the small one is in
# test_dataset.py: that 80-frame pin missed two of the three changes that moved the data's drives since
# the shipped checkpoint's `e31a0037…` (a68bb0d, 330c359; docs/model.md, "Since a68bb0d"). HEAD draws
# this since 035a036. Re-pin on purpose, and say in the commit that `make model` draws other data.
PINNED_RECIPE_HASH = "e8d22c33aeafd470e3c96b2dba4d2b6ae0a360f4971755a1f4a1dea67443a026"


@pytest.mark.training
def test_the_shipped_recipes_dataset_hash_is_pinned(tmp_path):
    from scenario_suite.model_recipe import make_recipe_dataset

    manifest = make_recipe_dataset(recipe("shipped"), tmp_path / "data", progress=False)
    assert manifest["content_hash"] == PINNED_RECIPE_HASH, "the shipped recipe draws other data now"
