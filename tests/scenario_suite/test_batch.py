"""Suites at scale: the shipped library, crash-safe resume, validation, compare, monitors, Ray."""
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cosim.episode import EpisodeConfig
from cosim.result import TIMING_KEYS
from scenario_suite.batch import Task, run_suite, run_task
from scenario_suite.cli import main
from scenario_suite.suite import SuiteError, library_suites, load_suite, summarise

ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}


def _same(a: list[dict], b: list[dict]) -> bool:
    strip = lambda rs: [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rs]
    return strip(a) == strip(b)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    assert main(["suite", "run", "smoke", "--out", str(out), "--workers", "2", "--quiet"]) == 0
    order = {eid: i for i, (eid, _) in enumerate(load_suite("smoke").episodes())}
    lines = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    return out, sorted(lines, key=lambda r: order[r["episode_id"]])  # in suite order


def test_the_library_ships_smoke_regression_and_full(capsys):
    assert {"smoke", "regression", "full"} <= set(library_suites())
    assert main(["suite", "list"]) == 0
    assert "regression" in capsys.readouterr().out
    reg = load_suite("regression")
    assert len(reg.towns) == 6 and len(reg.traffic) == 4 and len(reg.weather) == 5 and len(reg.seeds) >= 2


@pytest.mark.sim
def test_the_smoke_suite_runs_end_to_end(smoke_run):
    out, results = smoke_run
    s = json.loads((out / "summary.json").read_text())
    assert s["episodes"] == len(load_suite("smoke").episodes()) == len(results)
    assert s["success_rate"] >= 0.85 and s["errors"] == 0 and s["crashes"] == 0
    assert all("infractions" in r and 0.0 <= r["driving_score"] <= 1.0 for r in results)
    meta = json.loads((out / "suite.json").read_text())
    assert meta["code_hash"] and meta["suite_hash"] and meta["tolerances"]
    assert meta["agent"] == load_suite("smoke").agent and meta["agent_options"] == load_suite("smoke").agent_options


@pytest.mark.sim
def test_resume_after_sigkill_equals_an_uninterrupted_run(smoke_run, tmp_path):
    _, whole = smoke_run
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "scenario_suite.cli", "suite", "run", "smoke", "--out", str(out), "--workers", "2",
           "--quiet"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    results = out / "results.jsonl"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        if results.exists() and len(results.read_bytes().splitlines()) >= 4:
            break
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and its workers, mid-run
    proc.wait()
    n_before = len(results.read_bytes().splitlines())
    assert 4 <= n_before < len(whole)
    with pytest.raises(SuiteError, match="--resume"):
        run_suite(load_suite("smoke"), out, progress=False, monitor=False)
    assert main(["suite", "run", "smoke", "--out", str(out), "--workers", "2", "--quiet", "--resume"]) == 0
    lines = [json.loads(x) for x in results.read_text().splitlines()]
    ids = [r["episode_id"] for r in lines]
    assert len(ids) == len(set(ids)) == len(whole)
    order = {r["episode_id"]: i for i, r in enumerate(whole)}
    assert _same(sorted(lines, key=lambda r: order[r["episode_id"]]), whole)
    assert summarise(lines) == summarise(whole)


@pytest.mark.sim
def test_a_resume_refuses_a_changed_suite_or_code(smoke_run, tmp_path):
    src, _ = smoke_run
    out = tmp_path / "copy"
    out.mkdir()
    for f in ("results.jsonl", "suite.json"):
        (out / f).write_bytes((src / f).read_bytes())
    meta = json.loads((out / "suite.json").read_text())
    (out / "suite.json").write_text(json.dumps({**meta, "code_hash": "0" * 16}))
    with pytest.raises(SuiteError, match="the code changed"):
        run_suite(load_suite("smoke"), out, progress=False, resume=True, monitor=False)
    changed = load_suite("smoke")
    changed.seeds = [0, 1, 2]
    (out / "suite.json").write_text(json.dumps(meta))
    with pytest.raises(SuiteError, match="the suite file changed"):
        run_suite(changed, out, progress=False, resume=True, monitor=False)
    rs = run_suite(changed, out, progress=False, resume=True, force=True, monitor=False)
    assert len(rs) == len(changed.episodes()) and json.loads((out / "suite.json").read_text())["mixed_with"]


@pytest.mark.sim
def test_a_cut_line_is_dropped_and_rerun(smoke_run, tmp_path):
    src, whole = smoke_run
    out = tmp_path / "cut"
    out.mkdir()
    lines = (src / "results.jsonl").read_bytes().splitlines(keepends=True)
    (out / "results.jsonl").write_bytes(b"".join(lines[:5]) + lines[5][:40])  # killed mid-write
    (out / "suite.json").write_bytes((src / "suite.json").read_bytes())
    rs = run_suite(load_suite("smoke"), out, progress=False, resume=True, monitor=False)
    assert _same(rs, whole)
    assert all(json.loads(x) for x in (out / "results.jsonl").read_text().splitlines())


@pytest.mark.parametrize("body,msg", [
    ('name = "x"\ncommands = ["Keep the lane"]\ntowns = ["grid"]\nseeds = [0, -1]\n', "seeds[1] = -1: expected an integer >= 0"),
    ('name = "x"\ncommands = ["Keep the lane"]\ntowns = ["grid"]\nworkers = 3\n', "unknown key 'workers'"),
    ('name = "x"\ncommands = "Keep the lane"\ntowns = ["grid"]\n', "commands = 'Keep the lane': expected a list"),
    ('name = "x"\ncommands = ["Keep the lane"]\ntowns = ["grid"]\nmax_sim_s = -3\n', "max_sim_s = -3"),
    ('name = "x"\ncommands = ["Keep the lane"]\ntowns = ["grid"]\n[thresholds]\nsucess_rate = 0.9\n',
     "thresholds.sucess_rate: unknown"),
    ('name = "x"\ncommands = ["Keep the lane"]\ntowns = ["grid"]\nagent = "pilot"\n', "agent = 'pilot': unknown agent 'pilot'; available: oracle, planner, lego-drive"),
    ('name = "x"\ncommands = ["Keep the lane"]\ntowns = ["grid"]\n[tolerances]\ncollisions = "one"\n',
     "tolerances.collisions = 'one': expected a number"),
])
def test_a_broken_suite_file_names_the_field(tmp_path, capsys, body, msg):
    f = tmp_path / "broken.toml"
    f.write_text(body)
    assert main(["suite", "run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert msg in err and str(f) in err


@pytest.mark.parametrize("argv,msg", [
    (["--run-id", "../../x"], "run_id"), (["--max-sim-s", "-3"], "max_sim_s = -3.0: expected"),
    (["--agent-timeout-s", "0"], "agent_timeout_s = 0.0: expected"), (["--seed", "-2"], "seed = -2")])
def test_run_checks_its_arguments_before_anything_starts(tmp_path, capsys, argv, msg):
    out = tmp_path / "never"
    assert main(["run", "--town", "grid", "--transport", "inproc", "--out", str(out), *argv]) == 2
    assert msg in capsys.readouterr().err and not out.exists()


def test_compare_exits_1_on_an_injected_regression_and_0_on_a_clean_run(smoke_run, tmp_path, capsys):
    src, whole = smoke_run
    assert main(["suite", "compare", str(src), str(src)]) == 0
    assert "no regressions" in capsys.readouterr().out
    assert main(["suite", "baseline", str(src), "--name", "smoke-1", "--baselines", str(tmp_path / "b")]) == 0
    worse = tmp_path / "worse"
    worse.mkdir()
    (worse / "suite.json").write_bytes((src / "suite.json").read_bytes())
    broken = [dict(r) for r in whole]
    broken[0].update(success=False, success_2m=False, termination="collision", collisions=1)
    (worse / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in broken))
    assert main(["suite", "compare", str(worse), "smoke-1", "--baselines", str(tmp_path / "b")]) == 1
    out = capsys.readouterr().out
    assert "success_rate" in out and "collisions" in out and broken[0]["episode_id"] in out


@pytest.mark.sim
def test_the_report_has_tables_and_plots(smoke_run, tmp_path):
    src, _ = smoke_run
    assert main(["suite", "report", str(src), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## By town" in md and "## By command kind" in md
    for png in ("success_by_slice.png", "final_distance.png", "time_per_episode.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 5000 and f"({png})" in md


def test_a_crashing_agent_is_recorded_and_the_suite_goes_on():
    r = run_task(Task("x|1", EpisodeConfig(town="grid", command="Keep the lane"), "pilot", "inproc", ""))
    assert r["termination"] == "crash" and "unknown agent 'pilot'" in r["error"] and r["episode_id"] == "x|1"


@pytest.mark.sim
def test_a_monitor_started_mid_run_sees_the_later_episodes(tmp_path):
    from lego_protocol.access import Grant
    from lego_protocol.client import MonitorClient

    suite = load_suite("smoke")
    suite.towns = ["grid"]
    out = tmp_path / "watched"
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("r", run_suite(suite, out, progress=False)))
    th.start()
    grant, results = out / "monitor.grant.json", out / "results.jsonl"
    while th.is_alive() and not (results.exists() and len(results.read_bytes().splitlines()) >= 2):
        time.sleep(0.01)
    mon = MonitorClient(Grant.from_json(grant.read_text()))
    joined_after = len(results.read_bytes().splitlines())
    th.join(timeout=120)
    time.sleep(0.5)
    mon.close()
    seen = []
    while not mon.messages.empty():
        seen.append(mon.messages.get()[1])
    finished = [m.episode_id for m in seen if getattr(m, "state", "") == "finished"]
    order = [r["episode_id"] for r in [json.loads(x) for x in results.read_text().splitlines()]]
    assert finished and set(finished) <= set(order[joined_after - 1:])  # later episodes, not earlier ones
    assert finished[-1] == order[-1]
    assert any(getattr(m, "state", "") == "running" and m.real_time_factor > 0 for m in seen)
    assert any(getattr(m, "state", "") == "done" for m in seen)


@pytest.mark.sim
def test_ray_on_a_local_2_cpu_cluster_equals_the_pool(smoke_run, tmp_path):
    pytest.importorskip("ray")
    from lego_protocol.access import Grant
    from lego_protocol.client import MonitorClient

    _, whole = smoke_run
    out, box = tmp_path / "ray", {}

    def watch():  # Ray workers' progress reaches the suite's monitors too
        g = out / "monitor.grant.json"
        while not g.exists():
            time.sleep(0.01)
        box["mon"] = MonitorClient(Grant.from_json(g.read_text()))

    th = threading.Thread(target=watch)
    th.start()
    rs = run_suite(load_suite("smoke"), out, workers=2, progress=False, executor="ray")
    th.join(timeout=30)
    time.sleep(0.3)
    box["mon"].close()
    assert _same(rs, whole)
    states = [m.state for _, m in list(box["mon"].messages.queue) if hasattr(m, "state")]
    assert states.count("finished") >= 1 and "running" in states


def _pool_workers() -> list[int]:
    """Pids of this process's spawn workers (children running multiprocessing's spawn_main)."""
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == me and b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            out.append(int(d.name))
    return out


@pytest.mark.sim
def test_a_worker_killed_mid_suite_is_replaced_and_nothing_is_lost(smoke_run, tmp_path):
    _, whole = smoke_run
    out = tmp_path / "killed-worker"
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("r", run_suite(load_suite("smoke"), out, workers=2,
                                                                           progress=False, monitor=False)))
    th.start()
    results = out / "results.jsonl"
    while th.is_alive() and not (results.exists() and len(results.read_bytes().splitlines()) >= 3):
        time.sleep(0.01)
    victims = _pool_workers()
    assert victims
    os.kill(victims[0], signal.SIGKILL)  # the OOM killer, say
    th.join(timeout=180)
    rs = box["r"]
    ids = [json.loads(x)["episode_id"] for x in results.read_text().splitlines()]
    assert len(ids) == len(set(ids)) == len(whole)
    assert _same(rs, whole)  # the episode it was running ran again in a new pool, to the same result


def test_compare_sees_a_person_hit_though_the_collision_count_is_unchanged():
    from scenario_suite.regression import compare

    def ep(i, **inf):
        return {"episode_id": f"e{i}", "success": True, "success_2m": True, "collisions": 1, "driving_score": 0.5,
                "town": "downtown", "infractions": {"collisions_vehicle": 1, **inf}}

    base = [ep(0), ep(1)]
    run = [ep(0), {**ep(1), "infractions": {"collisions_pedestrian": 1}}]
    rep = compare(run, base)
    assert [r["metric"] for r in rep["regressions"]] == ["collisions_pedestrian"]
    assert compare(base, base)["regressions"] == []


def test_paired_counts_episodes_won_and_lost_and_the_sign_test_tells_churn_from_a_change():
    from scenario_suite.regression import compare, format_table, sign_test_p

    # exact binomial figures: 3 of 4 (the hold-speed trial on dev), 22 of 41 (freeze_within_m 12)
    assert sign_test_p(3, 1) == 0.625 and sign_test_p(1, 3) == 0.625
    assert abs(sign_test_p(22, 19) - 0.7552) < 1e-4
    assert sign_test_p(0, 0) == 1.0 and sign_test_p(10, 0) == 2 / 2 ** 10
    with pytest.raises(ValueError):
        sign_test_p(-1, 2)

    def ep(i, ok):
        return {"episode_id": f"e{i}", "success": ok, "success_2m": ok, "collisions": 0, "town": "grid"}

    base = [ep(i, i >= 10) for i in range(40)]  # e0..e9 failed
    run = [ep(i, True) for i in range(40)] + [ep(99, False)]  # all ten won, none lost; e99 not paired
    rep = compare(run, base)
    assert sorted(rep["newly_succeeded"]) == sorted(f"e{i}" for i in range(10)) and rep["newly_failed"] == []
    assert rep["beyond_churn"] and rep["sign_test_p"] < 0.01
    assert "10 won, 0 lost" in format_table(rep) and "beyond the churn" in format_table(rep)
    even = compare([ep(0, True), ep(10, False)], base)  # one won, one lost
    assert not even["beyond_churn"] and even["sign_test_p"] == 1.0 and "within the churn" in format_table(even)
