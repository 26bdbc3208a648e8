import math

import numpy as np
import pytest

from lego_protocol.camera import CameraModel


def test_known_point_projects_to_the_expected_pixel():
    # no pitch, camera 1.5 m high at the rear axle: a point 10 m ahead, 2 m left, 1.5 m up
    cam = CameraModel.front(640, 480, hfov_deg=90.0, mount_x_m=0.0, mount_z_m=1.5, pitch_down_deg=0.0)
    uv, front = cam.project(np.array([[10.0, 2.0, 1.5]]))
    # f = 320 px; u = 320 - 320 * 2 / 10 = 256; v = 240 (on the horizon)
    assert front[0]
    np.testing.assert_allclose(uv[0], [256.0, 240.0], atol=1e-9)


def test_pitch_moves_the_horizon_up():
    cam = CameraModel.front(640, 480, pitch_down_deg=6.0)
    uv, _ = cam.project(np.array([[1e6, 0.0, 1.5]]))
    assert uv[0, 1] == pytest.approx(240 - 320 * math.tan(math.radians(6.0)), abs=0.05)


def test_ground_back_projection_inverts_projection():
    cam = CameraModel.front(1600, 1200)
    pts = np.array([[8.0, -1.5, 0.0], [25.0, 3.0, 0.0], [60.0, 0.0, 0.0]])
    uv, front = cam.project(pts)
    assert front.all()
    np.testing.assert_allclose(cam.pixel_to_ground(uv), pts[:, :2], atol=1e-6)
    assert np.isnan(cam.pixel_to_ground([(800, 10)])).all()  # sky


def test_points_behind_are_flagged():
    uv, front = CameraModel.front().project(np.array([[-5.0, 0.0, 0.0]]))
    assert not front[0] and np.isnan(uv[0]).all()


def test_intrinsics_keep_the_field_of_view_at_the_papers_resolution():
    a, b = CameraModel.front(640, 480), CameraModel.front(1600, 1200)
    assert b.K[0, 0] / a.K[0, 0] == pytest.approx(2.5)
    with pytest.raises(ValueError):
        CameraModel.front(8, 8)
