import numpy as np

from lego_protocol.camera import CameraModel
from lego_drive.data.projection import goal_mask, goal_pixel, ground_polygon_pixels, scaled_camera


def _iou(a, b):
    a, b = a > 0, b > 0
    return (a & b).sum() / max((a | b).sum(), 1)


def test_mask_at_half_resolution_matches_the_downscaled_full_mask():
    import cv2

    cam = CameraModel.front(640, 480)
    region = np.array([[8.0, -1.6], [18.0, -1.6], [18.0, 1.6], [8.0, 1.6]])
    full = goal_mask(cam, region)
    half = goal_mask(scaled_camera(cam, 320, 240), region)
    down = cv2.resize(full, (320, 240), interpolation=cv2.INTER_AREA) > 127
    assert half.shape == (240, 320) and full.sum() > 0
    assert _iou(half, down) > 0.9


def test_goal_pixel_round_trips_through_the_ground_plane():
    cam = scaled_camera(CameraModel.front(640, 480), 256, 192)
    for p in ([12.0, 0.5], [30.0, -4.0], [6.0, 2.0]):
        uv = goal_pixel(cam, p)
        back = cam.pixel_to_ground(uv)[0]
        assert np.allclose(back, p, atol=1e-6)


def test_a_region_behind_the_camera_has_no_pixels_and_one_across_the_near_plane_is_clipped():
    cam = CameraModel.front(640, 480)
    assert ground_polygon_pixels(cam, [[-10, -1], [-5, -1], [-5, 1], [-10, 1]]) is None
    assert goal_mask(cam, [[-10, -1], [-5, -1], [-5, 1], [-10, 1]]).sum() == 0
    m = goal_mask(cam, [[-5, -1], [10, -1], [10, 1], [-5, 1]])
    assert m.sum() > 0 and m[-1].any()  # the near part reaches the bottom row
    assert np.isnan(goal_pixel(cam, [-3.0, 0.0])).all()
