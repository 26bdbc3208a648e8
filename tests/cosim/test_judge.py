import numpy as np

from cosim.annotate import Goal
from lego_protocol.commands import AtomicCommand
from cosim.judge import DONE, PENDING, REACHED_OFFROAD, StepJudge
from sumo_scenarios.netmap import NetMap


def _goal(kind: str) -> Goal:
    return Goal(AtomicCommand(kind), np.zeros((4, 2)), np.array([50.0, 0.0]), 0.0, "e_0", ["e"],
                target_lanes=("e_0",))


def test_a_stop_is_done_after_a_second_standing_in_the_radius_and_not_after_leaving_the_road():
    nm = NetMap({}, {}, {}, {}, {})
    j = StepJudge(_goal("stop_bus_stop"), nm)
    verdicts = [j.update([48.0, 0.5], 0.05, "e_0", False) for _ in range(10)]
    assert verdicts[:9] == [PENDING] * 9 and verdicts[9] == DONE and abs(j.distance_m - np.hypot(2.0, 0.5)) < 1e-9
    moving = StepJudge(_goal("stop_bus_stop"), nm)
    assert {moving.update([48.0, 0.0], 0.5, "e_0", False) for _ in range(20)} == {PENDING}
    off = StepJudge(_goal("stop_bus_stop"), nm)
    assert [off.update([49.0, 0.0], 0.0, "e_0", True) for _ in range(10)][-1] == REACHED_OFFROAD


def test_a_lane_goal_is_judged_once_when_passed_on_its_lane_within_the_radius():
    nm = NetMap({}, {}, {}, {}, {})
    ok = StepJudge(_goal("lane_left"), nm)
    assert ok.update([49.0, 1.0], 10.0, "e_0", False) == PENDING  # not yet across the goal line
    assert ok.update([50.5, 1.0], 10.0, "e_0", False) == DONE and ok.passed_on_target_lane
    wrong_lane = StepJudge(_goal("lane_left"), nm)
    wrong_lane.update([40.0, 0.5], 10.0, "e_1", False)
    assert wrong_lane.update([50.5, 0.5], 10.0, "e_1", False) == PENDING and wrong_lane.passed_on_target_lane is False
    assert wrong_lane.update([49.9, 0.0], 10.0, "e_0", False) == PENDING  # missed for good
    slow = StepJudge(_goal("slow_at"), nm)
    slow.update([48.0, 0.0], 6.0, "e_0", False)  # too fast within the radius
    assert slow.update([50.2, 0.0], 3.0, "e_0", False) == PENDING and slow.speed_near_goal_mps == 6.0


def test_a_junction_lane_counts_as_the_lane_it_leads_into_and_the_one_it_comes_from():
    # e_0 -> :j_0 -> f_0, and another way out of the junction, :j_1 from g_0 into f_0
    nm = NetMap({}, {}, {}, {}, {}, internal_next={":j_0": "f_0", ":j_1": "f_0"},
                internal_prev={":j_0": "e_0", ":j_1": "g_0"})
    leaving = StepJudge(_goal("turn_right"), nm)  # the goal at the very end of e_0: crossed inside the junction
    leaving.update([45.0, 0.0], 8.0, "e_0", False)
    assert leaving.update([50.2, 0.0], 8.0, ":j_0", False) == DONE and leaving.passed_on_target_lane
    other = StepJudge(_goal("turn_right"), nm)  # a junction lane from another road is not the target lane
    other.update([45.0, 0.0], 8.0, "g_0", False)
    assert other.update([50.2, 0.0], 8.0, ":j_1", False) == PENDING and other.passed_on_target_lane is False
    into = StepJudge(Goal(AtomicCommand("turn_right"), np.zeros((4, 2)), np.array([50.0, 0.0]), 0.0, "f_0", ["f"],
                          target_lanes=("f_0",)), nm)
    into.update([45.0, 0.0], 8.0, ":j_1", False)
    assert into.update([50.2, 0.0], 8.0, ":j_1", False) == DONE


def test_a_start_beyond_the_goal_line_is_no_pass_until_the_car_comes_from_behind_it():
    # a turn at an acute corner: the spawn lies beyond the line through the goal, across its heading
    nm = NetMap({}, {}, {}, {}, {})
    j = StepJudge(_goal("turn_left"), nm)
    assert j.update([70.0, 30.0], 8.0, "e_1", False) == PENDING and not j.passed
    assert j.update([40.0, 0.5], 8.0, "e_0", False) == PENDING and not j.passed
    assert j.update([50.3, 0.5], 8.0, "e_0", False) == DONE and j.passed_on_target_lane
