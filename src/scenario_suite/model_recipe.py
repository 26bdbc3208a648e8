"""The shipped model's recipe, run from today's code: dataset, goal module, E2E, offline tables,
the `dev` closed loop, and a model card beside the checkpoint.

`lego-drive model make` (`make model`) runs `RECIPES["shipped"]`; `--recipe tiny` runs the same
steps at toy size (what the test runs). Each step's output is kept under `out/`, so a killed run
started again resumes (the dataset from its finished drives, training from `last.pt`).
"""
from __future__ import annotations

import json
import subprocess
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from scenario_suite.dataset.make import DatasetRequest


class RecipeError(ValueError):
    """An unknown recipe, or a step that failed."""


@dataclass(frozen=True)
class Recipe:
    """What the shipped checkpoint is made of (docs/model.md)."""

    name: str
    train: int = 4500  # dataset frames
    val: int = 1000
    data_seed: int = 0
    # the six towns alone (the dataset's own default), chosen on `dev`: at the same frame budget the
    # six towns drove dev 237/320 and the six + gen:0-19 210/320 (docs/model.md). How many generated
    # towns to add is chosen on `generated_unseen`, never on the curve's test suites.
    towns: tuple[str, ...] = DatasetRequest.towns
    preset: str = "cpu-small"  # lego_drive.train.PRESETS
    goal_epochs: int | None = None  # None: the preset's
    planner_epochs: int | None = None
    dev_suite: str = "dev"  # the closed loop it is measured on (never a test suite)
    dev_seeds: tuple[int, ...] = ()  # () = the suite's own
    workers: int = 2


RECIPES = {
    "shipped": Recipe("shipped"),
    "tiny": Recipe("tiny", train=24, val=8, towns=("grid",), preset="tiny", goal_epochs=1, planner_epochs=1,
                   dev_suite="smoke", dev_seeds=(0,)),
}


def recipe(name: str) -> Recipe:
    if name not in RECIPES:
        raise RecipeError(f"unknown recipe {name!r}; recipes: {', '.join(RECIPES)}")
    return RECIPES[name]


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                             cwd=Path(__file__).resolve().parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=10, cwd=Path(__file__).resolve().parent).stdout.strip()
        return out.stdout.strip() + ("+changes" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"


def make_model(out: str | Path, rc: Recipe, progress: bool = True, run_dev: bool = True) -> dict:
    """Run every step of `rc` into `out`; the model card (also out/model_card.json and MODEL_CARD.md).
    `run_dev=False` leaves out the dev closed loop (the generalisation curve measures on test suites)."""
    from lego_drive.evaluate import evaluate
    from lego_drive.train import train

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    timings = {}
    manifest = make_recipe_dataset(rc, out / "data", progress)
    timings["dataset_s"] = round(time.perf_counter() - t0, 1)
    cfg = recipe_train_config(rc)
    goal = train("goal", out / "data", out / "goal", cfg, progress=progress)
    e2e = train("e2e", out / "data", out / "e2e", cfg, init=str(out / "goal" / "checkpoint.pt"), progress=progress)
    checkpoint = out / "e2e" / "checkpoint.pt"
    t1 = time.perf_counter()
    offline = evaluate(out / "data", {"e2e": checkpoint}, out / "eval", split="val")
    timings["offline_eval_s"] = round(time.perf_counter() - t1, 1)
    t2 = time.perf_counter()
    dev = _closed_loop(rc, checkpoint, out / "dev", progress) if run_dev else _NO_DEV
    timings["dev_closed_loop_s"] = round(time.perf_counter() - t2, 1)
    timings["total_s"] = round(time.perf_counter() - t0, 1)
    card = {"recipe": asdict(rc), "code_commit": _commit(), "dataset_hash": manifest["content_hash"],
            "checkpoint": str(checkpoint.relative_to(out)),  # beside the card
            "train_seconds": {"goal": goal["train_seconds"], "e2e": e2e["train_seconds"]},
            "timings": timings, "offline": offline["e2e"]["all"], "dev": dev}
    card["against_shipped"] = against_shipped(card)
    (out / "model_card.json").write_text(json.dumps(card, indent=2, sort_keys=True))
    (out / "MODEL_CARD.md").write_text(card_markdown(card))
    return card


def recipe_train_config(rc: Recipe):
    """The recipe's `lego_drive.train.TrainConfig`: its preset with the recipe's epochs where it sets them."""
    from lego_drive.train import preset

    return preset(rc.preset, **{k: v for k, v in (("goal_epochs", rc.goal_epochs),
                                                  ("planner_epochs", rc.planner_epochs)) if v})


def make_recipe_dataset(rc: Recipe, folder: Path, progress: bool = True) -> dict:
    """The recipe's dataset into `folder` (resumed if begun); its manifest."""
    from scenario_suite.dataset.make import make_dataset

    return make_dataset(folder, DatasetRequest(train=rc.train, val=rc.val, seed=rc.data_seed, towns=rc.towns),
                        workers=rc.workers, progress=progress)


_NO_DEV = {"suite": "none", "episodes": 0, "success_rate": None, "collisions": None, "driving_score": None}


def shipped_card() -> dict | None:
    """The model card shipped beside the package's checkpoint, if there is one."""
    from lego_drive.train import SHIPPED_DIR

    path = SHIPPED_DIR / "model_card.json"
    return json.loads(path.read_text()) if path.is_file() else None


def against_shipped(card: dict) -> dict | None:
    """How this run's figures compare with the shipped card's, when both come from the same recipe:
    whether the data is the same (its hash) and the differences of the offline and dev figures."""
    ref = shipped_card()
    if ref is None or ref.get("recipe", {}).get("name") != card["recipe"]["name"]:
        return None
    offline = {k: _delta(card["offline"].get(k), ref.get("offline", {}).get(k))
               for k in ("sr_3m", "sr_2m", "min_fde_m", "mask_iou", "goal_px_err")}
    return {"shipped_commit": ref.get("code_commit"), "same_dataset": ref.get("dataset_hash") == card["dataset_hash"],
            "offline_delta": {k: v for k, v in offline.items() if v is not None},
            "dev_success_delta": _delta(card["dev"].get("success_rate"), ref.get("dev", {}).get("success_rate"))}


def _delta(mine, theirs) -> float | None:
    """mine - theirs, or None unless both are numbers."""
    if isinstance(mine, (int, float)) and isinstance(theirs, (int, float)):
        return round(mine - theirs, 4)
    return None


def _closed_loop(rc: Recipe, checkpoint: Path, out: Path, progress: bool) -> dict:
    from scenario_suite.suite import load_suite

    suite = load_suite(rc.dev_suite)
    if suite.split != "dev":
        raise RecipeError(f"the recipe's closed loop must be a dev suite, and {rc.dev_suite} is {suite.split}")
    s = learned_closed_loop(replace(suite, seeds=list(rc.dev_seeds) or suite.seeds), checkpoint, out, rc.workers,
                            progress)
    return {"suite": rc.dev_suite, "episodes": s["episodes"], "success_rate": s["success_rate"],
            "collisions": s["collisions"], "driving_score": s.get("driving_score")}


def learned_closed_loop(suite, checkpoint: Path, out: Path, workers: int, progress: bool) -> dict:
    """`suite` driven by the learned agent with `checkpoint` into `out` (resumed if begun): its summary
    (`scenario_suite.suite.summarise`)."""
    from scenario_suite.batch import run_suite
    from scenario_suite.suite import summarise

    suite = replace(suite, agent="lego-drive", agent_options={"checkpoint": str(checkpoint)})
    return summarise(run_suite(suite, out, workers=workers, progress=progress, resume=True, monitor=False,
                               media=False))


def card_markdown(card: dict) -> str:
    off, dev, rc = card["offline"], card["dev"], card["recipe"]
    rows = "\n".join(f"| {k} | {v} |" for k, v in sorted(off.items()) if not isinstance(v, (dict, list)))
    return f"""# Model card: {rc['name']}

- code commit: `{card['code_commit']}`
- dataset: {rc['train']} train / {rc['val']} val frames of {', '.join(rc['towns'])}, seed {rc['data_seed']},
  content hash `{card['dataset_hash']}`
- training ({rc['preset']}): goal module {card['train_seconds']['goal']} s, E2E {card['train_seconds']['e2e']} s
- the whole recipe: {card['timings']['total_s']} s (dataset {card['timings']['dataset_s']} s, offline evaluation
  {card['timings']['offline_eval_s']} s, dev closed loop {card['timings']['dev_closed_loop_s']} s, training the rest)
- checkpoint: `{card['checkpoint']}`

## Offline (val)
| metric | value |
| --- | --- |
{rows}

## Closed loop ({dev['suite']}, dev split)
{_dev_line(dev)}
{_against_markdown(card.get("against_shipped"))}"""


def _dev_line(dev: dict) -> str:
    if dev["success_rate"] is None:
        return "Not run."
    return (f"{dev['episodes']} episodes: success {dev['success_rate']:.3f}, {dev['collisions']} collisions, driving "
            f"score {dev['driving_score']}.")


def _against_markdown(a: dict | None) -> str:
    if not a:
        return ""
    deltas = ", ".join(f"{k} {v:+.4f}" for k, v in a["offline_delta"].items()) or "none comparable"
    dev = "n/a" if a["dev_success_delta"] is None else f"{a['dev_success_delta']:+.4f}"
    return f"""
## Against the shipped checkpoint (its card, commit `{a['shipped_commit']}`)
Same dataset: {'yes' if a['same_dataset'] else 'no'}. Offline: {deltas}. Dev success: {dev}.
"""
