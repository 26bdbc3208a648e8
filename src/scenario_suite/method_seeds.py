"""The paper's method comparison with error bars: cascade, Decoupled and E2E, each trained from
several seeds on the same data with the same preset and epochs, evaluated offline on val, and
reported per command type as mean ± spread.

Only the training seed changes (weights' initialisation, batch order); the dataset is the recipe's
(or one given) and is the same for every model, so a spread is what the seed alone moves. A
difference between two methods is said to exceed the spread when their ranges over the seeds do
not overlap: every seed of one beats every seed of the other. `lego-drive model seeds` writes
`seeds.json`, `seeds.md` and `seeds.png`; a killed run started again resumes (training from each
`last.pt`, a seed whose evaluation is written is kept; a seed trained on another dataset is refused,
so a seed's folder kept from an earlier run counts only if its data was this run's). The
comparison is written again as each seed after the first finishes, so a run killed before its
last seed leaves the spread of the seeds it finished (`seeds_requested` says what was asked).
"""
from __future__ import annotations

import json
import math
import statistics
from dataclasses import dataclass, replace
from pathlib import Path

METHODS = ("cascade", "decoupled", "e2e")
TYPES = ("I", "II", "III", "all")
DATA_FILE = "dataset.json"  # in each seed's folder: the content hash of the dataset it was trained on
# the figures compared: the paper's table columns and the goal network's own; True where higher is better
METRICS = {"sr_3m": True, "sr_2m": True, "min_fde_m": False, "min_fde_gt_m": False, "smoothness": False,
           "mask_iou": True, "goal_px_err": False}


class SeedsError(ValueError):
    """A request the comparison cannot run (checked before anything is written)."""


@dataclass(frozen=True)
class SeedsRequest:
    seeds: tuple[int, ...] = (0, 1, 2)
    methods: tuple[str, ...] = METHODS
    recipe: str = "shipped"  # its dataset, preset and epochs
    data: str | None = None  # an existing dataset to train on instead of making the recipe's


def check(req: SeedsRequest):
    """The recipe; SeedsError for too few or repeated seeds, an unknown method or recipe, or a data folder
    without a dataset."""
    from scenario_suite.model_recipe import RecipeError, recipe

    if len(req.seeds) < 2 or len(set(req.seeds)) != len(req.seeds) or any(
            not isinstance(s, int) or s < 0 for s in req.seeds):
        raise SeedsError(f"a spread needs two or more distinct seeds (0 or more), not {list(req.seeds)}")
    bad = [m for m in req.methods if m not in METHODS]
    if bad or not req.methods:
        raise SeedsError(f"unknown method(s) {bad or list(req.methods)}; methods: {', '.join(METHODS)}")
    if req.data is not None and not (Path(req.data) / "manifest.json").is_file():
        raise SeedsError(f"{req.data} holds no dataset (no manifest.json): make one with `lego-drive dataset make`")
    try:
        return recipe(req.recipe)
    except RecipeError as e:
        raise SeedsError(str(e)) from None


def run_seeds(out: str | Path, req: SeedsRequest, progress: bool = True) -> dict:
    """Every seed's models into `out`/seed<S>/, their offline figures, and the comparison (also written)."""
    from lego_drive.data.records import read_manifest
    from lego_drive.evaluate import evaluate
    from lego_drive.train import train_all
    from scenario_suite.model_recipe import make_recipe_dataset, recipe_train_config

    rc = check(req)
    out = Path(out)
    data = Path(req.data) if req.data else out / "data"
    if (data / "manifest.json").is_file():  # a given dataset, or the run's own already made
        _same_data(out, req.seeds, read_manifest(data)["content_hash"])
    out.mkdir(parents=True, exist_ok=True)
    if req.data is None:
        make_recipe_dataset(rc, data, progress)
    dataset_hash = read_manifest(data)["content_hash"]
    _same_data(out, req.seeds, dataset_hash)
    base = recipe_train_config(rc)
    runs = {}
    for seed in req.seeds:
        folder = out / f"seed{seed}"
        done = folder / "eval" / "metrics.json"
        if not done.is_file() or not set(req.methods) <= set(json.loads(done.read_text())):  # a method added later
            modes = tuple(m for m in METHODS if m in req.methods)
            trained = train_all(data, folder, replace(base, seed=seed), progress=progress, modes=modes)
            evaluate(data, {m: folder / m / "checkpoint.pt" for m in modes}, folder / "eval", split="val")
            (folder / "train_seconds.json").write_text(json.dumps(
                {m: trained[m]["total_train_seconds"] for m in modes}))
            (folder / DATA_FILE).write_text(json.dumps({"dataset_hash": dataset_hash}))
        runs[seed] = json.loads(done.read_text())
        if len(runs) >= 2:  # a run killed before its last seed still leaves the spread of those done
            result = _write(out, {"recipe": rc.name, "dataset_hash": dataset_hash, "seeds": list(runs),
                                  "seeds_requested": list(req.seeds), "methods": list(req.methods),
                                  "preset": base.preset}, runs)
    return result


def _write(out: Path, head: dict, runs: dict) -> dict:
    """The comparison of the seeds in `runs` as seeds.json, seeds.md and seeds.png in `out`."""
    result = {**head, **compare({s: {m: r[m] for m in head["methods"]} for s, r in runs.items()})}
    (out / "seeds.json").write_text(json.dumps(result, indent=2, sort_keys=True))
    (out / "seeds.md").write_text(seeds_markdown(result))
    plot_seeds(result, out / "seeds.png")
    return result


def _same_data(out: Path, seeds, dataset_hash: str) -> None:
    """SeedsError if a seed begun in `out` was trained on another dataset: a spread over models that
    saw different data measures the data too, not the seed alone. A seed folder kept from another
    run (another session's evaluation, say) is checked the same way."""
    for seed in seeds:
        f = out / f"seed{seed}" / DATA_FILE
        if f.is_file() and (old := json.loads(f.read_text()).get("dataset_hash")) != dataset_hash:
            raise SeedsError(f"seed {seed} in {out} was trained on dataset {str(old)[:12]}…, not this run's "
                             f"{dataset_hash[:12]}…: run the comparison into another --out")


def chance_apart(n: int) -> float:
    """How often two methods' ranges over `n` seeds each fail to overlap when the method makes no
    difference (all 2n figures exchangeable): one of the two orders in which every figure of one
    method lies above every figure of the other, 2 (n!)^2 / (2n)!: 1/3 at 2 seeds, 1/10 at 3."""
    return 2 * math.factorial(n) ** 2 / math.factorial(2 * n)


def compare(runs: dict[int, dict[str, dict]]) -> dict:
    """{"stats": {method: {type: {metric: {mean, sd, min, max, values}}}}, "differences": [...]} from
    {seed: {method: {type: {metric: value}}}}; a difference is each pair of methods on each type and
    metric, `exceeds_spread` when their ranges over the seeds do not overlap."""
    seeds = sorted(runs)
    methods = list(runs[seeds[0]])
    stats: dict = {}
    for m in methods:
        for t in TYPES:
            for k in METRICS:
                vals = [runs[s][m].get(t, {}).get(k) for s in seeds]
                if any(not isinstance(v, (int, float)) for v in vals):
                    continue
                stats.setdefault(m, {}).setdefault(t, {})[k] = {
                    "mean": round(statistics.fmean(vals), 4), "sd": round(statistics.stdev(vals), 4),
                    "min": round(min(vals), 4), "max": round(max(vals), 4), "values": [round(v, 4) for v in vals]}
    diffs = []
    for i, a in enumerate(methods):
        for b in methods[i + 1:]:
            for t in TYPES:
                for k, higher in METRICS.items():
                    sa, sb = stats.get(a, {}).get(t, {}).get(k), stats.get(b, {}).get(t, {}).get(k)
                    if sa is None or sb is None:
                        continue
                    apart = sa["min"] > sb["max"] or sb["min"] > sa["max"]
                    better = None
                    if apart:
                        better = a if (sa["mean"] > sb["mean"]) == higher else b
                    diffs.append({"a": a, "b": b, "type": t, "metric": k, "delta": round(sa["mean"] - sb["mean"], 4),
                                  "exceeds_spread": apart, "better": better})
    return {"stats": stats, "differences": diffs, "chance_apart": round(chance_apart(len(seeds)), 4)}


def seeds_markdown(result: dict) -> str:
    stats, n = result["stats"], len(result["seeds"])
    asked = result.get("seeds_requested", result["seeds"])
    partial = (f" (so far: {len(asked) - n} of the {len(asked)} requested still to train)"
               if len(asked) > n else "")
    lines = [f"# Cascade, Decoupled and E2E over {n} seeds ({result['recipe']} recipe, {result['preset']})", "",
             f"Dataset `{result['dataset_hash']}` for every model; seeds {', '.join(map(str, result['seeds']))}{partial}; "
             "mean ± sample standard deviation over the seeds (seeds.png: bars from the lowest to the highest).", ""]
    for t in TYPES:
        lines += [f"## Type {t}" if t != "all" else "## All types", "",
                  "| method | " + " | ".join(METRICS) + " |", "| " + " | ".join(["---"] * (1 + len(METRICS))) + " |"]
        for m in result["methods"]:
            cells = []
            for k in METRICS:
                s = stats.get(m, {}).get(t, {}).get(k)
                cells.append("" if s is None else f"{s['mean']:.3f} ± {s['sd']:.3f}")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    apart = [d for d in result["differences"] if d["exceeds_spread"]]
    lines += ["## Differences that exceed the spread (the seeds' ranges do not overlap)", ""]
    p = chance_apart(n)
    lines += [f"With {n} seeds a method, two methods that do not differ at all part by chance in {p:.0%} of "
              f"comparisons: about {p * len(result['differences']):.0f} of these {len(result['differences'])} "
              f"would, so a single one is weak evidence; {len(apart)} did.", ""]
    lines += [f"- type {d['type']}, {d['metric']}: {d['better']} better ({d['a']} − {d['b']} = {d['delta']:+.4f})"
              for d in apart] or ["- none: every difference between the methods is within what the seed moves"]
    return "\n".join(lines) + "\n"


def plot_seeds(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = ("sr_3m", "min_fde_m", "mask_iou")
    fig, axes = plt.subplots(1, len(shown), figsize=(3.4 * len(shown), 3.2), dpi=120)
    width = 0.8 / len(result["methods"])
    for ax, k in zip(axes, shown):
        for j, m in enumerate(result["methods"]):
            xs, ys, lo, hi = [], [], [], []
            for i, t in enumerate(TYPES):
                s = result["stats"].get(m, {}).get(t, {}).get(k)
                if s is None:
                    continue
                xs.append(i + (j - (len(result["methods"]) - 1) / 2) * width)
                ys.append(s["mean"])
                lo.append(s["mean"] - s["min"])
                hi.append(s["max"] - s["mean"])
            ax.bar(xs, ys, width, yerr=[lo, hi], capsize=2, label=m)
        ax.set_xticks(range(len(TYPES)), TYPES)
        ax.set_title(k + (" (higher is better)" if METRICS[k] else " (lower is better)"), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{len(result['seeds'])} seeds each: mean, bars from min to max", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
