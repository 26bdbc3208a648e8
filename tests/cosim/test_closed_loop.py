"""The closed loop (cosim.closed_loop): determinism, errors that say why, the plan pipeline, the
result's fields, and the checks as the loop counts them."""
import numpy as np
import pytest

from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig
from cosim.result import TIMING_KEYS, EpisodeResult
from cosim.transport import InProcTransport
from lego_drive.agents import make_agent
from lego_drive.frenet import FrenetFrame
from lego_protocol.messages import Plan


def comparable(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in TIMING_KEYS + ("transport",)}


@pytest.mark.sim
def test_same_seed_same_result(town_assets):
    cfg = EpisodeConfig(town="arterial", command="Turn left at the next intersection", traffic="medium", seed=4)
    a = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    b = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    assert a["termination"] != "error", a
    assert comparable(a) == comparable(b)
    c = run_episode(EpisodeConfig(town="arterial", command=cfg.command, traffic="medium", seed=5),
                    InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    assert comparable(c) != comparable(a)


def test_unknown_command_is_an_error_result(town_assets):
    r = run_episode(EpisodeConfig(town="grid", command="Do a barrel roll"), InProcTransport(make_agent("oracle")),
                    town_assets("grid")).to_dict()
    assert r["termination"] == "error" and "cannot understand" in r["error"]


def test_ungroundable_command_says_why(town_assets):
    r = run_episode(EpisodeConfig(town="suburb", command="Turn left at the next intersection"),
                    InProcTransport(make_agent("oracle")), town_assets("suburb")).to_dict()
    assert r["termination"] == "step_ungroundable" and "allows turn left" in r["error"]  # what the town cannot offer


@pytest.mark.sim
def test_plain_lockstep_also_drives(town_assets):
    cfg = EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0, plan_latency_s=0.0)
    r = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("grid")).to_dict()
    pipelined = run_episode(EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0),
                            InProcTransport(make_agent("oracle")), town_assets("grid")).to_dict()
    for res in (r, pipelined):
        assert res["termination"] == "goal_reached" and res["success_2m"]
        assert res["final_goal_distance_m"] < 1.0


@pytest.mark.sim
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


@pytest.mark.sim
def test_a_composite_command_is_done_step_by_step(town_assets):
    cfg = EpisodeConfig(town="grid", command="Turn right at the next intersection and then stop at the cafe", seed=0)
    res = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("grid")).to_dict()
    assert res["steps"] == ["turn_right", "stop_at:cafe"]
    assert res["success"] and res["steps_completed"] == 2 and len(res["goals"]) == 2
    assert res["goals"][0] != res["goals"][1]


@pytest.mark.sim
def test_a_red_light_run_is_counted_once_and_the_oracle_runs_none(town_assets):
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
    t = InProcTransport(cruise)
    r = run_episode(cfg, t, town_assets("arterial")).to_dict()
    assert r["red_light_runs"] == r["infractions"]["red_light_runs"] == 1  # one count, reported in both places
    assert [e.kind for e in t.events].count("red_light") == 1
    oracle = run_episode(cfg, InProcTransport(make_agent("oracle")), town_assets("arterial")).to_dict()
    assert oracle["red_light_runs"] == 0


@pytest.mark.sim
@pytest.mark.parametrize("town", ["grid", "highway"])
def test_a_lane_change_due_before_the_horizon_is_done_by_its_goal(town, town_assets):
    """A lane change as the second step, grounded ~35 m ahead at cruise speed: the planner agent's
    optimizer ends the move at the goal (then follows the lane) instead of spreading it over 6 s."""
    cfg = EpisodeConfig(town=town, command="Keep the lane, then switch to the right lane", seed=0)
    r = run_episode(cfg, InProcTransport(make_agent("planner")), town_assets(town)).to_dict()
    assert r["success"] and r["steps_completed"] == 2 and r["passed_on_target_lane"], r["termination"]


def test_a_result_says_what_happened_and_nothing_else():
    cfg = EpisodeConfig(town="grid", command="Keep the lane")
    r = EpisodeResult.of(cfg, "oracle", "inproc")
    d = r.to_dict()
    assert d["termination"] == "error" and d["final_goal_distance_m"] is None  # always there, even when unknown
    for absent in ("goal", "collided_with", "min_obstacle_distance_m", "infractions", "traceback", "refusal"):
        assert absent not in d, absent
    r.n_plans = 0  # the loop ran: "no obstacle was ever seen" is a value now
    assert "min_obstacle_distance_m" in r.to_dict() and r.to_dict()["min_obstacle_distance_m"] is None
    r.extra["episode_id"] = "x"
    assert r.to_dict()["episode_id"] == "x"


def test_a_result_has_one_field_per_fact(town_assets):
    """What run_episode fills is the dataclass's fields (plus none of a caller's extras)."""
    r = run_episode(EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0),
                    InProcTransport(make_agent("oracle")), town_assets("grid"))
    d = r.to_dict()
    assert d["success"] and d["termination"] == "goal_reached" and d["n_plans"] > 0
    assert set(d) <= {f for f in EpisodeResult.__dataclass_fields__ if f != "extra"}
    assert d["goal"]["landmark"] and d["spawn"]["lane"] and "min_obstacle_distance_m" in d


class _Late:
    """An oracle whose plans are stamped with when they were asked for: shows which plan drives."""

    wants_frames = False

    def __init__(self):
        self.oracle, self.asked = make_agent("oracle"), []

    def __call__(self, obs):
        self.asked.append(obs.step)
        return self.oracle(obs)


def test_a_plan_takes_effect_its_latency_after_its_observation(town_assets):
    """Pipelined: the first plan is waited for, later ones drive from plan_latency_s after their
    observation; in lockstep (latency 0) every plan is waited for. Both see every replan."""
    for latency in (0.0, 0.5):
        agent = _Late()
        cfg = EpisodeConfig(town="grid", command="Keep the lane", seed=1, max_sim_s=5.0, plan_latency_s=latency)
        r = run_episode(cfg, InProcTransport(agent), town_assets("grid")).to_dict()
        assert len(agent.asked) >= 8 and np.all(np.diff(agent.asked) == 5)  # every 0.5 s (five steps)
        # pipelined, the answer to the last observation would take effect after the episode ended
        assert r["n_plans"] == len(agent.asked) - (latency > 0), (latency, r["n_plans"])
