"""The shipped model's recipe, run from today's code: dataset, goal module, E2E, offline tables,
the `dev` closed loop, the held-out `test` closed loop, and a model card beside the checkpoint.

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
    # absent commands per batch (lego_drive.train.TrainConfig.absent_batch): > 0 trains the presence
    # head, which says when the named place is not in the frame (docs/model.md)
    absent_batch: int = 0
    dev_suite: str = "dev"  # the closed loop it is measured on (never a test suite)
    dev_seeds: tuple[int, ...] = ()  # () = the suite's own
    # the held-out figure the card reports (never tuned on: the dev loop is where thresholds are chosen)
    test_suite: str = "test"
    test_seeds: tuple[int, ...] = ()
    test_towns: tuple[str, ...] = ()  # () = the suite's towns and nets; else these towns alone
    workers: int = 2


RECIPES = {
    "shipped": Recipe("shipped"),
    # the candidate: the shipped recipe with the presence head; it replaces `shipped` only if it
    # drives `dev` better beyond the churn (`suite compare`'s sign test). Measured 2026-12-22: 230/320
    # against 243/320, not adopted (docs/model.md, "The presence recipe, measured")
    "presence": Recipe("presence", absent_batch=4),
    # twice the shipped recipe's training frames at the same epochs: is the place error the frame
    # budget's? Measured 2026-12-24: offline SR 3 m 95.8 % against 94.5 %, yet `dev` 267/320 against
    # 271/320 (21 won, 25 lost), not adopted (docs/model.md, "Twice the frames, measured")
    "frames2x": Recipe("frames2x", train=9000),
    "tiny": Recipe("tiny", train=24, val=8, towns=("grid",), preset="tiny", goal_epochs=1, planner_epochs=1,
                   dev_suite="smoke", dev_seeds=(0,), test_seeds=(10000,), test_towns=("grid",)),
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


def make_model(out: str | Path, rc: Recipe, progress: bool = True, run_dev: bool = True,
               run_test: bool = True, spread: dict | None = None, shipped_runs: dict | None = None) -> dict:
    """Run every step of `rc` into `out`; the model card (also out/model_card.json and MODEL_CARD.md).
    `run_dev=False`, `run_test=False` leave out the closed loops (the generalisation curve runs its own);
    `spread`, a `model seeds` result of this recipe (`read_spread`), has the card say whether its
    distance from the shipped card is within what a change of seed moves; `shipped_runs`
    (`read_shipped_runs`) pairs its loops episode by episode with the shipped checkpoint's under this code."""
    from lego_drive.evaluate import evaluate
    from lego_drive.train import train
    from scenario_suite.kernels import kernels_in_use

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
    dev = _recipe_loop(rc, "dev", checkpoint, out / "dev", progress) if run_dev else _NOT_RUN
    timings["dev_closed_loop_s"] = round(time.perf_counter() - t2, 1)
    t3 = time.perf_counter()
    test = _recipe_loop(rc, "test", checkpoint, out / "test", progress) if run_test else _NOT_RUN
    timings["test_closed_loop_s"] = round(time.perf_counter() - t3, 1)
    timings["total_s"] = round(time.perf_counter() - t0, 1)
    import torch

    card = {"recipe": asdict(rc), "code_commit": _commit(), "dataset_hash": manifest["content_hash"],
            "libraries": {**manifest.get("libraries", {}), "torch": torch.__version__}, "kernels": kernels_in_use(),
            "checkpoint": str(checkpoint.relative_to(out)),  # beside the card
            "train_seconds": {"goal": goal["train_seconds"], "e2e": e2e["train_seconds"]},
            "timings": timings, "offline": offline["e2e"]["all"], "dev": dev, "test": test}
    card["against_shipped"] = against_shipped(card, spread, checkpoint, _paired_loops(out, card, shipped_runs))
    write_card(out, card)
    return card


CARD_FILE = "model_card.json"  # beside it, MODEL_CARD.md: the same card for people


def write_card(folder: Path, card: dict) -> None:
    """`card` into `folder` as model_card.json and MODEL_CARD.md."""
    (folder / CARD_FILE).write_text(json.dumps(card, indent=2, sort_keys=True))
    (folder / "MODEL_CARD.md").write_text(card_markdown(card))


def read_card(out: Path) -> dict:
    """A made model's card; RecipeError if `out` holds none (the recipe did not run to its end there)."""
    path = out / CARD_FILE
    if not path.is_file():
        raise RecipeError(f"{out} holds no model card: run `lego-drive model make --out {out}` to the end first")
    return json.loads(path.read_text())


def recipe_train_config(rc: Recipe):
    """The recipe's `lego_drive.train.TrainConfig`: its preset with the recipe's epochs where it sets them."""
    from lego_drive.train import preset

    return preset(rc.preset, **{k: v for k, v in (("goal_epochs", rc.goal_epochs),
                                                  ("planner_epochs", rc.planner_epochs),
                                                  ("absent_batch", rc.absent_batch)) if v})


def make_recipe_dataset(rc: Recipe, folder: Path, progress: bool = True) -> dict:
    """The recipe's dataset into `folder` (resumed if begun); its manifest."""
    from scenario_suite.dataset.make import make_dataset

    return make_dataset(folder, DatasetRequest(train=rc.train, val=rc.val, seed=rc.data_seed, towns=rc.towns),
                        workers=rc.workers, progress=progress)


_NOT_RUN = {"suite": "none", "episodes": 0, "success_rate": None, "collisions": None, "collisions_pedestrian": None,
            "driving_score": None, "by_kind": {}}


def ship_model(out: str | Path, dest: str | Path | None = None) -> dict:
    """Copy a finished recipe run's checkpoint and card into the package (`dest`, default
    `lego_drive/models/`): the card then names the shipped file and its SHA-256. Checked first,
    nothing copied otherwise: the card exists, has its closed loops, and is the checkpoint's
    (the same dataset hash)."""
    import hashlib
    import shutil

    from lego_drive.train import SHIPPED_DIR, TrainError, load_checkpoint, shipped_checkpoint

    out, dest = Path(out), Path(dest) if dest else SHIPPED_DIR
    name = shipped_checkpoint("e2e").name  # the file the learned agent loads by default
    card = read_card(out)
    src = out / card["checkpoint"]
    try:
        _, ck = load_checkpoint(src)
    except (FileNotFoundError, TrainError) as e:
        raise RecipeError(f"the card's checkpoint does not load: {e}") from None
    if ck.get("dataset_hash") != card["dataset_hash"]:
        raise RecipeError(f"{src} was trained on {ck.get('dataset_hash')!r}, the card says {card['dataset_hash']!r}")
    missing = [k for k in ("dev", "test") if card.get(k, {}).get("success_rate") is None]
    if missing:
        raise RecipeError(f"the card has no {' or '.join(missing)} closed loop: a shipped model is measured on both")
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dest / name)
    shipped = {**card, "checkpoint": name, "checkpoint_sha256": hashlib.sha256((dest / name).read_bytes()).hexdigest(),
               "against_shipped": None}  # it is the shipped one now
    write_card(dest, shipped)
    return shipped


def judge_card(out: str | Path, spread: dict | None, shipped_runs: dict | None = None) -> dict:
    """A made model's card judged again against the shipped card and `spread` (a seeds result that
    finished after the model did), and paired with `shipped_runs` (`read_shipped_runs`: the shipped
    checkpoint's loops under the code of the card's own), rewritten in place; RecipeError, writing
    nothing, if `out` has no card or no loop of a split in `shipped_runs`."""
    card = read_card(Path(out))
    paired = _paired_loops(Path(out), card, shipped_runs)
    card["against_shipped"] = against_shipped(card, spread, Path(out) / card["checkpoint"], paired)
    write_card(Path(out), card)
    return card


def shipped_card() -> dict | None:
    """The model card shipped beside the package's checkpoint, if there is one."""
    from lego_drive.train import SHIPPED_DIR

    path = SHIPPED_DIR / CARD_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def weights_difference(mine: str | Path, theirs: str | Path) -> dict:
    """How many of two checkpoints' tensors (goal network and planner) differ, and by at most how
    much: none differing is the same model, whatever else the files hold (their training times)."""
    import torch

    def tensors(path):
        ck = torch.load(path, map_location="cpu", weights_only=True)
        return {f"{part}.{k}": v for part in ("goal_net", "planner") for k, v in (ck.get(part) or {}).items()}

    a, b = tensors(mine), tensors(theirs)
    differ, gaps = len(set(a) ^ set(b)), []  # a tensor in one alone differs
    for k in set(a) & set(b):
        if a[k].shape != b[k].shape:
            differ += 1
        elif not torch.equal(a[k], b[k]):
            differ += 1
            gaps.append(float((a[k].double() - b[k].double()).abs().max()))
    return {"tensors": len(set(a) | set(b)), "differ": differ, "max_abs": max(gaps, default=0.0)}


def against_shipped(card: dict, spread: dict | None = None, checkpoint: str | Path | None = None,
                    paired: dict | None = None) -> dict | None:
    """How this run's figures compare with the shipped card's, when both come from the same recipe:
    whether the data is the same (its hash), the differences of the offline and dev figures, with
    `spread` (a `model seeds` result of the recipe) whether each offline difference is within it,
    with the run's `checkpoint` how many of its tensors differ from the shipped checkpoint's, and
    `paired` (`_paired_loops`) kept as it is. The closed-loop differences against the shipped card are
    `same_code` only when its loops ran at this card's commit: else they mix the agent's changes since
    with the model's, and only the paired loops tell the models apart."""
    from lego_drive.train import shipped_checkpoint

    ref = shipped_card()
    if ref is None or ref.get("recipe", {}).get("name") != card["recipe"]["name"]:
        return None
    offline = {k: _delta(card["offline"].get(k), ref.get("offline", {}).get(k))
               for k in ("sr_3m", "sr_2m", "min_fde_m", "mask_iou", "goal_px_err")}
    out = {"shipped_commit": ref.get("code_commit"), "same_dataset": ref.get("dataset_hash") == card["dataset_hash"],
           "same_code": bool(ref.get("code_commit")) and ref.get("code_commit") == card.get("code_commit"),
           "offline_delta": {k: v for k, v in offline.items() if v is not None},
           "dev_success_delta": _delta(card["dev"].get("success_rate"), ref.get("dev", {}).get("success_rate")),
           "test_success_delta": _delta(card.get("test", {}).get("success_rate"),
                                        ref.get("test", {}).get("success_rate"))}
    if spread is not None:
        out["seed_spread"] = seed_spread(card["offline"], ref.get("offline", {}), spread)
    if checkpoint is not None and Path(checkpoint).is_file() and shipped_checkpoint().is_file():
        out["weights"] = weights_difference(checkpoint, shipped_checkpoint())
    if paired:
        out["paired"] = paired
    return out


SHIPPED_RUN_SPLITS = ("dev", "test")  # the recipe's loops


def read_shipped_runs(runs: dict[str, str | Path], codes: dict[str, str | None]) -> dict[str, list[dict]]:
    """The shipped checkpoint's suite runs (split -> run folder) to pair a card's loops with, their
    results by split; RecipeError, before anything runs, unless each is a whole run of its split, by
    the learned agent with the shipped checkpoint, under the code the card's loop of that split ran or
    will run under (`codes`, split -> `code_hash`): a run under other code differs by the agent as well
    as by the model."""
    from lego_drive.train import shipped_checkpoint
    from scenario_suite.regression import load_run, run_split

    found = {}
    for split, folder in runs.items():
        if split not in SHIPPED_RUN_SPLITS:
            raise RecipeError(f"a shipped run is of a recipe loop ({', '.join(SHIPPED_RUN_SPLITS)}), not {split!r}")
        try:
            _, meta, results = load_run(folder)
            got = run_split(meta, results)
        except (FileNotFoundError, ValueError) as e:
            raise RecipeError(f"shipped run {folder}: {e}") from None
        if got != split:
            raise RecipeError(f"shipped run {folder} is a {got} run, not {split}")
        if meta.get("agent") != "lego-drive":
            raise RecipeError(f"shipped run {folder} was driven by agent {meta.get('agent')!r}, not lego-drive")
        ck = (meta.get("agent_options") or {}).get("checkpoint")
        if ck and Path(ck).resolve() != shipped_checkpoint().resolve():
            raise RecipeError(f"shipped run {folder} drove checkpoint {ck}, not the shipped one")
        code = codes.get(split)
        if code is None:
            raise RecipeError(f"the model has no {split} loop to pair shipped run {folder} with")
        if meta.get("code_hash") != code:
            raise RecipeError(f"shipped run {folder} ran under code {meta.get('code_hash')}, the card's loop under "
                              f"{code}: run it again at the card's commit (lego-drive suite run {split} --agent "
                              f"lego-drive)")
        if len({r["episode_id"] for r in results}) != meta.get("episodes"):
            raise RecipeError(f"shipped run {folder} holds {len(results)} of its {meta.get('episodes')} episodes: "
                              f"finish it (lego-drive suite run {split} --resume --out {folder})")
        found[split] = results
    return found


def loop_code_hash(out: Path, split: str) -> str | None:
    """The code a made model's `split` loop ran under (its suite.json), if it ran."""
    meta = out / split / "suite.json"
    return json.loads(meta.read_text()).get("code_hash") if meta.is_file() else None


def _paired_loops(out: Path, card: dict, shipped_runs: dict | None) -> dict | None:
    """Per loop, the card's episodes paired with the shipped checkpoint's (`shipped_runs`, by split):
    success of each, won and lost with the sign test, collisions (with people) of each."""
    from scenario_suite.regression import load_run, paired

    if not shipped_runs:
        return None
    result = {}
    for split, base in shipped_runs.items():
        try:
            _, _, mine = load_run(out / split)
        except FileNotFoundError:
            raise RecipeError(f"{out} has no {split} loop to pair with the shipped run") from None
        p = paired(mine, base)
        common = {r["episode_id"] for r in mine} & {r["episode_id"] for r in base}
        result[split] = {"episodes": p["episodes"], "this": _loop_counts(mine, common),
                         "shipped": _loop_counts(base, common), "won": p["won"], "lost": p["lost"],
                         "sign_test_p": p["sign_test_p"]}
    return result


def _loop_counts(results: list[dict], ids: set) -> dict:
    """Episodes of `results` among `ids` that succeeded, had a collision, hit a person."""
    rs = [r for r in results if r["episode_id"] in ids]
    return {"success": sum(bool(r["success"]) for r in rs),
            "collisions": sum(int(r.get("collisions") or 0) > 0 for r in rs),
            "collisions_pedestrian": sum(int((r.get("infractions") or {}).get("collisions_pedestrian") or 0) > 0
                                         for r in rs)}


SPREAD_METHOD = "e2e"  # the shipped checkpoint is an E2E model: its figures are judged by E2E's seeds


def read_spread(path: str | Path, recipe_name: str) -> dict:
    """A `model seeds` result (its seeds.json) for `recipe_name`, to judge a card by; RecipeError,
    before anything runs, if it is missing, not JSON, another recipe's, or has no E2E figures."""
    path = Path(path)
    try:
        spread = json.loads(path.read_text())
    except FileNotFoundError:
        raise RecipeError(f"no seed spread at {path}: run `lego-drive model seeds` first (it writes seeds.json)") from None
    except (OSError, ValueError) as e:
        raise RecipeError(f"{path} is not a `model seeds` result: {e}") from None
    if not isinstance(spread, dict) or not isinstance(spread.get("stats"), dict):
        raise RecipeError(f"{path} is not a `model seeds` result (no stats)")
    if spread.get("recipe") != recipe_name:
        raise RecipeError(f"{path} is recipe {spread.get('recipe')!r}'s spread, not {recipe_name!r}'s")
    if not isinstance(spread["stats"].get(SPREAD_METHOD, {}).get("all"), dict):
        raise RecipeError(f"{path} has no {SPREAD_METHOD} figures: run `model seeds` with --methods {SPREAD_METHOD}")
    return spread


def seed_spread(offline: dict, shipped_offline: dict, spread: dict) -> dict:
    """Per offline figure (val, every type): this run minus the shipped card, the range E2E's seeds span
    (max - min), and `within` when the difference is no larger: a retrain moved it no more than a
    change of seed moves it. A figure missing from any of the three is left out."""
    stats = spread["stats"][SPREAD_METHOD]["all"]
    figures = {}
    for k, s in sorted(stats.items()):
        delta = _delta(offline.get(k), shipped_offline.get(k))
        if delta is None:
            continue
        width = round(s["max"] - s["min"], 4)
        figures[k] = {"delta": delta, "range": width, "within": abs(delta) <= width}
    return {"seeds": spread.get("seeds"), "dataset_hash": spread.get("dataset_hash"), "figures": figures,
            "within": sum(f["within"] for f in figures.values())}


def _delta(mine, theirs) -> float | None:
    """mine - theirs, or None unless both are numbers."""
    if isinstance(mine, (int, float)) and isinstance(theirs, (int, float)):
        return round(mine - theirs, 4)
    return None


def _recipe_loop(rc: Recipe, split: str, checkpoint: Path, out: Path, progress: bool) -> dict:
    """The recipe's `dev` loop (where thresholds are chosen) or its held-out `test` loop (reported on
    the card, never used to choose anything), with the learned agent and `checkpoint`."""
    from scenario_suite.suite import load_suite

    name, seeds, towns, what = ((rc.dev_suite, rc.dev_seeds, (), "closed loop") if split == "dev" else
                                (rc.test_suite, rc.test_seeds, rc.test_towns, "held-out loop"))
    suite = load_suite(name)
    if suite.split != split:
        raise RecipeError(f"the recipe's {what} must be a {split} suite, and {name} is {suite.split}")
    if towns:
        suite = replace(suite, towns=list(towns), nets=[])
    s = learned_closed_loop(replace(suite, seeds=list(seeds) or suite.seeds), checkpoint, out, rc.workers, progress)
    return {"suite": name, **suite_figures(s)}


def suite_figures(s: dict) -> dict:
    """What a card or a curve keeps of a suite's summary: the totals and the success per command kind."""
    return {"episodes": s["episodes"], "success_rate": s["success_rate"], "collisions": s["collisions"],
            "collisions_pedestrian": s["infractions"].get("collisions_pedestrian", 0),
            "driving_score": s.get("driving_score"), "by_kind": s["by_kind"]}


def learned_closed_loop(suite, checkpoint: Path, out: Path, workers: int, progress: bool) -> dict:
    """`suite` driven by the learned agent with `checkpoint` into `out` (resumed if begun): its summary
    (`scenario_suite.suite.summarise`), also written with its tables (out/summary.json, out/tables.md)."""
    from scenario_suite.batch import run_suite
    from scenario_suite.suite import finish_run

    suite = replace(suite, agent="lego-drive", agent_options={"checkpoint": str(checkpoint)})
    results = run_suite(suite, out, workers=workers, progress=progress, resume=True, monitor=False, media=False)
    return finish_run(suite, out, results)[0]


def _libraries_line(card: dict) -> str:
    """The packages that drew the frames and trained the model, and the kernels they ran (a card
    from before they were recorded has none)."""
    libs, kernels = card.get("libraries"), card.get("kernels")
    line = "\n- drawn and trained with " + ", ".join(f"{k} {v}" for k, v in sorted(libs.items())) if libs else ""
    if kernels:
        named = {"numpy": " ".join(kernels.get("numpy", [])), "torch": kernels.get("torch"),
                 "oneDNN at most": kernels.get("onednn_max_isa")}
        line += "\n- kernels: " + ", ".join(f"{k} {v}" for k, v in named.items() if v)
    return line


def towns_text(towns) -> str:
    """A recipe's towns for people: runs of consecutive generated seeds as one range (gen:0-199)."""
    out, run = [], []

    def flush():
        if run:
            out.append(f"gen:{run[0]}" if len(run) == 1 else f"gen:{run[0]}-{run[-1]}")
            run.clear()
    for t in towns:
        seed = t[4:] if t.startswith("gen:") else ""
        if seed.isdigit() and (not run or int(seed) == run[-1] + 1):
            run.append(int(seed))
            continue
        flush()
        if seed.isdigit():
            run.append(int(seed))
        else:
            out.append(t)
    flush()
    return ", ".join(out)


def card_markdown(card: dict) -> str:
    off, dev, rc = card["offline"], card["dev"], card["recipe"]
    test = card.get("test", _NOT_RUN)
    rows = "\n".join(f"| {k} | {v} |" for k, v in sorted(off.items()) if not isinstance(v, (dict, list)))
    return f"""# Model card: {rc['name']}

- code commit: `{card['code_commit']}`
- dataset: {rc['train']} train / {rc['val']} val frames of {towns_text(rc['towns'])}, seed {rc['data_seed']},
  content hash `{card['dataset_hash']}`{_libraries_line(card)}
- training ({rc['preset']}): goal module {card['train_seconds']['goal']} s, E2E {card['train_seconds']['e2e']} s (the
  checkpoints' own count, over every resumed part)
- this call of the recipe: {card['timings']['total_s']} s (a resumed call counts only what it redid: dataset
  {card['timings']['dataset_s']} s, offline evaluation
  {card['timings']['offline_eval_s']} s, dev closed loop {card['timings']['dev_closed_loop_s']} s, test closed loop
  {card['timings'].get('test_closed_loop_s', 0.0)} s, training the rest)
- checkpoint: `{card['checkpoint']}`{f" (SHA-256 `{card['checkpoint_sha256']}`)" if card.get('checkpoint_sha256') else ""}

## Offline (val)
| metric | value |
| --- | --- |
{rows}

## Closed loop ({dev['suite']}, dev split)
{_loop_line(dev)} Tables: the run's `dev/tables.md`.

## Closed loop ({test['suite']}, test split: held out, reported, never tuned on)
{_loop_line(test)} Tables: the run's `test/tables.md`.
{_kinds_markdown(dev, test)}{_against_markdown(card.get("against_shipped"))}"""


def _loop_line(loop: dict) -> str:
    if loop["success_rate"] is None:
        return "Not run."
    people = loop.get("collisions_pedestrian")
    return (f"{loop['episodes']} episodes: success {loop['success_rate']:.3f}, {loop['collisions']} collisions"
            f"{'' if people is None else f' ({people} with a person)'}, driving score {loop['driving_score']}.")


def _kinds_markdown(dev: dict, test: dict) -> str:
    kinds = sorted(set(dev.get("by_kind", {})) | set(test.get("by_kind", {})))
    if not kinds:
        return ""

    def cell(loop, k):
        c = loop.get("by_kind", {}).get(k)
        return f"{c['success']}/{c['episodes']}" if c else "-"
    rows = "\n".join(f"| {k} | {cell(dev, k)} | {cell(test, k)} |" for k in kinds)
    return f"""
| kind | dev | test |
| --- | --- | --- |
{rows}
"""


def _against_markdown(a: dict | None) -> str:
    if not a:
        return ""
    deltas = ", ".join(f"{k} {v:+.4f}" for k, v in a["offline_delta"].items()) or "none comparable"
    dev, test = ("n/a" if a.get(k) is None else f"{a[k]:+.4f}" for k in ("dev_success_delta", "test_success_delta"))
    loops = "" if a.get("same_code", True) else (
        " (the shipped card's loops ran at its commit's code, this card's at another: these mix the agent's "
        "changes with the model's; the paired loops below, if given, do not)")
    return f"""
## Against the shipped checkpoint (its card, commit `{a['shipped_commit']}`)
Same dataset: {'yes' if a['same_dataset'] else 'no'}. Offline: {deltas}. Dev success: {dev}. Test success: {test}{loops}.
{_weights_markdown(a.get("weights"))}{_spread_markdown(a.get("seed_spread"))}{_paired_markdown(a.get("paired"))}"""


def _paired_markdown(p: dict | None) -> str:
    if not p:
        return ""

    def side(c):
        return f"{c['success']} ({c['collisions']}, {c['collisions_pedestrian']})"
    rows = "\n".join(f"| {split} | {x['episodes']} | {side(x['this'])} | {side(x['shipped'])} | {len(x['won'])} | "
                     f"{len(x['lost'])} | {x['sign_test_p']} |" for split, x in p.items())
    return f"""
Paired with the shipped checkpoint driven by the same code, episode by episode (success, and in brackets
episodes with a collision and with a person hit; won and lost are this run's against the shipped one's):

| loop | episodes | this run | shipped | won | lost | sign test p |
| --- | --- | --- | --- | --- | --- | --- |
{rows}
"""


def _weights_markdown(w: dict | None) -> str:
    if not w:
        return ""
    if w["differ"] == 0:
        return f"Weights: none of the {w['tensors']} tensors differs from the shipped checkpoint's: the same model.\n"
    return (f"Weights: {w['differ']} of the {w['tensors']} tensors differ from the shipped checkpoint's (by at "
            f"most {w['max_abs']:.3g}).\n")


def _spread_markdown(s: dict | None) -> str:
    if not s:
        return ""
    rows = "\n".join(f"| {k} | {f['delta']:+.4f} | {f['range']:.4f} | {'yes' if f['within'] else 'no'} |"
                     for k, f in s["figures"].items())
    seeds = ", ".join(str(x) for x in s.get("seeds") or [])
    return f"""
Within the seed spread: {s['within']} of {len(s['figures'])} offline figures (E2E over seeds {seeds}, dataset
`{str(s.get('dataset_hash'))[:12]}…`; within when the difference from the shipped card is no larger than
the range the seeds span).

| figure | this run - shipped | seeds' range | within |
| --- | --- | --- | --- |
{rows}
"""
