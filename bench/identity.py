"""Behaviour unchanged: the same suites, run at this checkout and at another revision, give the
same results.jsonl episode by episode, timings aside.

    python bench/identity.py --against 5a26321                 # smoke, backbones, regression
    python bench/identity.py --against HEAD~3 --suites smoke
    python bench/identity.py --against HEAD~3 --suites generated,pedestrians     # the long ones
    python bench/identity.py compare runs/a runs/b             # two finished runs

The other revision is checked out into a git worktree and run with its own `src/` first on the
path, in this checkout's virtual environment; its runs are kept under --base-out and reused
when complete, so a refactor is checked again without rerunning the reference. Prints one JSON
line per suite and a last one overall; exits 1 when any episode differs.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import ROOT, worktree  # noqa: E402

# what a rerun may change without the behaviour changing: wall-clock timings, and where the
# traceback of a crashed episode points
IGNORED = {"wall_seconds", "loop_wall_seconds", "mean_plan_ms", "plan_ms_p50", "plan_ms_p99", "traceback"}
SUITES = {  # name -> how `lego-drive suite run` names it
    "smoke": "smoke",
    "backbone_oracle": str(ROOT / "suites" / "backbone_oracle.toml"),
    "backbone_planner": str(ROOT / "suites" / "backbone_planner.toml"),
    "backbone_learned": str(ROOT / "suites" / "backbone_learned.toml"),
    "regression": "regression",
    "generated": "generated",  # the generated towns (not run by default: 750 episodes)
    "pedestrians": "pedestrians",  # the living street's people (not run by default: 891 episodes)
}
DEFAULT_SUITES = ("smoke", "backbone_oracle", "backbone_planner", "backbone_learned", "regression")
MAIN = "import sys; from scenario_suite.cli import main; sys.exit(main())"


def load(run: Path, ignore: tuple[str, ...] = ()) -> dict[str, dict]:
    """Each episode's result by id, less the timings and the `ignore`d fields (`a.b`: field b of a)."""
    f = run / "results.jsonl"
    if not f.exists():
        raise SystemExit(f"{run}: no results.jsonl (a suite run's folder)")
    rows = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
    out = {}
    for r in rows:
        r = {k: v for k, v in r.items() if k not in IGNORED}
        for dotted in ignore:
            *path, last = dotted.split(".")
            d = r
            for p in path:
                d = d.get(p, {}) if isinstance(d, dict) else {}
            if isinstance(d, dict):
                d.pop(last, None)
        out[r["episode_id"]] = r
    return out


def compare(a: Path, b: Path, ignore: tuple[str, ...] = ()) -> dict:
    """Episodes only in one run, and those whose fields differ (with the first few fields)."""
    ra, rb = load(a, ignore), load(b, ignore)
    differ = {}
    for eid in sorted(ra.keys() & rb.keys()):
        x, y = ra[eid], rb[eid]
        fields = sorted(f for f in x.keys() | y.keys() if x.get(f) != y.get(f))
        if fields:
            differ[eid] = {f: [x.get(f), y.get(f)] for f in fields[:4]}
    return {"episodes": len(ra.keys() & rb.keys()), "only_a": sorted(ra.keys() - rb.keys()),
            "only_b": sorted(rb.keys() - ra.keys()), "differ": differ}


def run_suite(src: Path, suite: str, out: Path, workers: int, reuse: bool) -> None:
    """One suite at the checkout whose src/ is `src`; with `reuse`, a finished run in `out` is kept
    and a half-finished one completed."""
    if reuse and (out / "summary.json").exists() and (out / "results.jsonl").exists():
        return
    if not reuse and out.exists():
        shutil.rmtree(out)
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-c", MAIN, "suite", "run", suite, "--out", str(out), "--workers", str(workers),
           "--no-monitor", "--quiet"]
    if out.exists():
        cmd += ["--resume", "--force"]
    out.parent.mkdir(parents=True, exist_ok=True)
    # an empty working directory: a run folder named like a library suite must not be read as its file
    with open(out.parent / f"{out.name}.log", "w") as log, tempfile.TemporaryDirectory() as cwd:
        rc = subprocess.run(cmd, env=env, cwd=cwd, stdout=log, stderr=subprocess.STDOUT).returncode
    # 1: a threshold failed, which is a result like any other; but a crash exits 1 too, and writes no summary
    if rc not in (0, 1) or not (out / "summary.json").exists():
        raise SystemExit(f"{suite} at {src}: exit status {rc}; see {out.parent / (out.name + '.log')}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="*", help="compare A B: two finished runs")
    ap.add_argument("--against", help="the revision to compare this checkout with")
    ap.add_argument("--suites", default=",".join(DEFAULT_SUITES),
                    help=f"comma-separated, of {', '.join(SUITES)} (default: {', '.join(DEFAULT_SUITES)})")
    ap.add_argument("--base-out", type=Path, default=ROOT / "runs" / "identity", help="where the runs are kept")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only-base", action="store_true", help="only run (or finish) the reference's suites")
    ap.add_argument("--ignore", default="", help="comma-separated fields a change adds on purpose, "
                    "e.g. infractions.collisions_pedestrian (a.b: field b of a)")
    a = ap.parse_args(argv)
    ignore = tuple(x.strip() for x in a.ignore.split(",") if x.strip())
    if a.runs:
        if a.runs[0] != "compare" or len(a.runs) != 3:
            ap.error("positional use: compare RUN_A RUN_B")
        rep = compare(Path(a.runs[1]), Path(a.runs[2]), ignore)
        print(json.dumps({"bench": "identity", **rep}))
        return int(bool(rep["differ"] or rep["only_a"] or rep["only_b"]))
    if not a.against:
        ap.error("--against REV, or compare RUN_A RUN_B")
    names = [s for s in a.suites.split(",") if s]
    unknown = [s for s in names if s not in SUITES]
    if unknown:
        ap.error(f"unknown suites {unknown}; known: {', '.join(SUITES)}")
    tree = worktree(a.against, a.base_out)
    bad, total = 0, 0
    for name in names:
        base, new = a.base_out / tree.name / name, a.base_out / "here" / name
        run_suite(tree / "src", SUITES[name].replace(str(ROOT), str(tree)), base, a.workers, reuse=True)
        if a.only_base:
            continue
        run_suite(ROOT / "src", SUITES[name], new, a.workers, reuse=False)
        rep = compare(base, new, ignore)
        n_bad = len(rep["differ"]) + len(rep["only_a"]) + len(rep["only_b"])
        bad, total = bad + n_bad, total + rep["episodes"]
        print(json.dumps({"bench": "identity", "suite": name, "against": a.against, "episodes": rep["episodes"],
                          "differ": n_bad, "first": dict(list(rep["differ"].items())[:3])}), flush=True)
    print(json.dumps({"bench": "identity", "against": a.against, "suites": names, "episodes": total,
                      "differ": bad, "identical": bad == 0}))
    return int(bad > 0)


if __name__ == "__main__":
    sys.exit(main())
