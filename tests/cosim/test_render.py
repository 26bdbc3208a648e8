import numpy as np
import pytest

from cosim import labels as L
from lego_protocol.camera import CameraModel
from cosim.looks import LOOK_NAMES
from cosim.preview import preview
from cosim.render import Renderer
from cosim.world import VehicleState


GROUND_IDS = [L.GROUND, L.ROAD, L.SIDEWALK, L.MARKING, L.CROSSING, L.PARKING, L.BUS_STOP, L.KERB]


def overlap(mask, lab, ids) -> float:
    """Share of the ground visible under the mask that is one of `ids` (objects may stand in front)."""
    m = (mask > 0) & np.isin(lab, GROUND_IDS)
    return float(np.isin(lab[m], ids).mean()) if m.any() else 0.0


@pytest.mark.parametrize("town,command,ids", [
    ("grid", "Stop at the bus stop", [L.BUS_STOP, L.MARKING]),
    ("arterial", "Park in the parking area", [L.PARKING, L.MARKING]),
    ("suburb", "Switch to the left lane", [L.ROAD, L.MARKING]),
    ("village", "Keep the lane", [L.ROAD, L.MARKING]),
])
def test_goal_mask_lies_on_the_right_surface(town_assets, town, command, ids):
    pv = preview(town_assets(town), command, "empty", "day", seed=1)
    assert (pv.goal_mask > 0).sum() > 20  # a 30 m bus stop 70 m ahead is a thin sliver
    assert overlap(pv.goal_mask, pv.frame.labels, ids) > 0.85


def test_lane_change_mask_is_left_of_the_ego_lane(town_assets):
    pv = preview(town_assets("suburb"), "Switch to the left lane", "empty", "day", seed=1)
    cols = np.nonzero(pv.goal_mask)[1]
    assert cols.mean() < pv.goal_mask.shape[1] / 2


def test_scene_labels_show_the_parked_target(town_assets):
    pv = preview(town_assets("grid"), "Park behind the car in front", "dense", "day", seed=2)
    present = set(np.unique(pv.frame.labels))
    assert {L.SKY, L.GROUND, L.ROAD, L.MARKING, L.CAR} <= present


def test_near_objects_occlude_far_ones(town_assets):
    a = town_assets("village")
    (x, y), h = a.netmap.point_on_lane("T2_V3_0", 200.0)
    import math

    def at(d, vid, cls="car"):
        return VehicleState(vid, cls, x + d * math.cos(h), y + d * math.sin(h), h, 0.0, 4.5, 1.8, 1.5, False)

    r = Renderer(a.scene, CameraModel.front(), "day")
    far_only = r.render((x, y, h), [at(30.0, "far", "bus")]).labels
    both = r.render((x, y, h), [at(30.0, "far", "bus"), at(12.0, "near")]).labels
    assert (far_only == L.BUS).sum() > 0
    assert (both == L.BUS).sum() < (far_only == L.BUS).sum()  # the near car hides part of the bus
    assert (both == L.CAR).sum() > 0


def test_vehicle_straddling_the_near_plane_is_clipped_not_garbled(town_assets):
    a = town_assets("village")
    (x, y), h = a.netmap.point_on_lane("T2_V3_0", 200.0)
    r = Renderer(a.scene, CameraModel.front(), "day")
    # a bus alongside in the lane to the left, from 4 m behind the ego to 8 m ahead: its side
    # face crosses the near plane and must be clipped there
    v = VehicleState("close", "bus", x + 2.0, y + 3.2, h, 0.0, 12.0, 2.5, 3.2, False)
    f = r.render((x, y, h), [v])
    bus = f.labels == L.BUS
    assert bus.mean() > 0.05
    assert bus[:, :320].sum() > 10 * bus[:, 320:].sum()  # on the left, not smeared across the frame


@pytest.mark.sim
@pytest.mark.parametrize("look", LOOK_NAMES)
def test_every_look_renders_deterministically_at_both_sizes(town_assets, look):
    a = town_assets("grid")
    (x, y), h = a.netmap.point_on_lane("A1A2_1", 40.0)
    for w, hgt in ((640, 480), (1600, 1200)):
        r1 = Renderer(a.scene, CameraModel.front(w, hgt), look, seed=3)
        r2 = Renderer(a.scene, CameraModel.front(w, hgt), look, seed=3)
        f1, f2 = r1.render((x, y, h), frame_index=5), r2.render((x, y, h), frame_index=5)
        assert f1.image.shape == (hgt, w, 3) and f1.labels.shape == (hgt, w)
        assert np.array_equal(f1.image, f2.image)


@pytest.mark.sim
def test_looks_differ(town_assets):
    a = town_assets("grid")
    (x, y), h = a.netmap.point_on_lane("A1A2_1", 40.0)
    means = {lk: Renderer(a.scene, CameraModel.front(160, 120), lk).render((x, y, h)).image.mean()
             for lk in LOOK_NAMES}
    assert means["night"] < means["dusk"] < means["day"]
    assert means["fog"] > means["rain"]


def test_overlapping_junction_surfaces_do_not_cancel(town_assets):
    # inside a junction the internal lanes and the junction shape overlap: all of it is road
    a = town_assets("arterial")
    j = a.netmap.junctions["J1"]

    r = Renderer(a.scene, CameraModel.front(), "day")
    pose = (j.x_m - 30.0, j.y_m - 4.8, 0.0)  # 30 m before J1 on the eastbound approach
    lab = r.render(pose).labels
    cam = r.cam
    # the ground 5..25 m straight ahead projects to a column of pixels that must all be road-ish
    pts = np.array([[x, 0.0, 0.0] for x in np.linspace(5, 40, 30)])
    uv, _ = cam.project(pts)
    vals = lab[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    assert np.isin(vals, [L.ROAD, L.MARKING, L.CROSSING]).all(), vals


@pytest.mark.sim
def test_a_strip_frame_drawn_later_is_the_frame_its_step_would_have_drawn(town_assets):
    """An agent that reads no frames has its strip's frames drawn only when the pictures are written
    (`StripFrame`): from what its step kept, the same image as drawing it then."""
    from cosim.episode import Episode, EpisodeConfig
    from cosim.trace import StripFrame
    from lego_protocol.commands import parse_steps

    cfg = EpisodeConfig(town="grid", command="Keep the lane", traffic="dense", seed=2, weather="rain")
    ep = Episode.start(cfg, town_assets("grid"), parse_steps(cfg.command))
    try:
        w, e = ep.world, ep.world.ego
        then = ep.render().image
        kept = StripFrame(w.step_index, (e.x_m, e.y_m, e.yaw_rad), users=w.road_users(), tl_states=w.tl_states())
        for _ in range(30):
            w.step()
        assert w.road_users() != kept.users  # the traffic moved on
        assert np.array_equal(kept.draw(ep.renderer), then)
        assert StripFrame(0, kept.pose, then).draw(None) is then  # one drawn for the agent is kept as it is
    finally:
        ep.close()
