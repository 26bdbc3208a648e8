"""The generalisation curve MetaDrive measures: the learned agent's held-out closed-loop success
against how many generated towns it was trained on, at the same frame budget.

Each point is the recipe (`model_recipe.RECIPES`) with its towns made the six towns and gen:0 to
gen:N-1: its own dataset, goal module and E2E (`make_model`, no dev loop), then every suite of the
request with that checkpoint (test suites only: the curve is a held-out figure, nothing is tuned on
it). `lego-drive model curve` writes `curve.json`, `curve.md` and `curve.png`; a killed run started
again resumes (each point's steps resume, each suite measured is kept). A suite added to the request
is measured on a kept point whose checkpoint is still in its folder, and left blank where only the
point's row survives.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path


class CurveError(ValueError):
    """A request the curve cannot run (checked before anything is written)."""


@dataclass(frozen=True)
class CurveRequest:
    points: tuple[int, ...] = (0, 20, 50, 200)  # generated dev towns added to the six
    recipe: str = "shipped"
    suites: tuple[str, ...] = ("test", "generated_test")
    workers: int = 2


def check(req: CurveRequest) -> list:
    """The request's suites, loaded; CurveError for bad points, an unknown recipe or a non-test suite."""
    from scenario_suite.model_recipe import RecipeError, recipe
    from scenario_suite.splits import UNSEEN_DEV_GEN_MIN
    from scenario_suite.suite import SuiteError, load_suite

    if not req.points or any(not isinstance(n, int) or n < 0 for n in req.points):
        raise CurveError(f"points are counts of generated towns (0 or more), not {list(req.points)}")
    if max(req.points) > UNSEEN_DEV_GEN_MIN:
        raise CurveError(f"at most {UNSEEN_DEV_GEN_MIN} generated towns may be trained on (gen:0-"
                         f"{UNSEEN_DEV_GEN_MIN - 1}; the dev towns from gen:{UNSEEN_DEV_GEN_MIN} on stay unseen)")
    try:
        recipe(req.recipe)
        suites = [load_suite(name) for name in req.suites]
    except (RecipeError, SuiteError) as e:
        raise CurveError(str(e)) from None
    for s in suites:
        if s.split != "test":
            raise CurveError(f"suite {s.name} is a {s.split} suite: the curve reports held-out (test) figures")
    return suites


def point_recipe(base, n: int):
    """`base` trained on its hand-made towns and the first `n` generated dev towns."""
    own = tuple(t for t in base.towns if not t.startswith("gen:"))
    return replace(base, name=f"{base.name}+gen{n}", towns=own + tuple(f"gen:{i}" for i in range(n)))


def run_curve(out: str | Path, req: CurveRequest, progress: bool = True) -> dict:
    """Every point of `req` into `out`/gen<N>/; the curve (also written as curve.json, .md, .png)."""
    from scenario_suite.model_recipe import make_model, recipe

    suites = check(req)
    out = Path(out)
    _same_generator(out, req.points)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "curve.json"
    done = {p["generated_towns"]: p for p in json.loads(path.read_text())["points"]} if path.is_file() else {}
    base = recipe(req.recipe)
    points = []

    def save() -> dict:
        curve = {"recipe": req.recipe, "points": sorted(points, key=lambda p: p["generated_towns"])}
        path.write_text(json.dumps(curve, indent=2, sort_keys=True))
        return curve

    for n in req.points:
        rc = point_recipe(base, n)
        folder = out / f"gen{n}"
        if n in done and done[n].get("recipe_towns") == list(rc.towns):
            row = _with_kinds(done[n], folder)
            checkpoint = _kept_checkpoint(folder)
        else:
            card = make_model(folder, rc, progress=progress, run_dev=False, run_test=False)
            row = {"generated_towns": n, "recipe_towns": list(rc.towns), "dataset_hash": card["dataset_hash"],
                   "train_seconds": card["train_seconds"], "offline_sr_3m": card["offline"].get("sr_3m"),
                   "suites": {}}
            checkpoint = folder / card["checkpoint"]
        points.append(row)
        for suite in suites:
            if suite.name in row["suites"] or checkpoint is None:
                continue  # measured already, or a kept point whose checkpoint is gone: left blank
            row["suites"][suite.name] = _held_out(suite, checkpoint, folder / suite.name, req.workers, progress)
            save()  # after every suite: a killed run keeps what it measured
        save()
    curve = save()
    (out / "curve.md").write_text(curve_markdown(curve))
    plot_curve(curve, out / "curve.png")
    return curve


def _same_generator(out: Path, points) -> None:
    """CurveError if a point already begun in `out` drew its data with other dataset code: a curve
    whose points come from two generators compares them, not the towns (checked before anything runs)."""
    from scenario_suite.dataset.make import REQUEST_FILE, generator_hash

    today = generator_hash()
    for n in points:
        f = out / f"gen{n}" / "data" / REQUEST_FILE
        if f.is_file() and (old := json.loads(f.read_text()).get("generator")) != today:
            raise CurveError(f"point {n} in {out} was drawn by other dataset code (generator {old}, today's "
                             f"{today}): run the curve into another --out")


def _kept_checkpoint(folder: Path) -> Path | None:
    """A kept point's checkpoint, where its run folder still holds it (to measure a suite added to the
    request since); None where only its row survives (a curve.json copied from the docs)."""
    card = folder / "model_card.json"
    if not card.is_file():
        return None
    checkpoint = folder / json.loads(card.read_text())["checkpoint"]
    return checkpoint if checkpoint.is_file() else None


def _held_out(suite, checkpoint: Path, out: Path, workers: int, progress: bool) -> dict:
    from scenario_suite.model_recipe import learned_closed_loop, suite_figures

    return suite_figures(learned_closed_loop(suite, checkpoint, out, workers, progress))


def _with_kinds(point: dict, folder: Path) -> dict:
    """A kept point whose suite rows predate the per-kind figures, re-summarised from the results
    its run left in `folder` (nothing is driven again); rows without results stay as they are."""
    from scenario_suite.batch import ResultsLog
    from scenario_suite.model_recipe import suite_figures
    from scenario_suite.suite import summarise

    rows = {}
    for name, row in point["suites"].items():
        f = folder / name / "results.jsonl"
        if "by_kind" not in row and f.is_file():
            row = suite_figures(summarise(list(ResultsLog(f).results.values())))
        rows[name] = row
    return {**point, "suites": rows}


def curve_markdown(curve: dict) -> str:
    names = sorted({k for p in curve["points"] for k in p["suites"]})
    head = "| generated towns | towns | offline sr 3 m | " + " | ".join(names) + " |"
    rows = [head, "| " + " | ".join(["---"] * (3 + len(names))) + " |"]
    for p in curve["points"]:
        cells = []
        for k in names:
            r = p["suites"].get(k)
            cells.append("" if r is None else f"{r['success_rate']:.3f} ({r['episodes']} ep., {r['collisions']} coll., "
                                              f"{r['collisions_pedestrian']} people)")
        sr = p["offline_sr_3m"]
        rows.append(f"| {p['generated_towns']} | {len(p['recipe_towns'])} | {'' if sr is None else f'{sr:.3f}'} | "
                    + " | ".join(cells) + " |")
    text = f"# Generalisation curve ({curve['recipe']} recipe, same frame budget at every point)\n\n" + "\n".join(rows) + "\n"
    for k in names:
        text += _kinds_markdown(k, curve["points"])
    return text


def _kinds_markdown(name: str, points: list[dict]) -> str:
    """Success per command kind on suite `name`, one column per point (what the totals average over)."""
    rows = {p["generated_towns"]: p["suites"].get(name, {}).get("by_kind") for p in points}
    kinds = sorted({k for r in rows.values() if r for k in r})
    if not kinds:
        return ""
    lines = [f"\n## {name}: success per command kind\n", "| kind | " + " | ".join(f"+{n}" for n in rows) + " |",
             "| " + " | ".join(["---"] * (1 + len(rows))) + " |"]
    for k in kinds:
        cells = [f"{r[k]['success']}/{r[k]['episodes']}" if r and k in r else "" for r in rows.values()]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_curve(curve: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=120)
    xs = [p["generated_towns"] for p in curve["points"]]
    for name in sorted({k for p in curve["points"] for k in p["suites"]}):
        ys = [p["suites"].get(name, {}).get("success_rate") for p in curve["points"]]
        ax.plot(xs, ys, marker="o", label=name)
    ax.set_xscale("symlog", linthresh=10)
    ax.set_xticks(xs, [str(x) for x in xs])
    ax.set_xlabel("generated towns trained on (beside the six)")
    ax.set_ylabel("closed-loop success (held out)")
    ax.set_ylim(0.0, 1.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(f"Generalisation ({curve['recipe']} recipe, same frames)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
