import pytest

from cosim.annotate import EgoOnMap, ground
from lego_protocol.commands import AtomicCommand, CommandError, parse_atomic


@pytest.mark.parametrize("text,kind,target,side", [
    ("Keep the lane", "keep_lane", "", ""),
    ("Maintain the same lane", "keep_lane", "", ""),
    ("Switch to the left lane", "lane_left", "", ""),
    ("Please change lanes to the right.", "lane_right", "", ""),
    ("Take right at the next intersection", "turn_right", "", ""),
    ("Turn left from the gas station", "turn_left", "", ""),
    ("Take the straight exit", "straight", "", ""),
    ("Stop at the bus stop", "stop_bus_stop", "", ""),
    ("Park in the parking area", "park_area", "", ""),
    ("Park behind the bike in front", "park_behind", "bike", ""),
    ("Park behind the bus", "park_behind", "bus", ""),
    ("Slow down at the food stall on the right", "slow_at", "food_stall", "right"),
    ("Stop at the cafe on the left", "stop_at", "cafe", "left"),
    ("pull over near the petrol station", "stop_at", "gas_station", ""),
])
def test_phrasings_parse(text, kind, target, side):
    c = parse_atomic(text)
    assert (c.kind, c.target, c.side) == (kind, target, side)


@pytest.mark.parametrize("text", ["", "Fly to the moon", "Park behind the tractor"])
def test_unknown_commands_are_errors_with_examples(text):
    with pytest.raises(CommandError, match="command|try e.g."):
        parse_atomic(text)


def test_unknown_kind_is_rejected():
    with pytest.raises(CommandError):
        AtomicCommand("teleport")


def test_no_left_lane_is_a_grounding_error(town_assets):
    a = town_assets("village")
    ego = EgoOnMap("V0_T1_1", 50.0, ["V0_T1", "T1_T2"])  # one lane each way
    with pytest.raises(CommandError, match="no lane to the left"):
        ground(parse_atomic("Switch to the left lane"), a.scene, ego)


def test_no_bus_stop_ahead_is_a_grounding_error(town_assets):
    a = town_assets("highway")
    ego = EgoOnMap("A_B_1", 20.0, ["A_B", "B_C"])
    with pytest.raises(CommandError, match="no bus stop"):
        ground(parse_atomic("Stop at the bus stop"), a.scene, ego)


def test_poi_side_is_respected(town_assets):
    a = town_assets("grid")
    # the cafe on B2C2 stands to the right of the eastbound lanes
    ego = EgoOnMap("B2C2_1", 20.0, ["B2C2"])
    g = ground(parse_atomic("Stop at the cafe on the right"), a.scene, ego)
    assert g.landmark_id == "cafe_b2c2"
    with pytest.raises(CommandError, match="no cafe on the left"):
        ground(parse_atomic("Stop at the cafe on the left"), a.scene, ego)


def test_a_turn_is_done_on_any_exit_lane_the_turn_reaches(town_assets):
    a = town_assets("grid")
    nm = a.netmap
    g = ground(parse_atomic("Turn right at the next intersection"), a.scene, EgoOnMap("B2A2_2", 20.0, ["B2A2"]))
    exit_edge = nm.lanes[g.lane_id].edge_id
    assert g.lane_id in g.target_lanes and {nm.lanes[t].edge_id for t in g.target_lanes} == {exit_edge}
    reached = {k.to_lane for ln in nm.car_lanes_of_edge("B2A2") for k in nm.successors(ln) if k.direction in "rR"}
    assert set(g.target_lanes) == {t for t in reached if nm.lanes[t].edge_id == exit_edge}


def test_turn_goal_lies_on_the_exit_lane(town_assets):
    a = town_assets("village")
    ego = EgoOnMap("V0_T1_1", 300.0, ["V0_T1"])
    g = ground(parse_atomic("Turn right at the next intersection"), a.scene, ego)
    assert a.netmap.lanes[g.lane_id].edge_id == "T1_TS1"
    assert g.route[:2] == ["V0_T1", "T1_TS1"]


def test_composite_phrasings_split_into_steps_and_specs_round_trip():
    from lego_protocol.commands import parse_step_spec, parse_steps, step_spec

    steps = parse_steps("Switch to the left lane, then stop at the cafe on the right")
    assert [step_spec(s) for s in steps] == ["lane_left", "stop_at:cafe:right"]
    assert [s.kind for s in parse_steps("Turn right at the next intersection and stop at the bus stop")] == [
        "turn_right", "stop_bus_stop"]
    assert step_spec(parse_step_spec("park_behind:bike")) == "park_behind:bike"
    for bad in ("stop_at", "fly", "turn_left:cafe", "stop_at:cafe:up", "a:b:c:d"):
        with pytest.raises(CommandError):
            parse_step_spec(bad)


def test_a_crosswalk_is_named_as_one_and_a_crossing_is_an_intersection():
    from lego_protocol.commands import parse_atomic, parse_steps

    for text in ("Stop before the crosswalk", "Let the pedestrians cross", "Wait at the zebra crossing",
                 "Wait for the person to cross"):
        assert parse_atomic(text).kind == "stop_crossing", text
    assert parse_atomic("Turn right at the crossing").kind == "turn_right"
    assert [c.kind for c in parse_steps("Wait for the person to cross, then turn right")] == ["stop_crossing",
                                                                                             "turn_right"]
