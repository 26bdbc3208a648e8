"""Honest evaluation: the truth an episode is judged against comes from the scenario, and each
observation track strips what it does not give."""
import math

import numpy as np
import pytest

from lego_protocol.commands import AtomicCommand
from cosim.closed_loop import run_episode
from cosim.episode import EpisodeConfig
from lego_protocol.messages import Plan
from lego_protocol.tracks import TrackError, observe, resolve_track
from cosim.transport import InProcTransport
from lego_drive.language.understand import Understanding
from scenario_suite.cli import main
from scenario_suite.runner import prepare, run_single


class WrongUnderstanding:
    """Reads every command as "Keep the lane": the misreading an honest judge must not reward."""

    def __call__(self, text: str) -> Understanding:
        return Understanding(text, (AtomicCommand("keep_lane", text=text),))


@pytest.fixture(scope="module")
def misreading_agent(minilm):
    return {"text_encoder": minilm, "understand": WrongUnderstanding()}


@pytest.mark.sim
def test_an_agent_that_misreads_its_command_fails_the_episode_it_used_to_pass(misreading_agent):
    # the old runner judged a learned agent against its own understanding: a lane kept counted as the bus stop.
    # Free text only the agent can read is still judged that way, and says so: the episode passes
    free = EpisodeConfig(town="grid", command="Could you drop me off at the bus stop, please?", seed=0,
                         max_sim_s=25.0, run_id="t-judge-free")
    r_free = run_single(free, "lego-drive", "inproc", agent_options=misreading_agent,
                        understand=misreading_agent["understand"])
    assert r_free["judged_against"] == "agent_understanding" and r_free["steps"] == ["keep_lane"]
    assert r_free["success"], r_free
    # the same misreading of the canonical phrasing is judged against the scenario's bus stop: it fails
    canon = EpisodeConfig(town="grid", command="Stop at the bus stop", seed=0, max_sim_s=25.0, run_id="t-judge")
    r = run_single(canon, "lego-drive", "inproc", agent_options=misreading_agent,
                   understand=misreading_agent["understand"])
    assert r["judged_against"] == "scenario" and r["steps"] == ["stop_bus_stop"]
    assert not r["success"] and r["termination"] == "timeout", r


def test_prepare_takes_the_steps_from_the_scenario_and_never_the_agent():
    cfg, why = prepare(EpisodeConfig(command="Stop at the cafe"), "lego-drive", WrongUnderstanding())
    assert why == "" and cfg.steps == ("stop_at:cafe",) and cfg.judged_against == "scenario"
    assert not cfg.goal_hint and cfg.track == "privileged"
    cfg, _ = prepare(EpisodeConfig(command="Take me somewhere nice"), "lego-drive", WrongUnderstanding())
    assert cfg.steps == ("keep_lane",) and cfg.judged_against == "agent_understanding"


class Recorder:
    """A trivial agent that declares a track, keeps what it was shown and drives 8 m/s straight on."""

    name = "recorder"
    wants_frames = True
    reads_goal_hint = False

    def __init__(self, track: str):
        self.track, self.seen = track, []

    def __call__(self, obs) -> Plan:
        self.seen.append(obs)
        t = np.linspace(0.0, 6.0, 61)
        return Plan(obs.run_id, obs.step, t, 8.0 * t, np.zeros_like(t), np.full_like(t, 8.0), agent=self.name)


def _drive(track: str, agent_track: str | None = None) -> tuple[list, dict]:
    agent = Recorder(agent_track or track)
    cfg, _ = prepare(EpisodeConfig(town="downtown", command="Keep the lane", traffic="dense", seed=2, max_sim_s=4.0,
                                   track=track), agent)
    res = run_episode(cfg, InProcTransport(agent), agent_name="recorder").to_dict()
    assert res["termination"] != "error", res
    return agent.seen, res


@pytest.mark.sim
def test_each_track_strips_what_it_does_not_give(town_assets):
    full, res = _drive("privileged")
    assert res["track"] == "privileged"
    assert any(o.snapshot.obstacles for o in full) and any(o.snapshot.landmarks for o in full)
    assert all(len(o.snapshot.ego_lane.centre) > 2 for o in full)
    sensors, res = _drive("sensors")
    assert res["track"] == "sensors" and len(sensors) == len(full)
    for o, f in zip(sensors, full):
        s = o.snapshot
        assert o.track == "sensors"
        assert s.obstacles == [] and s.landmarks == [] and s.traffic_lights == [] and s.crossings == []
        assert s.left_lanes == [] and s.right_lanes == [] and len(s.ego_lane.centre) == 0 and s.ego.lane_id == ""
        assert s.road_left_m == s.road_right_m == 0.0
        # what the track gives is the same as the privileged run's
        assert math.isclose(s.ego.speed_mps, f.snapshot.ego.speed_mps) and math.isclose(s.ego.x_m, f.snapshot.ego.x_m)
        assert o.image_encoding == "jpeg" and o.image == f.image and np.array_equal(o.camera.K, f.camera.K)
    maps, _ = _drive("map")
    assert all(o.snapshot.obstacles == [] and o.snapshot.landmarks == [] and o.snapshot.crossings == [] for o in maps)
    assert all(len(o.snapshot.ego_lane.centre) > 2 for o in maps)
    assert [o.snapshot.traffic_lights for o in maps] == [o.snapshot.traffic_lights for o in full]


def test_an_agent_on_a_poorer_track_than_it_declares_is_refused_before_anything_starts(tmp_path, capsys):
    with pytest.raises(TrackError, match="reads the privileged track"):
        _drive("sensors", agent_track="privileged")
    assert resolve_track("", "map") == "map" and resolve_track("privileged", "sensors") == "privileged"
    out = tmp_path / "run"
    assert main(["run", "--town", "grid", "--command", "Keep the lane", "--agent", "oracle", "--track", "sensors",
                 "--transport", "inproc", "--out", str(out)]) == 2
    assert "privileged" in capsys.readouterr().err and not out.exists()


def test_the_sensors_track_says_which_way_the_route_turns(town_assets):
    # the oracle's route on a turn command: the turn intention an agent on `sensors` would read
    seen = []
    cfg = EpisodeConfig(town="grid", command="Turn right at the next intersection", seed=1, max_sim_s=2.0)
    run_single(cfg, "oracle", "inproc", assets=town_assets("grid"), on_observation=seen.append)
    assert seen and seen[0].snapshot.next_turn == "right"
    # a privileged snapshot reduced to sensors keeps it
    assert observe(seen[0].snapshot, "sensors").next_turn == "right"
