"""The learned agent in the loop: no goal hint reaches it, refusals end before SUMO, bad checkpoints are clear."""
import json
import math

import numpy as np
import pytest

from lego_protocol import geometry as geo
from lego_protocol.commands import AtomicCommand
from cosim.episode import EpisodeConfig
from lego_drive.agents.learned import (AgentError, GoalTrack, LearnedAgentConfig, LeGoDriveAgent, behind_named_vehicle,
                                       settle_decel, snap_to_lane, plausible, step_text)
from scenario_suite.cli import main
from scenario_suite.runner import prepare, run_single


@pytest.fixture(scope="module")
def agent(minilm):
    return LeGoDriveAgent(text_encoder=minilm)


@pytest.mark.sim
def test_the_learned_agent_gets_no_goal_hint_and_no_step_and_still_plans(agent, tmp_path):
    seen = []
    cfg = EpisodeConfig(town="grid", command="Please pull over at the bus stop", seed=0, max_sim_s=4.0)
    res = run_single(cfg, "lego-drive", "inproc", tmp_path, on_observation=seen.append,
                     agent_options={"text_encoder": agent.encoder, "understand": agent.understand},
                     understand=agent.understand)
    assert seen and all(o.goal_hint is None and o.atomic_command == "" for o in seen)
    assert res["steps"] == ["stop_bus_stop"] and res["n_plans"] >= len(seen) - 1
    assert res["termination"] in ("timeout", "goal_reached") and res["error"] == ""
    assert res["agent_reads_frames"] is True


def test_the_oracle_still_gets_its_hint(agent):
    seen = []
    cfg = EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0, max_sim_s=1.0)
    run_single(cfg, "oracle", "inproc", on_observation=seen.append, understand=agent.understand)
    assert seen and all(o.goal_hint is not None and o.atomic_command == "stop_bus_stop" for o in seen)


@pytest.mark.sim
def test_a_refused_command_ends_before_any_simulation(agent, tmp_path):
    cfg = EpisodeConfig(town="grid", command="Park on the roof of the building", max_sim_s=5.0)
    res = run_single(cfg, "lego-drive", "zenoh", tmp_path, understand=agent.understand)
    assert res["termination"] == "refused" and "roof" in res["refusal"] and res["sim_seconds"] == 0.0
    assert json.loads((tmp_path / "result.json").read_text())["termination"] == "refused"


def test_free_text_for_the_oracle_is_judged_against_what_was_understood(agent):
    cfg, why = prepare(EpisodeConfig(command="Hang a right, then we need fuel, stop at the gas station"), "oracle",
                       agent.understand)
    assert why == "" and cfg.steps == ("turn_right", "stop_at:gas_station") and cfg.goal_hint
    cfg, _ = prepare(EpisodeConfig(command="Stop at the bus stop", steps=("park_area",)), "lego-drive",
                     agent.understand)
    assert cfg.steps == ("park_area",) and not cfg.goal_hint  # given steps are the truth


@pytest.mark.sim
def test_run_cli_refuses_with_exit_2_and_a_bad_checkpoint_is_a_clear_error(tmp_path, capsys):
    assert main(["run", "--town", "grid", "--agent", "lego-drive", "--command", "Fly over the traffic",
                 "--transport", "inproc"]) == 2
    assert "refused" in capsys.readouterr().err
    bad = tmp_path / "broken.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["run", "--town", "grid", "--agent", "lego-drive", "--checkpoint", str(bad),
                 "--command", "Keep the lane"]) == 2
    assert "not a readable LeGo-Drive checkpoint" in capsys.readouterr().err
    with pytest.raises(AgentError, match="no checkpoint"):
        LeGoDriveAgent(checkpoint=str(tmp_path / "missing.pt"))


def test_goal_track_weights_near_predictions_and_freezes():
    t = GoalTrack()
    t.update(np.array([10.0, 0.0]), 1.0, 0.7)
    t.update(np.array([20.0, 0.0]), 1.0, 0.7)
    assert 15.0 < t.point[0] < 20.0 and t.updates == 2  # the older one fades
    t.frozen = True
    t.update(np.array([99.0, 0.0]), 5.0, 0.7)
    assert t.point[0] < 20.0


def test_a_stop_goal_is_confirmed_only_where_successive_predictions_agree_while_the_car_moves():
    cfg = LearnedAgentConfig()
    still, moving, creeping, parked_car = GoalTrack(), GoalTrack(), GoalTrack(), GoalTrack()
    for k in range(3):
        ego = np.array([4.0 * k, 0.0])
        still.observe(np.array([50.0 + 0.5 * k, -3.0]), 1.0, ego, cfg)  # a bus stop: stays put
        moving.observe(ego + [25.0, 0.0], 1.0, ego, cfg)  # the network's prior range: moves with the car
        # the same, the car slower: the points lie within the radius, but travel as far as the car
        creeping.observe(ego / 2 + [15.0, 0.0], 1.0, ego / 2, cfg)
        parked_car.observe(np.array([50.0, -3.0]), 1.0, np.zeros(2), cfg)  # the car stood still: says nothing
    assert still.confirmed and abs(still.point[0] - 50.5) < 0.01
    assert not moving.confirmed and not creeping.confirmed and not parked_car.confirmed


def test_a_prior_range_that_noise_holds_still_over_three_predictions_is_not_confirmed():
    """The points 30 m ahead every frame, the car 3 m on per replan: over the last three the noise
    makes them travel 2.8 m of its 6 (under half), over six they follow it (suburb's parking area)."""
    from lego_drive.agents.learned_goal import travel_share

    cfg = LearnedAgentConfig()
    ranges = [30.0, 32.9, 29.9, 32.0, 30.1, 28.8]  # what the network predicted, 60 m short of the bay
    prior, target = GoalTrack(), GoalTrack()
    egos = np.array([[3.0 * k, 0.0] for k in range(len(ranges))])
    for ego, r in zip(egos, ranges):
        prior.observe(ego + [r, -3.0], 1.0, ego, cfg)
        target.observe(np.array([62.0 + (r - 30.0) / 4, -3.0]), 1.0, ego, cfg)  # the bay, seen: it stays put
    pts = egos + np.c_[ranges, np.full(6, -3.0)]
    assert np.hypot(*(pts[-1] - pts[-3])) <= cfg.confirm_still_share * np.hypot(*(egos[-1] - egos[-3]))
    assert not prior.confirmed and target.confirmed
    assert 0.7 < travel_share(pts, egos) < 1.0
    assert travel_share(egos + [30.0, 0.0], egos) == pytest.approx(1.0)
    assert travel_share(np.tile([62.0, -3.0], (6, 1)), egos) == pytest.approx(0.0)
    assert travel_share(pts, np.zeros((6, 2))) == math.inf  # the car stood: says nothing


def test_predictions_that_contradict_the_words_are_dropped():
    assert plausible("turn_right", np.array([20.0, -8.0])) and not plausible("turn_right", np.array([20.0, 0.0]))
    assert plausible("turn_left", np.array([20.0, 8.0])) and not plausible("turn_left", np.array([20.0, -8.0]))
    assert plausible("lane_left", np.array([30.0, 3.2])) and not plausible("lane_left", np.array([30.0, -3.2]))
    assert plausible("stop_bus_stop", np.array([30.0, -2.0])) and not plausible("keep_lane", np.array([-5.0, 0.0]))


def test_lane_and_turn_goals_are_put_on_the_lane_their_words_name():
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.snapshot import LaneLine

    def line(pts):
        pts = np.asarray(pts, float)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]) - 50.0
        return LaneLine("l", pts, s)

    # the routed ego lane: 50 m behind, a right turn 20 m ahead, then 60 m south
    arc = [(20 + 10 * np.sin(a), -10 + 10 * np.cos(a)) for a in np.linspace(0, np.pi / 2, 7)]
    ego_lane = line([(-50, 0), (0, 0)] + arc + [(30, -70)])
    left = line([(-50, 3.2), (60, 3.2)])
    obs = example_observation("none", 64, 48)
    obs = replace(obs, snapshot=replace(obs.snapshot, ego_lane=ego_lane, left_lanes=[left], right_lanes=[]))
    # a turn's point in the verge goes to the road turned into, not to the approach lane nearer to it
    assert np.allclose(snap_to_lane(obs, "turn_right", np.array([22.0, -25.0]), 15.0), [30.0, -25.0], atol=0.05)
    assert np.allclose(snap_to_lane(obs, "keep_lane", np.array([10.0, 1.2]), 15.0), [10.0, 0.0], atol=0.05)
    assert np.allclose(snap_to_lane(obs, "lane_left", np.array([40.0, 1.9]), 15.0), [40.0, 3.2], atol=0.05)
    # once in the new lane, the lane beside is one too far (the car changed two lanes on the highway)
    assert np.allclose(snap_to_lane(obs, "lane_left", np.array([10.0, 1.0]), 15.0, changed=True), [10.0, 0.0], atol=0.05)
    far = np.array([22.0, -45.0])  # 8 m from the road: kept as predicted with a 5 m reach
    assert np.array_equal(snap_to_lane(obs, "turn_right", far, 5.0), far)
    stop = np.array([22.0, -4.0])  # stops are not lane goals
    assert np.array_equal(snap_to_lane(obs, "stop_bus_stop", stop, 15.0), stop)
    straight = replace(obs, snapshot=replace(obs.snapshot, ego_lane=line([(-50, 0), (80, 0)])))
    assert np.array_equal(snap_to_lane(straight, "turn_right", np.array([22.0, -8.0]), 15.0), [22.0, -8.0])
    assert np.allclose(snap_to_lane(straight, "turn_right", np.array([22.0, -1.0]), 15.0, turned=True), [22.0, 0.0])


def test_park_behind_moves_the_predicted_point_behind_the_named_vehicle():
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.snapshot import Obstacle

    obs = example_observation("none", 64, 48)
    bike = Obstacle("bike1", "bike", 40.0, -3.0, 0.0, 0.0, 0.0, 1.8, 0.7, True)
    car = Obstacle("car1", "car", 30.0, -3.0, 0.0, 0.0, 0.0, 4.5, 1.8, True)
    moving_bike = Obstacle("bike2", "bike", 20.0, 0.0, 0.0, 4.0, 0.0, 1.8, 0.7, False)
    obs = replace(obs, snapshot=replace(obs.snapshot, obstacles=[car, bike, moving_bike]))
    p = behind_named_vehicle(obs, "bike", np.array([28.0, -3.0]), 40.0)
    half = obs.snapshot.ego.length_m / 2
    assert p is not None and abs(p[0] - (40.0 - 0.9 - 1.2 - half)) < 1e-6 and p[1] == -3.0
    assert behind_named_vehicle(obs, "bike", np.array([-60.0, 0.0]), 40.0) is None  # none near the prediction
    assert behind_named_vehicle(obs, "bus", np.array([28.0, -3.0]), 40.0) is None


@pytest.mark.sim
@pytest.mark.parametrize("town, command", [("grid", "Could you drop me off at the bus stop?"),
                                           ("village", "Park behind the bike in front"),
                                           # both failed (xfail) until confirmation took the slope over six
                                           # predictions: the agent confirmed the network's prior range,
                                           # a point that moves with the car, and stood 26-45 m short
                                           ("downtown", "Find a spot in the parking area"),
                                           # the cafe 60 m on, a point 15 m ahead that moves with the car
                                           ("suburb", "Stop at the cafe")])
def test_the_learned_agent_stops_where_it_was_told(agent, town, command):
    """The chain end to end: words and frames in, a stop at the right place out (light traffic).
    A learned agent is judged on rates: two of three seeds succeed, and none collides."""
    opts = {"text_encoder": agent.encoder, "understand": agent.understand}
    results = []
    for seed in (0, 1, 2):
        cfg = EpisodeConfig(town=town, command=command, seed=seed, max_sim_s=60.0)
        results.append(run_single(cfg, "lego-drive", "inproc", agent_options=opts, understand=agent.understand))
        if sum(r["success"] for r in results) >= 2:
            break
    assert sum(r["success"] for r in results) >= 2, [(r["termination"], r["final_goal_distance_m"]) for r in results]
    assert all(r["collisions"] == 0 for r in results), [r.get("collided_with") for r in results]


def test_each_step_reads_as_the_grammar_first_wording():
    assert step_text(AtomicCommand("stop_at", "cafe", "left")) == "Stop at the cafe on the left"
    assert step_text(AtomicCommand("turn_right")) == "Turn right at the next intersection"
    assert step_text(AtomicCommand("keep_lane", "bus")) == "Keep a safe distance to the car in front"


@pytest.mark.sim
def test_over_zenoh_and_in_process_the_learned_agent_drives_the_same(agent):
    from cosim.result import TIMING_KEYS

    cfg = EpisodeConfig(town="grid", command="Please get into the left lane, thanks", seed=0, max_sim_s=6.0,
                        run_id="learned-eq")
    a = run_single(cfg, "lego-drive", "zenoh", understand=agent.understand)
    b = run_single(cfg, "lego-drive", "inproc", understand=agent.understand,
                   agent_options={"text_encoder": agent.encoder, "understand": agent.understand})
    assert a["n_plans"] > 5 and a["error"] == ""
    drop = set(TIMING_KEYS) | {"transport"}
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}


@pytest.mark.sim
def test_the_learned_agent_chooses_its_own_way_at_the_junction(agent):
    """No route leaks from the true goal: told "left" while success is judged on "right", it goes left."""
    opts = {"text_encoder": agent.encoder, "understand": agent.understand}
    right = EpisodeConfig(town="grid", command="Turn right at the next intersection", seed=0, max_sim_s=40.0)
    assert run_single(right, "lego-drive", "inproc", agent_options=opts, understand=agent.understand)["success"]
    wrong = EpisodeConfig(town="grid", command="Turn left at the next intersection", steps=("turn_right",), seed=0,
                          max_sim_s=30.0)
    res = run_single(wrong, "lego-drive", "inproc", agent_options=opts, understand=agent.understand)
    assert not res["success"] and res["final_goal_distance_m"] > 20.0


def test_a_tampered_minilm_stops_run_before_the_simulation(tmp_path, monkeypatch, capsys):
    import lego_drive.text as text

    for name in text.MINILM_SHA256:
        (tmp_path / name).write_bytes(b"tampered")
    monkeypatch.setattr(text, "minilm_dir", lambda: tmp_path)
    assert main(["run", "--town", "grid", "--agent", "lego-drive", "--command", "Keep the lane",
                 "--transport", "inproc"]) == 2
    err = capsys.readouterr().err
    assert "SHA-256" in err and "refusing to load" in err


def test_the_agent_parks_with_the_gap_the_benchmark_goal_leaves():
    """The learned agent computes the space behind a vehicle itself (it imports nothing of the
    simulator); its gap is the annotator's, or it would park where the judge does not look."""
    from cosim.annotate import PARK_GAP_M

    assert LearnedAgentConfig().park_gap_m == PARK_GAP_M


class _Watched:
    """The learned agent, its state at every replan written down."""

    def __init__(self, agent):
        self.agent, self.states, self.last_obs = agent, [], None
        self.wants_frames, self.understand = True, agent.understand
        self.name, self.track, self.reads_goal_hint = agent.name, agent.track, agent.reads_goal_hint

    def __call__(self, obs):
        plan = self.agent(obs)
        self.states.append(self.agent.last_state)
        self.last_obs = obs
        return plan


@pytest.mark.sim
def test_the_learned_agent_goes_through_its_states_in_order(agent, town_assets):
    """A stop: looking, then a goal seen and confirmed, driven to, settled at, done (held)."""
    from cosim.closed_loop import run_episode
    from cosim.transport import InProcTransport
    from lego_drive.agents.learned import STATES

    watched = _Watched(agent)
    cfg = EpisodeConfig(town="grid", command="Could you drop me off at the bus stop?", steps=("stop_bus_stop",),
                        seed=0, judged_against="agent_understanding", goal_hint=False)
    r = run_episode(cfg, InProcTransport(watched), town_assets("grid")).to_dict()
    assert r["success"], r["termination"]
    seen = [s for i, s in enumerate(watched.states) if i == 0 or s != watched.states[i - 1]]
    assert set(seen) <= set(STATES) and seen[-1] in ("settling", "done"), seen
    assert {"tracking", "settling"} <= set(seen), seen
    order = [STATES.index(s) for s in seen]
    assert order == sorted(order), seen  # never back: a confirmed goal stays confirmed
    # settling brakes the body centre to rest at its goal: the walking-pace profile stood it 0.8 m short
    ego = watched.last_obs.snapshot.ego
    goal = geo.world_to_local([watched.agent.episode.goal.track.point], (ego.x_m, ego.y_m, ego.yaw_rad))[0]
    assert ego.speed_mps < 0.05 and abs(goal[0] - ego.centre_offset_m) < 0.3, (goal, ego.centre_offset_m)


def test_settling_plans_the_car_to_rest_at_its_goal_unless_a_person_stands_in_those_metres(agent):
    from dataclasses import replace

    from lego_drive.agents.learned import _Episode
    from lego_drive.agents.learned_goal import GoalEstimator
    from lego_drive.agents.learned_progress import StepProgress
    from lego_protocol.examples import example_observation
    from lego_protocol.snapshot import Obstacle

    obs = example_observation("none", 64, 48)
    ego = replace(obs.snapshot.ego, speed_mps=1.5, accel_mps2=0.0)
    obs = replace(obs, goal_hint=None, snapshot=replace(obs.snapshot, ego=ego, obstacles=[], traffic_lights=[]))
    ep = _Episode("run1", obs.command, (AtomicCommand("stop_bus_stop"),), "", StepProgress(1), GoalEstimator(agent.cfg))
    pose = (ego.x_m, ego.y_m, ego.yaw_rad)
    ep.goal.track.point = geo.local_to_world([(ego.centre_offset_m + 3.0, 0.0)], pose)[0]  # 3 m on
    ep.goal.track.confirmed = ep.goal.track.frozen = True
    assert agent.state(obs, ep) == "settling"
    plan = agent._settling(obs, ep)
    assert plan.method == "hold" and plan.stops and plan.speed_mps[-1] == 0.0
    assert abs(plan.x_m[-1] - 3.0) < 0.1  # the body centre at rest on the goal, not a metre short
    assert np.all(np.diff(plan.speed_mps) <= 1e-9)  # braking all the way, never speeding up first
    front = ego.length_m - ego.rear_overhang_m
    person = Obstacle("p1", "pedestrian", front + 1.5, 0.0, 1.57, 0.0, 0.0, 0.5, 0.6, False)
    blocked = agent._settling(replace(obs, snapshot=replace(obs.snapshot, obstacles=[person])), ep)
    assert blocked.method != "hold" and blocked.stops and blocked.x_m.max() + front < person.x_m


def test_settling_brakes_to_rest_at_the_goal_and_never_harder_than_a_hold():
    assert settle_decel(2.0, 1.0, 3.0) == pytest.approx(2.0)  # v^2 / 2d
    assert settle_decel(0.5, 1.0, 3.0) == pytest.approx(0.125)
    assert settle_decel(0.0, 1.0, 3.0) == 0.0  # at rest it stays at rest: no creeping on
    assert settle_decel(4.0, 1.0, 3.0) == 3.0  # capped at the hold's braking
    assert settle_decel(1.0, -0.2, 3.0) == 3.0  # past the goal: brake as a hold does


def test_step_progress_finishes_a_stop_only_after_standing_by_its_goal():
    from types import SimpleNamespace as NS

    from lego_drive.agents.learned_progress import StepProgress

    cfg = LearnedAgentConfig()
    prog = StepProgress(2)
    ego = NS(lane_id="e1_0", centre_offset_m=1.4, speed_mps=0.0)
    goal = np.array([1.4 + 1.0, 0.2])  # 1 m ahead of the body centre, within stop_radius_m
    for t, want in ((0.0, False), (1.0, False), (cfg.stop_hold_s, True)):
        obs = NS(snapshot=NS(ego=ego), sim_time_s=t)
        assert prog.done(obs, goal, "stop", "stop_bus_stop", cfg) is want, t
    ego.lane_id = ":j_0"
    prog.next(ego)
    assert prog.index == 1 and not prog.finished and prog.step_lane == "" and prog.stopped_since_s is None
    # a turn is passed only once the car has been through a junction
    obs = NS(snapshot=NS(ego=NS(lane_id="e2_0", centre_offset_m=1.4, speed_mps=8.0)), sim_time_s=9.0)
    assert not prog.done(obs, np.array([0.5, 0.0]), "pass", "turn_right", cfg)
    prog.note(ego)  # on the junction lane
    assert prog.done(obs, np.array([0.5, 0.0]), "pass", "turn_right", cfg)
    prog.next(ego)
    assert prog.finished


def test_a_slow_down_is_kept_past_its_goal():
    """The goal falls short of the place (found near freeze_within_m, where a pixel is metres of
    depth, or at the network's prior range): the step is done only slow_past_m past it (what it plans
    until then: the test below); slow_past_next_m where another step follows, whose goal is looked
    for only once this one is done."""
    from types import SimpleNamespace as NS

    from lego_drive.agents.learned_progress import StepProgress

    cfg = LearnedAgentConfig()
    assert cfg.slow_past_next_m < cfg.slow_past_m
    obs = NS(snapshot=NS(ego=NS(lane_id="e1_0", centre_offset_m=1.4, speed_mps=3.0)), sim_time_s=0.0)
    for steps, past in ((1, cfg.slow_past_m), (2, cfg.slow_past_next_m)):
        prog = StepProgress(steps)
        for behind_m, want in ((-1.0, False), (1.0, False), (past - 0.5, False), (past + 0.5, True)):
            assert prog.done(obs, np.array([1.4 - behind_m, 0.0]), "slow", "slow_at", cfg) is want, (steps, behind_m)
    prog = StepProgress(2)  # the second of two steps ends the command
    prog.next(obs.snapshot.ego)
    assert not prog.done(obs, np.array([1.4 - cfg.slow_past_next_m - 0.5, 0.0]), "slow", "slow_at", cfg)
    assert prog.done(obs, np.array([1.4 - cfg.slow_past_m - 0.5, 0.0]), "slow", "slow_at", cfg)


def test_thresholds_are_changed_by_name_and_a_misspelt_or_mistyped_one_is_refused(minilm, tmp_path):
    from lego_drive.agents import AgentLoadError, check_options
    from scenario_suite.suite import SuiteError, load_suite, with_overrides

    a = LeGoDriveAgent(text_encoder=minilm, confirm_radius_m=4, confirm_predictions=2)
    assert a.cfg.confirm_radius_m == 4.0 and isinstance(a.cfg.confirm_radius_m, float)
    assert a.cfg.confirm_predictions == 2 and a.cfg.fade == LearnedAgentConfig().fade
    for bad, msg in (({"confirm_radus_m": 4}, "unknown learned-agent option"),
                     ({"confirm_radius_m": True}, "expected a float"), ({"confirm_predictions": 2.5}, "expected an int"),
                     ({"confirm_radius_m": float("nan")}, "expected a float")):
        with pytest.raises(AgentError, match=msg):
            LeGoDriveAgent(text_encoder=minilm, **bad)
        with pytest.raises(AgentLoadError, match=msg):
            check_options("lego-drive", bad)
    check_options("lego-drive", {"checkpoint": str(a.checkpoint_path), "threads": 1})
    with pytest.raises(AgentLoadError, match="is not a file"):
        check_options("lego-drive", {"checkpoint": str(tmp_path / "missing.pt")})
    check_options("examples.lane_keeper:make", {"anything": 1})  # another agent's options are its own
    dev = load_suite("dev")
    assert with_overrides(dev, "cli", agent="lego-drive", agent_options={"confirm_radius_m": 4.0}).agent_options == {
        "confirm_radius_m": 4.0}
    with pytest.raises(AgentLoadError, match="unknown learned-agent option"):
        with_overrides(dev, "cli", agent="lego-drive", agent_options={"confirm_radus_m": 4.0})
    suite = tmp_path / "s.toml"
    suite.write_text('name = "s"\nsplit = "dev"\nagent = "lego-drive"\ntowns = ["grid"]\ncommands = ["Keep the lane"]\n'
                     'traffic = ["light"]\nweather = ["day"]\nseeds = [0]\n[agent_options]\nfade = "high"\n')
    with pytest.raises(SuiteError, match="fade = 'high': expected a float"):
        load_suite(str(suite))


def test_a_goal_seen_but_not_confirmed_is_approached_at_its_mode_s_speed(minilm):
    """A stop's goal at `approach_mps`; a slow-down's at `slow_approach_mps` (its own threshold)."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation

    a = LeGoDriveAgent(text_encoder=minilm, approach_mps=6.0, slow_approach_mps=3.5)
    asked = []
    a._plan = lambda obs, goal, mode, slow_mps=None, kind="": asked.append((kind, mode, slow_mps))
    obs = example_observation("none", 64, 48)
    for command in ("Slow down at the cafe", "Stop at the cafe"):
        ep = a._sync(replace(obs, command=command, run_id=command))
        a._confirming(obs, ep)
    assert asked == [("slow_at", "slow", 3.5), ("stop_at", "slow", 6.0)]


def test_past_a_slow_down_s_goal_the_car_plans_on_at_the_slow_speed(minilm):
    from dataclasses import replace

    from lego_protocol.examples import example_observation

    a = LeGoDriveAgent(text_encoder=minilm)
    asked = []
    a._plan = lambda obs, goal, mode, slow_mps=None, kind="": asked.append((round(float(goal[0]), 1), mode, slow_mps))
    obs = example_observation("none", 64, 48)
    c_off = obs.snapshot.ego.centre_offset_m
    for command in ("Slow down at the cafe", "Stop at the cafe"):
        ep = a._sync(replace(obs, command=command, run_id=command))
        ego = obs.snapshot.ego
        behind = geo.local_to_world([(c_off - 1.0, 0.0)], (ego.x_m, ego.y_m, ego.yaw_rad))[0]
        ep.goal.track.point, ep.goal.track.confirmed = behind, True  # a metre behind the body centre
        a._tracking(obs, ep)
    (ahead, mode, slow), stop = asked
    assert mode == "slow" and slow == a.cfg.slow_mps and ahead > c_off  # a slow zone along the lane ahead
    assert stop == (round(c_off - 1.0, 1), "stop", None)  # a stop still plans to its goal


def test_with_no_goal_to_drive_to_the_car_stops_short_of_a_lane_that_ends(minilm):
    """Looking for its goal, approaching one, or driving on after the last step, the agent follows its
    lane; where the lane ends within the line (a dead end), it plans a stop with its front
    `lane_end_margin_m` short of the end instead of following the line's extrapolation off the road."""
    from dataclasses import replace

    from lego_drive.agents.learned import lane_end_goal
    from lego_protocol.examples import example_observation

    a = LeGoDriveAgent(text_encoder=minilm, lane_end_margin_m=2.0)
    asked = []
    a._plan = lambda obs, goal, mode, slow_mps=None, kind="": asked.append((mode, tuple(np.round(goal, 3))))
    obs = example_observation("none", 64, 48)
    snap = obs.snapshot
    short = replace(snap.ego_lane, centre=snap.ego_lane.centre[:8], s_m=snap.ego_lane.s_m[:8])  # to 20 m ahead
    ends = replace(obs, snapshot=replace(snap, ego_lane=replace(short, ends=True)))
    goes_on = replace(obs, snapshot=replace(snap, ego_lane=short))
    for o in (goes_on, ends):
        ep = a._sync(replace(o, command="Stop at the cafe", run_id="r"))
        a._seeking(o, ep)
        a._confirming(o, ep)
    stop_x = 20.0 - 2.0 - snap.ego.length_m / 2  # the body centre, for the front to stand 2 m short
    assert asked == [("pass", (25.0, 0.0)), ("slow", (14.0, 0.0)), ("stop", (stop_x, 0.0)), ("stop", (stop_x, 0.0))]
    assert lane_end_goal(short, snap.ego, 2.0) is None
    assert lane_end_goal(replace(short, ends=True), snap.ego, 2.0) == pytest.approx([stop_x, 0.0])


def test_a_cafe_goal_is_moved_on_by_the_depth_bias_measured_for_it(minilm):
    """`cafe_ahead_m` moves a stop or slow-down goal at the cafe on along the car's heading, from the
    very same frame; a bus stop's goal and a turn's are the network's points as they are."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation

    obs = example_observation("raw", 224, 160)
    points = {}
    for shift in (0.0, 2.5):
        a = LeGoDriveAgent(text_encoder=minilm, keep_predictions=True, cafe_ahead_m=shift)
        for command in ("Stop at the cafe", "Slow down at the cafe", "Stop at the bus stop", "Turn left at the next intersection"):
            o = replace(obs, command=command, run_id=command)
            ep = a._sync(o)
            a._predict(o, ep, ep.step)
            points[shift, command] = np.array(a.last_prediction["goal_ego"])
    for command, moved in (("Stop at the cafe", 2.5), ("Slow down at the cafe", 2.5), ("Stop at the bus stop", 0.0),
                           ("Turn left at the next intersection", 0.0)):
        assert np.allclose(points[2.5, command] - points[0.0, command], [moved, 0.0], atol=2e-3), command


def _straight_lane(y: float, x0: float = -50.0, x1: float = 60.0):
    """A straight lane line y metres to the side of the car (ego frame), a point every 2 m from x0 to x1."""
    from lego_protocol.snapshot import LaneLine

    x = np.arange(x0, x1 + 1.0, 2.0)
    return LaneLine(f"e_{y}", np.column_stack([x, np.full_like(x, y)]), x.copy())


def test_a_lane_change_point_on_the_wrong_side_goes_to_the_lane_its_words_name(minilm, monkeypatch):
    """The words say which side, the network's point how far along: "switch to the right lane" put on
    the left lane 30 m ahead is kept, on the right lane 30 m ahead, where the snapshot has one; with no
    lane on that side, or `lane_change_side_from_words` off, it contradicts the words and is dropped."""
    from dataclasses import replace

    import torch

    from lego_drive.agents import learned
    from lego_protocol.examples import example_observation

    monkeypatch.setattr(learned, "pixel_to_ground", lambda px, K, T: torch.tensor([[30.0, 3.2]]))
    monkeypatch.setattr(learned, "goal_confidence", lambda logits, presence=None: torch.tensor([0.9]))
    obs = example_observation("raw", 224, 160)
    both = replace(obs, command="Switch to the right lane", run_id="r",
                   snapshot=replace(obs.snapshot, ego_lane=_straight_lane(0.0), left_lanes=[_straight_lane(3.2)], right_lanes=[_straight_lane(-3.2)]))
    no_right = replace(both, snapshot=replace(both.snapshot, right_lanes=[]))
    kept = {}
    for on in (True, False):
        for name, o in (("both", both), ("no_right", no_right)):
            a = LeGoDriveAgent(text_encoder=minilm, keep_predictions=True, lane_change_side_from_words=on)
            ep = a._sync(o)
            a._predict(o, ep, ep.step)
            point = ep.goal.track.point
            kept[on, name] = None if point is None else geo.world_to_local([point], learned._pose(o.snapshot.ego))[0]
    assert np.allclose(kept[True, "both"], [30.0, -3.2], atol=1e-6)
    assert kept[True, "no_right"] is None and kept[False, "both"] is None and kept[False, "no_right"] is None


def test_a_lane_change_point_put_on_its_lane_on_a_bend_is_kept_whichever_side_of_the_heading(minilm, monkeypatch):
    """On a bend to the right the lane to the left lies right of the car's heading 35 m on: put on that
    lane, the point need only be ahead (`plausible`'s side test is for a point as predicted)."""
    from dataclasses import replace

    import torch

    from lego_drive.agents import learned
    from lego_protocol.examples import example_observation
    from lego_protocol.snapshot import LaneLine

    x = np.arange(-50.0, 61.0, 1.0)
    bend = np.column_stack([x, -0.003 * np.maximum(x, 0.0) ** 2])
    tangent = np.gradient(bend, axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]]) / np.hypot(*tangent.T)[:, None]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(bend, axis=0).T))]) - 50.0
    ego_lane, left = LaneLine("e_0", bend, s), LaneLine("e_1", bend + 3.2 * normal, s)
    monkeypatch.setattr(learned, "pixel_to_ground", lambda px, K, T: torch.tensor([[35.0, 0.6]]))
    monkeypatch.setattr(learned, "goal_confidence", lambda logits, presence=None: torch.tensor([0.9]))
    obs = example_observation("raw", 224, 160)
    obs = replace(obs, command="Switch to the left lane", run_id="r",
                  snapshot=replace(obs.snapshot, ego_lane=ego_lane, left_lanes=[left], right_lanes=[]))
    a = LeGoDriveAgent(text_encoder=minilm, keep_predictions=True)
    ep = a._sync(obs)
    a._predict(obs, ep, ep.step)
    goal = np.array(a.last_prediction["goal_ego"])
    assert goal[1] < a.cfg.lane_side_m and not plausible("lane_left", goal)  # as a raw point it would be dropped
    assert ep.goal.track.point is not None


def test_a_car_that_left_its_junction_on_the_lane_beside_its_connection_s_is_sent_back_onto_it():
    """`lane_led_into`: the routed line seen on the junction (world) lies on the lane to the car's left
    8 m on: that lane; on the car's own lane, behind it, or with no lane there to match: None."""
    from dataclasses import replace

    from lego_drive.agents.learned_goal import lane_led_into, onto_lane
    from lego_protocol.examples import example_observation

    obs = example_observation("none", 64, 48)
    snap = obs.snapshot
    obs = replace(obs, snapshot=replace(snap, ego_lane=_straight_lane(0.0), left_lanes=[_straight_lane(3.2)], right_lanes=[_straight_lane(-3.2)]))
    pose = (snap.ego.x_m, snap.ego.y_m, snap.ego.yaw_rad)

    def world(y, x0=0.0, x1=40.0):
        return geo.local_to_world(_straight_lane(y, x0, x1).centre, pose)

    side, lane = lane_led_into(obs, world(3.3), 8.0, 1.0)
    assert side == "left" and lane.lane_id == "e_3.2"
    assert lane_led_into(obs, world(-3.1), 8.0, 1.0)[0] == "right"
    assert lane_led_into(obs, world(0.4), 8.0, 1.0) is None  # the car is on it
    assert lane_led_into(obs, world(3.3, -40.0, 4.0), 8.0, 1.0) is None  # it ended behind
    assert lane_led_into(obs, world(5.0), 8.0, 1.0) is None  # no lane's centre there
    no_left = replace(obs, snapshot=replace(obs.snapshot, left_lanes=[]))
    assert lane_led_into(no_left, world(3.3), 8.0, 1.0) is None
    assert np.allclose(onto_lane(lane, np.array([20.0, 0.4])), [20.0, 3.2])


def test_driving_on_after_a_junction_the_agent_changes_back_onto_the_lane_its_connection_led_into(minilm):
    from dataclasses import replace

    from lego_protocol.examples import example_observation

    obs = example_observation("none", 64, 48)
    snap = obs.snapshot
    obs = replace(obs, command="Turn left at the next intersection", run_id="r",
                  snapshot=replace(snap, ego_lane=_straight_lane(0.0), left_lanes=[_straight_lane(3.2)], right_lanes=[]))
    led = geo.local_to_world(_straight_lane(3.2).centre[25:], (snap.ego.x_m, snap.ego.y_m, snap.ego.yaw_rad))
    asked = {}
    for on in (True, False):
        a = LeGoDriveAgent(text_encoder=minilm, follow_connection_lane=on)
        a._plan = lambda obs, goal, mode, slow_mps=None, kind="", on=on: asked.setdefault(on, (tuple(np.round(goal, 2)), kind))
        ep = a._sync(obs)
        ep.led_world = led
        a._along_lane(obs, 30.0, "pass", kind="turn_left")
    assert asked[True] == ((30.0, 3.2), "lane_left")
    assert asked[False] == ((30.0, 0.0), "turn_left")


def test_before_its_junction_a_turn_goal_off_the_road_it_turns_into_is_not_driven_to(minilm):
    """A right turn's point 30 m ahead and 11.5 m into the verge while the routed lane is straight in
    view (the junction beyond): the car follows its lane; once the point is put on the road turned
    into, it is driven to; with `turn_goal_needs_road` off, the point as predicted is."""
    from dataclasses import replace

    from lego_protocol.examples import example_observation
    from lego_protocol.snapshot import LaneLine

    obs = example_observation("none", 64, 48)
    snap = obs.snapshot
    pose = (snap.ego.x_m, snap.ego.y_m, snap.ego.yaw_rad)
    x = np.arange(-50.0, 51.0, 2.0)
    straight = LaneLine("e_0", np.column_stack([x, np.zeros_like(x)]), x.copy())
    arc = [(20 + 10 * np.sin(a), -10 + 10 * np.cos(a)) for a in np.linspace(0, np.pi / 2, 7)]
    pts = np.array([(-50.0, 0.0), (0.0, 0.0)] + arc + [(30.0, -70.0)])
    turning = LaneLine("e_0", pts, np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]) - 50.0)
    for lane, on, want in ((straight, True, (25.0, 0.0)), (straight, False, (30.0, -11.5)),
                           (turning, True, (30.0, -11.5))):
        o = replace(obs, command="Turn right at the next intersection", run_id="r",
                    snapshot=replace(snap, ego_lane=lane, left_lanes=[], right_lanes=[]))
        a = LeGoDriveAgent(text_encoder=minilm, turn_goal_needs_road=on)
        asked = []
        a._plan = lambda obs, goal, mode, slow_mps=None, kind="": asked.append(tuple(np.round(goal, 1)))
        ep = a._sync(o)
        ep.goal.track.point = geo.local_to_world([(30.0, -11.5)], pose)[0]
        a._tracking(o, ep)
        assert asked == [want], (lane.centre[-1], on)
