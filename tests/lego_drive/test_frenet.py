import math

import numpy as np
import pytest

from lego_drive.frenet import FrenetFrame, eval_quintic, quintic


def arc(radius=30.0, n=80, turn=math.pi / 2):
    t = np.linspace(0, turn, n)
    return np.column_stack([radius * np.sin(t), radius * (1 - np.cos(t))])  # starts at origin heading +x


def test_round_trip_on_a_curved_lane():
    fr = FrenetFrame(arc(), s_offset_m=-10.0)
    s = np.linspace(-5, 35, 9)
    d = np.linspace(-2, 2, 9)
    xy, _ = fr.to_cartesian(s, d)
    s2, d2 = fr.to_frenet(xy)
    np.testing.assert_allclose(s2, s, atol=0.03)
    np.testing.assert_allclose(d2, d, atol=0.03)


def test_curvature_of_the_reference():
    fr = FrenetFrame(arc(radius=25.0, n=400))
    k = fr.curvature(np.array([5.0, 15.0, 25.0]))
    np.testing.assert_allclose(k, 1 / 25.0, rtol=0.02)
    assert abs(FrenetFrame(np.array([[0, 0], [50, 0]], float)).curvature([10.0])[0]) < 1e-12


def test_quintic_meets_its_boundary_conditions():
    c = quintic(0.5, 0.1, 0.0, 3.5, 30.0)
    u = np.array([0.0, 30.0])
    np.testing.assert_allclose(eval_quintic(c, u, 30.0), [0.5, 3.5], atol=1e-9)


def test_degenerate_reference_is_rejected():
    with pytest.raises(ValueError):
        FrenetFrame(np.array([[1.0, 1.0], [1.0, 1.0]]))
