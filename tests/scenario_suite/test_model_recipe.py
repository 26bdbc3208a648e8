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


def test_the_held_out_loop_must_be_a_test_suite_and_the_dev_loop_a_dev_suite(tmp_path):
    from dataclasses import replace

    import scenario_suite.model_recipe as mr

    with pytest.raises(RecipeError, match="held-out loop must be a test suite, and dev is dev"):
        mr._recipe_loop(replace(RECIPES["tiny"], test_suite="dev"), "test", tmp_path / "x.pt", tmp_path / "t", False)
    with pytest.raises(RecipeError, match="closed loop must be a dev suite, and test is test"):
        mr._recipe_loop(replace(RECIPES["tiny"], dev_suite="test"), "dev", tmp_path / "x.pt", tmp_path / "d", False)
    assert not (tmp_path / "t").exists() and not (tmp_path / "d").exists()
