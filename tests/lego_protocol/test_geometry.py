import math

import numpy as np
import pytest

from lego_protocol import geometry as geo


def test_world_to_local_hand_computed():
    # ego at (10, 5) facing +y (yaw 90 deg): a point 3 m north of it is 3 m ahead; 2 m east is 2 m right
    pose = (10.0, 5.0, math.pi / 2)
    local = geo.world_to_local([(10.0, 8.0), (12.0, 5.0)], pose)
    np.testing.assert_allclose(local, [[3.0, 0.0], [0.0, -2.0]], atol=1e-12)
    np.testing.assert_allclose(geo.local_to_world(local, pose), [[10.0, 8.0], [12.0, 5.0]], atol=1e-12)


def test_world_to_local_rotated_45():
    pose = (1.0, 1.0, math.pi / 4)
    local = geo.world_to_local([(2.0, 2.0)], pose)
    np.testing.assert_allclose(local, [[math.sqrt(2), 0.0]], atol=1e-12)


@pytest.mark.parametrize("angle,yaw", [(0.0, math.pi / 2), (90.0, 0.0), (180.0, -math.pi / 2), (270.0, math.pi)])
def test_sumo_angle_conversion(angle, yaw):
    assert abs(geo.wrap_angle(geo.sumo_angle_to_yaw(angle) - yaw)) < 1e-12
    assert abs((geo.yaw_to_sumo_angle(yaw) - angle + 180) % 360 - 180) < 1e-9


def test_project_and_interpolate_round_trip_on_a_bend():
    t = np.linspace(0, math.pi / 2, 50)
    arc = np.column_stack([20 * np.cos(t), 20 * np.sin(t)])  # quarter circle, radius 20
    s_true = np.array([3.0, 10.0, 25.0])
    pts, heading = geo.interpolate(arc, s_true)
    n = np.column_stack([-np.sin(heading), np.cos(heading)])
    s, d = geo.project(arc, pts + 1.5 * n)
    np.testing.assert_allclose(s, s_true, atol=0.05)
    np.testing.assert_allclose(d, 1.5, atol=0.05)


def test_offset_is_left_positive():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(geo.offset(line, 2.0), [[0, 2], [10, 2]])
    np.testing.assert_allclose(geo.offset(line, -1.0), [[0, -1], [10, -1]])


def test_boxes_overlap():
    a = geo.box_corners(0, 0, 0, 4, 2)
    assert geo.boxes_overlap(a, geo.box_corners(3.5, 0, 0, 4, 2))
    assert not geo.boxes_overlap(a, geo.box_corners(4.5, 0, 0, 4, 2))
    assert not geo.boxes_overlap(a, geo.box_corners(2.6, 2.6, math.pi / 4, 2, 1))
    assert geo.boxes_overlap(a, geo.box_corners(2.0, 1.4, math.pi / 4, 2, 1))


def test_points_in_polygon_and_centroid():
    sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    assert geo.points_in_polygon(sq, [(1, 1), (3, 1)]).tolist() == [True, False]
    np.testing.assert_allclose(geo.polygon_centroid(sq), [1, 1])


def test_degenerate_polyline_is_a_clear_error():
    with pytest.raises(ValueError, match="two distinct points"):
        geo.project(np.array([[1.0, 1.0], [1.0, 1.0]]), [(0, 0)])


def test_far_points_do_not_project_onto_a_stray_end_segment():
    # a path starting with a 0.3 m sideways stub, then 100 m straight east
    path = np.array([[0.0, 0.3], [0.0, 0.0], [100.0, 0.0]])
    s, d = geo.project(path, [(60.0, -15.0), (0.0, 5.0), (110.0, 2.0)])
    np.testing.assert_allclose(s, [60.3, -4.7, 110.3], atol=1e-9)
    np.testing.assert_allclose(d, [-15.0, 0.0, 2.0], atol=1e-9)


def test_a_prepared_polyline_projects_and_interpolates_as_the_functions_do():
    rng = np.random.default_rng(3)
    poly = np.cumsum(rng.normal(size=(12, 2)), axis=0)
    poly[4] = poly[3]  # a duplicate vertex is dropped alike
    line = geo.PreparedPolyline(poly)
    for _ in range(20):
        pts = rng.normal(scale=5.0, size=(7, 2))
        assert all(np.array_equal(a, b) for a, b in zip(line.project(pts), geo.project(poly, pts)))
        s = rng.uniform(-5.0, 30.0, size=9)
        assert all(np.array_equal(a, b) for a, b in zip(line.interpolate(s), geo.interpolate(poly, s)))
    with pytest.raises(ValueError):
        geo.PreparedPolyline(np.array([[1.0, 2.0], [1.0, 2.0]]))


def test_sumo_angle_to_yaw_is_wrap_angle_to_the_last_bit():
    for deg in np.concatenate([np.random.default_rng(0).uniform(-720.0, 720.0, 5000), [0.0, 90.0, 180.0, 270.0, 360.0]]):
        assert geo.sumo_angle_to_yaw(float(deg)) == float(geo.wrap_angle(math.radians(90.0 - float(deg))))
