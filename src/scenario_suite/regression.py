"""Compare a suite run with a baseline, per metric and per slice, within the suite's tolerances.

Only episodes present in both runs are compared (same ids: same town, command, traffic, look
and seed), so a half-finished run is judged on what it did. Episodes are deterministic: an
unchanged build compares clean against itself.

A changed build moves more than the episodes its change aims at: a new trajectory meets the
traffic differently, so some episodes flip either way (41 of 320 for one threshold on `dev`).
`paired` counts the episodes won and lost and gives the exact two-sided sign test over them, the
rule a threshold change is judged by (docs/agent.md: it moves only when p < 0.1 on `dev`).
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

# metric: (how a slice's value is computed, the result's field (a.b: field b of a), whether higher
# is better, default tolerance)
METRICS = {
    "success_rate": ("rate", "success", True, 0.0),
    "success_2m_rate": ("rate", "success_2m", True, 0.0),
    "driving_score": ("mean", "driving_score", True, 1e-9),
    "collisions": ("count", "collisions", False, 0),
    "collisions_pedestrian": ("count", "infractions.collisions_pedestrian", False, 0),
    "collisions_cyclist": ("count", "infractions.collisions_cyclist", False, 0),
    "crossing_not_yielded": ("count", "infractions.crossing_not_yielded", False, 0),
    "offroad": ("count", "offroad", False, 0),
    "final_goal_distance_m": ("mean", "final_goal_distance_m", False, 1e-9),
    "mean_abs_jerk_mps3": ("mean", "mean_abs_jerk_mps3", False, 1e-9),
    "sim_seconds": ("mean", "sim_seconds", False, 1e-9),
}
SLICES = ("town", "traffic", "weather", "command_kind", "paper_type")


def load_run(path: str | Path, baselines_dir: Path | None = None) -> tuple[Path, dict, list[dict]]:
    """(folder, suite.json, results) of a run folder, or of a stored baseline by name."""
    p = Path(path)
    if not (p / "results.jsonl").exists() and baselines_dir is not None and (baselines_dir / str(path)).is_dir():
        p = baselines_dir / str(path)
    f = p / "results.jsonl"
    if not f.exists():
        raise FileNotFoundError(f"{path}: no results.jsonl there (a suite run's folder, or a baseline's name)")
    results = []
    for line in f.read_text().splitlines():
        try:
            results.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    meta = json.loads((p / "suite.json").read_text()) if (p / "suite.json").exists() else {}
    return p, meta, results


def run_split(meta: dict, results: list[dict]) -> str:
    """The split of a run: what its suite.json and results record (runs made before splits existed
    ran the six towns at dev seeds: "dev"). Raises ValueError for a run that mixes splits."""
    found = {r.get("split") or meta.get("split") or "dev" for r in results} or {meta.get("split") or "dev"}
    if len(found) > 1:
        raise ValueError(f"a run mixes the splits {', '.join(sorted(found))}")
    return found.pop()


def _field(result: dict, path: str):
    for part in path.split("."):
        result = result.get(part) if isinstance(result, dict) else None
    return result


def slice_values(results: list[dict]) -> dict[tuple[str, str], dict]:
    """(slice, value) -> {metric: value, "episodes": n}; ("all", "") is the whole run."""
    groups: dict[tuple[str, str], list[dict]] = {("all", ""): results}
    for r in results:
        for s in SLICES:
            if r.get(s) is not None:
                groups.setdefault((s, str(r[s])), []).append(r)
    for s in SLICES:  # a dimension with one value is the whole run again
        keys = [k for k in groups if k[0] == s]
        if len(keys) == 1:
            del groups[keys[0]]
    out = {}
    for key, rs in groups.items():
        row = {"episodes": len(rs)}
        for m, (how, field, _, _) in METRICS.items():
            vals = [_field(r, field) for r in rs]
            if how == "rate":
                row[m] = sum(bool(v) for v in vals) / len(rs)
            elif how == "count":
                row[m] = sum(int(bool(v)) if isinstance(v, bool) else int(v or 0) for v in vals)
            else:
                nums = [float(v) for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)]
                row[m] = sum(nums) / len(nums) if nums else None
        out[key] = row
    return out


CHURN_P = 0.1  # a sign test's p under this: the wins and losses are told apart from the churn


def sign_test_p(won: int, lost: int) -> float:
    """The exact two-sided sign test's p for `won` against `lost` paired outcomes (ties left out):
    the chance, if either way were as likely, of a split at least this uneven."""
    if won < 0 or lost < 0:
        raise ValueError(f"sign test of {won} won and {lost} lost: counts must be >= 0")
    n, k = won + lost, min(won, lost)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def paired(run: list[dict], base: list[dict]) -> dict:
    """The episodes both runs drove, paired by id: those the run won (success where the baseline
    failed) and lost, and the sign test over them."""
    b_ids = {r["episode_id"]: r for r in base}
    common = [r for r in run if r["episode_id"] in b_ids]
    won = [r["episode_id"] for r in common if r["success"] and not b_ids[r["episode_id"]]["success"]]
    lost = [r["episode_id"] for r in common if b_ids[r["episode_id"]]["success"] and not r["success"]]
    p = sign_test_p(len(won), len(lost))
    return {"episodes": len(common), "won": won, "lost": lost, "sign_test_p": round(p, 4),
            "beyond_churn": p < CHURN_P}


def compare(run: list[dict], base: list[dict], tolerances: dict | None = None) -> dict:
    tol = {m: spec[3] for m, spec in METRICS.items()}
    tol.update({k: v for k, v in (tolerances or {}).items() if k in METRICS})
    min_n = int((tolerances or {}).get("min_slice_episodes", 1))
    b_ids = {r["episode_id"]: r for r in base}
    common = [r for r in run if r["episode_id"] in b_ids]
    now, then = slice_values(common), slice_values([b_ids[r["episode_id"]] for r in common])
    regressions, improvements = [], []
    for key in sorted(now, key=lambda k: (k[0] != "all", k)):
        if key not in then or now[key]["episodes"] < min_n:
            continue
        for m, (_, _, higher_better, _) in METRICS.items():
            a, b = now[key][m], then[key][m]
            if a is None or b is None:
                continue
            worse = (b - a) if higher_better else (a - b)
            row = {"slice": key[0], "value": key[1], "metric": m, "baseline": b, "run": a,
                   "change": a - b, "tolerance": tol[m], "episodes": now[key]["episodes"]}
            if worse > tol[m] + 1e-12:
                regressions.append(row)
            elif worse < -tol[m] - 1e-12:
                improvements.append(row)
    pair = paired(common, base)
    return {"episodes_compared": len(common), "only_in_run": len(run) - len(common),
            "only_in_baseline": len(base) - len(common), "regressions": regressions,
            "improvements": improvements, "newly_failed": pair["lost"], "newly_succeeded": pair["won"],
            "sign_test_p": pair["sign_test_p"], "beyond_churn": pair["beyond_churn"], "tolerances": tol}


def compare_runs(run: str | Path, baseline: str | Path, baselines_dir: Path | None = None) -> dict:
    """`suite compare RUN BASELINE`: tolerances from the run's suite file (recorded in suite.json)."""
    _, meta, results = load_run(run)
    bpath, bmeta, base = load_run(baseline, baselines_dir)
    a, b = run_split(meta, results), run_split(bmeta, base)
    if a != b:
        raise ValueError(f"{run} is a {a} run and {bpath} a {b} run: figures of different splits are not "
                         f"comparable (scenario_suite.splits)")
    rep = compare(results, base, meta.get("tolerances") or {})
    rep["run"], rep["baseline"] = str(run), str(bpath)
    if bmeta.get("code_hash") and bmeta.get("code_hash") == meta.get("code_hash"):
        rep["same_code"] = True
    return rep


def _fmt(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def format_table(rep: dict) -> str:
    lines = [f"compared {rep['episodes_compared']} episodes of {rep.get('run', 'run')} with "
             f"{rep.get('baseline', 'baseline')}"]
    if not rep["regressions"]:
        lines.append("no regressions")
    else:
        lines += [f"{len(rep['regressions'])} regressions:", "",
                  "| slice | metric | baseline | run | change | tolerance | episodes |",
                  "|---|---|---|---|---|---|---|"]
        for r in rep["regressions"]:
            where = r["slice"] if r["slice"] == "all" else f"{r['slice']}={r['value']}"
            lines.append(f"| {where} | {r['metric']} | {_fmt(r['baseline'])} | {_fmt(r['run'])} | "
                         f"{r['change']:+.3f} | {_fmt(r['tolerance'])} | {r['episodes']} |")
    won, lost = rep["newly_succeeded"], rep["newly_failed"]
    if won or lost:
        verdict = "beyond the churn" if rep["beyond_churn"] else "within the churn"
        lines += ["", f"paired: {len(won)} won, {len(lost)} lost against the baseline; sign test p = "
                      f"{rep['sign_test_p']:.3f} (two-sided): {verdict} (told apart at p < {CHURN_P})"]
    if lost:
        lines += ["", f"newly failed episodes ({len(lost)}):"]
        lines += [f"  {e}" for e in lost[:20]]
    if won:
        lines += ["", f"newly succeeded episodes ({len(won)}):"]
        lines += [f"  {e}" for e in won[:20]]
    return "\n".join(lines)


def store_baseline(run: str | Path, name: str, baselines_dir: Path) -> Path:
    """Copy a run's results, suite.json and summary under `baselines_dir`/NAME."""
    import re

    if not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", name) or name.startswith("."):
        raise ValueError(f"baseline name {name!r}: expected 1-64 letters, digits, '.', '-' or '_'")
    src, _, results = load_run(run)
    if not results:
        raise ValueError(f"{run}: no results to keep as a baseline")
    dst = baselines_dir / name
    dst.mkdir(parents=True, exist_ok=True)
    for f in ("results.jsonl", "suite.json", "summary.json"):
        if (src / f).exists():
            shutil.copyfile(src / f, dst / f)
    return dst
