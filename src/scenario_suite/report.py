"""`lego-drive suite report RUN`: report.md with tables by slice, PNG plots, and the failed
episodes' camera strips and top-down pictures."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from scenario_suite.regression import METRICS, SLICES, load_run, slice_values
from scenario_suite.suite import summarise

MAX_FAILURES_SHOWN = 12
TABLE_METRICS = ("success_rate", "success_2m_rate", "driving_score", "collisions", "offroad",
                 "final_goal_distance_m", "sim_seconds")


def _cell(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def _eid(episode_id: str) -> str:
    """An episode id as a table cell: its fields joined by " / " (a "|" would split the cell)."""
    return episode_id.replace("|", " / ")


def _plots(results: list[dict], slices: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    dims = [s for s in SLICES if any(k[0] == s for k in slices)]
    if dims:
        fig, axes = plt.subplots(1, len(dims), figsize=(3.2 * len(dims) + 1, 3.4), squeeze=False)
        for ax, dim in zip(axes[0], dims):
            keys = sorted(k for k in slices if k[0] == dim)
            vals = [slices[k]["success_rate"] * 100 for k in keys]
            ax.bar(range(len(keys)), vals, color="#3b7dd8")
            ax.set_xticks(range(len(keys)), [k[1] for k in keys], rotation=45, ha="right", fontsize=8)
            ax.set_ylim(0, 105)
            ax.set_title(dim.replace("_", " "), fontsize=10)
            ax.grid(axis="y", alpha=0.3)
        axes[0][0].set_ylabel("success %")
        fig.tight_layout()
        fig.savefig(out / "success_by_slice.png", dpi=110)
        plt.close(fig)
        names.append("success_by_slice.png")
    d = [r["final_goal_distance_m"] for r in results if isinstance(r.get("final_goal_distance_m"), (int, float))]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    if d:
        ax.hist(d, bins=40, color="#4a9d5b")
    ax.axvline(3.0, color="k", ls="--", lw=1, label="success radius 3 m")
    ax.set_xlabel("final distance to the goal (m)")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "final_distance.png", dpi=110)
    plt.close(fig)
    names.append("final_distance.png")
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    axes[0].hist([r.get("wall_seconds") or 0.0 for r in results], bins=40, color="#d8893b")
    axes[0].set_xlabel("wall time per episode (s)")
    axes[1].hist([r.get("sim_seconds") or 0.0 for r in results], bins=40, color="#8a5bd8")
    axes[1].set_xlabel("simulated time per episode (s)")
    axes[0].set_ylabel("episodes")
    fig.tight_layout()
    fig.savefig(out / "time_per_episode.png", dpi=110)
    plt.close(fig)
    names.append("time_per_episode.png")
    return names


def write_report(run_dir: Path, out: Path | None = None) -> Path:
    run_dir, meta, results = load_run(run_dir)
    if not results:
        raise ValueError(f"{run_dir}: no results yet")
    out = Path(out) if out else run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(results)
    slices = slice_values(results)
    plots = _plots(results, slices, out)
    md = [f"# Suite report: {meta.get('name', run_dir.name)}", "",
          f"{summary['episodes']} episodes, agent `{meta.get('agent', results[0].get('agent', '?'))}`, code "
          f"`{meta.get('code_hash', '?')}`, suite `{meta.get('suite_hash', '?')}`.", "",
          "| success | success 2 m | driving score | route completion | collisions | red lights | off-road | "
          "errors | crashes |", "|---|---|---|---|---|---|---|---|---|",
          f"| {summary['success_rate']:.3f} | {summary['success_2m_rate']:.3f} | {_cell(summary['driving_score'])} | "
          f"{_cell(summary['route_completion'])} | {summary['collisions']} | {summary['red_light_runs']} | "
          f"{summary['offroad']} | {summary['errors']} | {summary['crashes']} |", ""]
    terms: dict[str, int] = {}
    for r in results:
        terms[r["termination"]] = terms.get(r["termination"], 0) + 1
    md += ["Terminations: " + ", ".join(f"{k} {v}" for k, v in sorted(terms.items(), key=lambda kv: -kv[1])), ""]
    md += [f"![{p}]({p})" for p in plots] + [""]
    for dim in SLICES:
        keys = sorted(k for k in slices if k[0] == dim)
        if not keys:
            continue
        md += [f"## By {dim.replace('_', ' ')}", "", "| " + dim + " | episodes | " +
               " | ".join(m.replace("_", " ") for m in TABLE_METRICS) + " |",
               "|---" * (len(TABLE_METRICS) + 2) + "|"]
        for k in keys:
            row = slices[k]
            md.append(f"| {k[1]} | {row['episodes']} | " + " | ".join(_cell(row[m]) for m in TABLE_METRICS) + " |")
        md.append("")
    failed = [r for r in results if not r["success"]]
    md += [f"## Failed episodes ({len(failed)})", ""]
    if failed:
        md += ["| episode | termination | final distance (m) | error |", "|---|---|---|---|"]
        for r in failed[:100]:
            err = (r.get("error") or r.get("refusal") or "").replace("|", "/").replace("\n", " ")[:120]
            md.append(f"| {_eid(r['episode_id'])} | {r['termination']} | {_cell(r.get('final_goal_distance_m'))} | {err} |")
        md.append("")
        shown = [r for r in failed if r.get("media") and (run_dir / r["media"]).is_dir()][:MAX_FAILURES_SHOWN]
        if shown:
            (out / "failures").mkdir(exist_ok=True)
            md += [f"Camera strips (true goal green, predicted blue) and top-down views of the first {len(shown)}:", ""]
        for r in shown:
            src = run_dir / r["media"]
            tag = Path(r["media"]).name
            md.append(f"### {_eid(r['episode_id'])} ({r['termination']})")
            for pic in ("camera_strip.png", "topdown.png"):
                if (src / pic).exists():
                    shutil.copyfile(src / pic, out / "failures" / f"{tag}_{pic}")
                    md.append(f"![{pic}](failures/{tag}_{pic})")
            md.append("")
    md += ["## Metrics", "", "Success: stopped (or passed, or slowed) within 3 m of the true goal, every step of a "
           "composite done. Driving score: route completion x the infraction penalties (`cosim/infractions.py`). "
           "Slices are compared by `lego-drive suite compare` with the tolerances of the suite file: " +
           ", ".join(f"`{m}`" for m in METRICS) + "."]
    (out / "report.md").write_text("\n".join(md) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return out / "report.md"
