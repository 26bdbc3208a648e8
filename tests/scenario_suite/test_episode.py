import time

import pytest

from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig
from cosim.result import TIMING_KEYS
from cosim.transport import InProcTransport
from lego_drive.agents import make_agent
from scenario_suite.runner import run_single
from scenario_suite.batch import run_suite
from scenario_suite.suite import load_suite, summarise


def comparable(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in TIMING_KEYS + ("transport",)}


def test_same_seed_same_result(town_assets):
    cfg = EpisodeConfig(town="arterial", command="Turn left at the next intersection", traffic="medium", seed=4)
    a = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    b = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    assert a["termination"] != "error", a
    assert comparable(a) == comparable(b)
    c = run_episode(EpisodeConfig(town="arterial", command=cfg.command, traffic="medium", seed=5),
                    InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    assert comparable(c) != comparable(a)


def test_zenoh_lockstep_episode_matches_inproc(town_assets, tmp_path):
    cfg = EpisodeConfig(town="grid", command="Stop at the bus stop", traffic="light", seed=0, run_id="t-zenoh")
    z = run_single(cfg, "oracle", "zenoh", tmp_path / "z", assets=town_assets("grid"))
    i = run_single(cfg, "oracle", "inproc", tmp_path / "i", assets=town_assets("grid"))
    assert z["transport"] == "zenoh" and z["success"] and z["rejected_messages"] == 0
    assert comparable(z) == comparable(i)
    for name in ("result.json", "config.json", "camera_strip.png", "topdown.png"):
        assert (tmp_path / "z" / name).stat().st_size > 0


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


def test_unknown_command_is_an_error_result(town_assets):
    r = run_episode(EpisodeConfig(town="grid", command="Do a barrel roll"), InProcTransport(make_agent("oracle")),
                    town_assets("grid")).to_dict()
    assert r["termination"] == "error" and "cannot understand" in r["error"]


def test_ungroundable_command_says_why(town_assets):
    r = run_episode(EpisodeConfig(town="suburb", command="Turn left at the next intersection"),
                    InProcTransport(make_agent("oracle")), town_assets("suburb")).to_dict()
    assert r["termination"] == "step_ungroundable" and "allows turn left" in r["error"]  # what the town cannot offer


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    suite = load_suite("suites/backbone_oracle.toml")
    out = tmp_path_factory.mktemp("oracle")
    return suite, out, run_suite(suite, out, workers=2, progress=False)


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


def test_plain_lockstep_also_drives(town_assets):
    cfg = EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0, plan_latency_s=0.0)
    r = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("grid")).to_dict()
    pipelined = run_episode(EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0),
                            InProcTransport(make_agent("oracle")), town_assets("grid")).to_dict()
    for res in (r, pipelined):
        assert res["termination"] == "goal_reached" and res["success_2m"]
        assert res["final_goal_distance_m"] < 1.0


def test_planner_agent_succeeds_with_less_jerk_than_the_oracle(oracle_run, tmp_path):
    import statistics

    _, _, oracle = oracle_run
    suite = load_suite("suites/backbone_planner.toml")
    planner = run_suite(suite, tmp_path, workers=2, progress=False)
    s = summarise(planner)
    assert s["errors"] == 0 and s["collisions"] == 0
    assert s["success_rate"] >= 0.9, s
    for metric in ("mean_abs_jerk_mps3", "smoothness_mps2"):
        assert statistics.mean(r[metric] for r in planner) < statistics.mean(r[metric] for r in oracle), metric


@pytest.mark.parametrize("town, command, traffic, seed", [
    ("highway", "Switch to the right lane", "dense", 1),  # was hit from behind while braking for that car
    ("downtown", "Park behind the bus in front", "medium", 2),  # was rear-ended while yielding to a bus behind
    ("highway", "Park behind the bus in front", "medium", 2),  # parked on the verge beside the bus at its stop
    ("highway", "Stop at the gas station", "dense", 1),  # timed out waiting for traffic from behind
])
def test_expert_failures_found_by_the_night_sweep_are_fixed(town_assets, town, command, traffic, seed):
    cfg = EpisodeConfig(town=town, command=command, traffic=traffic, weather="night", seed=seed)
    r = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets(town)).to_dict()
    assert r["success"] and r["collisions"] == 0 and not r["offroad"], r


def test_a_composite_command_is_done_step_by_step():
    from cosim.episode import EpisodeConfig
    from scenario_suite.runner import run_single

    cfg = EpisodeConfig(town="grid", command="Turn right at the next intersection and then stop at the cafe", seed=0)
    res = run_single(cfg, "oracle", "inproc")
    assert res["steps"] == ["turn_right", "stop_at:cafe"]
    assert res["success"] and res["steps_completed"] == 2 and len(res["goals"]) == 2
    assert res["goals"][0] != res["goals"][1]


def test_a_red_light_run_is_counted_and_the_oracle_runs_none():
    import numpy as np

    from cosim.closed_loop import run_episode
    from cosim.episode import EpisodeConfig
    from lego_protocol.messages import Plan
    from cosim.transport import InProcTransport
    from lego_drive.frenet import FrenetFrame
    from scenario_suite.runner import run_single

    def cruise(obs):  # 10 m/s along the lane whatever the lights say
        t = np.arange(61) * 0.1
        line = obs.snapshot.ego_lane
        fr = FrenetFrame(line.centre, float(line.s_m[0]))
        (s0,), _ = fr.to_frenet([(0.0, 0.0)])
        xy, _ = fr.to_cartesian(s0 + 10.0 * t, np.zeros_like(t))
        return Plan(obs.run_id, obs.step, t, xy[:, 0].copy(), xy[:, 1].copy(), np.full_like(t, 10.0), agent="cruise")

    cruise.wants_frames = False
    cfg = EpisodeConfig(town="arterial", command="Go straight at the intersection", seed=3, max_sim_s=40,
                        traffic="empty")
    assert run_episode(cfg, InProcTransport(cruise)).to_dict()["red_light_runs"] == 1
    assert run_single(cfg, "oracle", "inproc")["red_light_runs"] == 0


@pytest.mark.parametrize("town", ["grid", "highway"])
def test_a_lane_change_due_before_the_horizon_is_done_by_its_goal(town, town_assets):
    """A lane change as the second step, grounded ~35 m ahead at cruise speed: the planner agent's
    optimizer ends the move at the goal (then follows the lane) instead of spreading it over 6 s."""
    cfg = EpisodeConfig(town=town, command="Keep the lane, then switch to the right lane", seed=0)
    r = run_episode(cfg, InProcTransport(make_agent("planner")), town_assets(town)).to_dict()
    assert r["success"] and r["steps_completed"] == 2 and r["passed_on_target_lane"], r["termination"]
