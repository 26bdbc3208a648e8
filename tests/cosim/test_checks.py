"""The per-step checks (cosim.checks) as an Episode runs them: what each adds, and that a check which
ends the episode stops the ones after it."""
import numpy as np

from cosim.checks import CHECKS, BlockedCheck, CheckOutcome, CollisionCheck, OffroadCheck
from cosim.episode import Episode, EpisodeConfig, plan_to_world
from lego_protocol.commands import parse_steps
from lego_protocol.messages import Plan


def _drifting_plan(ep: Episode, speed_mps: float, drift_mps: float):
    """Straight on at `speed_mps` in the ego's frame, drifting sideways `drift_mps` per second."""
    t = np.linspace(0.0, 6.0, 31)
    plan = Plan("t", 0, t, speed_mps * t, drift_mps * t, np.full_like(t, speed_mps))
    return plan_to_world(plan, ep.world.ego, ep.world.sim_time_s, False)


def test_leaving_the_road_is_one_event_and_seconds_of_infraction(town_assets):
    cfg = EpisodeConfig(town="grid", command="Keep the lane", traffic="empty", seed=0, max_sim_s=15.0)
    ep = Episode.start(cfg, town_assets("grid"), parse_steps(cfg.command))
    try:
        events, offroad_steps = [], 0
        for k in range(100):
            if k % 5 == 0:
                plan = _drifting_plan(ep, 6.0, -2.5)
            out = ep.step(plan)
            events += out.events
            offroad_steps += "offroad_s" in out.infractions
            if out.termination:
                break
        assert ep.offroad and offroad_steps > 10
        assert [e for e in events if e[0] == "offroad"] == [("offroad", "")]  # once, however long
        assert abs(ep.infractions.offroad_s - offroad_steps * 0.1) < 1e-9
        assert 0 < ep.infractions.offroad_m <= ep.infractions.driven_m
    finally:
        ep.close()


class _Ends:
    """A check that ends the episode at once, to see what runs after it."""

    def __init__(self, world):
        self.calls = 0

    def update(self, world, moved_m):
        self.calls += 1
        return CheckOutcome([("test_end", "")], {"blocked": 1}, "blocked")


class _Counts(_Ends):
    def update(self, world, moved_m):
        self.calls += 1
        return CheckOutcome()


def test_a_check_that_ends_the_episode_stops_the_later_ones_and_the_judge(town_assets):
    cfg = EpisodeConfig(town="grid", command="Keep the lane", traffic="empty", seed=0)
    ep = Episode.start(cfg, town_assets("grid"), parse_steps(cfg.command))
    try:
        before, end, after = _Counts(ep.world), _Ends(ep.world), _Counts(ep.world)
        ep.checks = [before, end, after]
        out = ep.step(_drifting_plan(ep, 5.0, 0.0))
        assert out.termination == "blocked" and out.events == [("test_end", "")] and out.verdict == ""
        assert (before.calls, end.calls, after.calls) == (1, 1, 0)
        assert ep.infractions.blocked == 1 and ep.infractions.driven_m == out.infractions["driven_m"]
    finally:
        ep.close()


def test_the_default_checks_run_in_their_order_with_fresh_state(town_assets):
    cfg = EpisodeConfig(town="grid", command="Keep the lane", traffic="empty", seed=0)
    a = Episode.start(cfg, town_assets("grid"), parse_steps(cfg.command))
    try:
        assert [type(c) for c in a.checks] == list(CHECKS)
        assert isinstance(a.checks[1], CollisionCheck) and a.checks[1].hits == []
        assert isinstance(a.checks[2], OffroadCheck) and not a.checks[2].ever
        assert isinstance(a.checks[4], BlockedCheck) and a.checks[4].clock.idle_s == 0.0
    finally:
        a.close()
