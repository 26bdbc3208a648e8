import numpy as np
import pytest

from cosim.annotate import EgoOnMap, ground
from lego_protocol.commands import CommandError, parse_steps
from cosim.episode import seed_streams
from cosim.scenario import plan_steps

TOWNS = ["grid", "arterial", "highway", "suburb", "village", "downtown"]


@pytest.mark.parametrize("command", ["Turn right at the next intersection", "Turn left at the next intersection"])
def test_a_turn_starts_well_before_the_junction_it_is_judged_at(town_assets, command):
    """The run-up is walked back along straight predecessors; a junction on the way that offers the
    same turn is where the episode grounds it (suburb's roundabout: the car started on the junction)."""
    for town in TOWNS:
        assets = town_assets(town)
        nm = assets.netmap
        for seed in range(6):
            try:
                sc = plan_steps(assets.scene, parse_steps(command), seed_streams(seed)["scenario"])
            except CommandError as e:  # highway and suburb have no left turn: a clear refusal
                assert "no junction" in str(e), (town, seed, e)
                continue
            lane = nm.lanes[sc.spawn_lane]
            start, _ = nm.point_on_lane(sc.spawn_lane, min(sc.spawn_pos_m, lane.length_m))
            goal = ground(sc.command, assets.scene, EgoOnMap(sc.spawn_lane, sc.spawn_pos_m, list(sc.route)), [])
            # the goal lies 15 m into the road turned into: 40 m leaves 25 m or more of run-up
            assert np.hypot(*(goal.point - start)) >= 40.0, (town, command, seed)
