"""One episode through the runner: over zenoh with the agent in its own process, and suites of them."""
import time

import pytest

from cosim.episode import EpisodeConfig
from cosim.result import TIMING_KEYS
from scenario_suite.batch import run_suite
from scenario_suite.runner import run_single
from scenario_suite.suite import load_suite, summarise


def comparable(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in TIMING_KEYS + ("transport",)}


@pytest.mark.sim
def test_zenoh_lockstep_episode_matches_inproc(town_assets, tmp_path):
    cfg = EpisodeConfig(town="grid", command="Stop at the bus stop", traffic="light", seed=0, run_id="t-zenoh")
    z = run_single(cfg, "oracle", "zenoh", tmp_path / "z", assets=town_assets("grid"))
    i = run_single(cfg, "oracle", "inproc", tmp_path / "i", assets=town_assets("grid"))
    assert z["transport"] == "zenoh" and z["success"] and z["rejected_messages"] == 0
    assert comparable(z) == comparable(i)
    for name in ("result.json", "config.json", "camera_strip.png", "topdown.png"):
        assert (tmp_path / "z" / name).stat().st_size > 0


@pytest.mark.sim
def test_killing_the_agent_gives_agent_timeout_without_a_hang(town_assets):
    cfg = EpisodeConfig(town="village", command="Keep the lane", traffic="empty", seed=1, run_id="t-kill",
                        max_sim_s=60.0)
    box = {}

    def started(proc):
        box["proc"] = proc

    def on_obs(obs):
        if obs.step >= 215 and "killed_at" not in box:
            box["proc"].kill()
            box["killed_at"] = time.monotonic()

    r = run_single(cfg, "oracle", "zenoh", assets=town_assets("village"), on_observation=on_obs,
                   on_agent_started=started)
    took = time.monotonic() - box["killed_at"]
    assert r["termination"] == "agent_timeout"
    assert took < 6.0


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    suite = load_suite("suites/backbone_oracle.toml")
    out = tmp_path_factory.mktemp("oracle")
    return suite, out, run_suite(suite, out, workers=2, progress=False)


@pytest.mark.sim
def test_oracle_succeeds_on_the_backbone_set(oracle_run):
    suite, tmp_path, results = oracle_run
    assert len(suite.episodes()) >= 36 and len(suite.towns) == 6 and len(suite.commands) >= 6
    s = summarise(results)
    assert s["errors"] == 0, [r["error"] for r in results if r["error"]]
    assert s["success_rate"] >= 0.9, s
    stopped_hits = [r for r in results if r["collisions"]]
    assert not stopped_hits
    # resuming finds every episode done and runs nothing new
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    run_suite(suite, tmp_path, workers=1, progress=False, resume=True)
    assert (tmp_path / "results.jsonl").read_text().splitlines() == lines


@pytest.mark.sim
def test_planner_agent_succeeds_smoother_than_the_oracle(oracle_run, tmp_path):
    import statistics

    _, _, oracle = oracle_run
    suite = load_suite("suites/backbone_planner.toml")
    planner = run_suite(suite, tmp_path, workers=2, progress=False)
    s = summarise(planner)
    assert s["errors"] == 0 and s["collisions"] == 0
    assert s["success_rate"] >= 0.9, s
    mean = lambda rows, metric: statistics.mean(r[metric] for r in rows)  # noqa: E731
    assert mean(planner, "smoothness_mps2") < mean(oracle, "smoothness_mps2")
    # a finding, not a target: since the oracle passes people slowly and waits at busy crosswalks
    # (2026-12-18) its mean |jerk| here fell from 2.58 to 2.35 m/s^3 and the planner's from 2.56 to
    # 2.48; since it stands at a stop goal it has reached instead of creeping on (5413265) the
    # oracle's is 2.09 and the planner's 2.39: the planner's is no longer the lower (README,
    # Planner); it stays within 20 % of it
    assert mean(planner, "mean_abs_jerk_mps3") < 1.2 * mean(oracle, "mean_abs_jerk_mps3")
