"""The collision block's projections onto an ellipse's exterior."""
import numpy as np
import pytest
import torch

from lego_drive.planner import OptimizerConfig
from lego_drive.planner.optimizer import project_nearest, project_polar


def _points(n=400, seed=0):
    rng = np.random.default_rng(seed)
    ab = np.array([[4.85], [2.15]])
    z = rng.uniform(-1.2, 1.2, size=(2, n)) * ab
    return torch.as_tensor(z[None]), torch.as_tensor(ab[None])


def _dense_boundary(ab, m=200_000):
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    return np.stack([ab[0, 0] * np.cos(th), ab[1, 0] * np.sin(th)])


@pytest.mark.slow
@pytest.mark.parametrize("steps, tol_m", [(3, 5e-3), (10, 1e-6)])
def test_nearest_projection_finds_the_closest_boundary_point(steps, tol_m):
    """The default 3 Newton steps are within millimetres of the closest point; more converge."""
    z, ab = _points()
    p = project_nearest(z, ab, newton_steps=steps)[0].numpy()
    zz = z[0].numpy()
    inside = (zz[0] / 4.85) ** 2 + (zz[1] / 2.15) ** 2 < 1
    assert inside.sum() > 100 and (~inside).sum() > 50
    np.testing.assert_array_equal(p[:, ~inside], zz[:, ~inside])  # outside points stay
    # inside points land on the boundary, at the distance of the closest of 200k boundary samples
    assert np.abs((p[0] / 4.85) ** 2 + (p[1] / 2.15) ** 2 - 1)[inside].max() < 1e-9
    bd = _dense_boundary(ab[0].numpy())
    zi = zz[:, inside]
    best = np.sqrt(((zi[:, :, None] - bd[:, None, :]) ** 2).sum(axis=0)).min(axis=1)
    got = np.sqrt(((zi - p[:, inside]) ** 2).sum(axis=0))
    assert np.abs(got - best).max() < tol_m, np.abs(got - best).max()


def test_nearest_projection_never_moves_further_than_the_polar_one():
    z, ab = _points(seed=1)
    d_near = (project_nearest(z, ab) - z).square().sum(dim=1).sqrt()
    d_polar = (project_polar(z, ab) - z).square().sum(dim=1).sqrt()
    assert bool((d_near <= d_polar + 1e-9).all())
    assert float((d_polar - d_near).max()) > 0.1  # and they differ where a != b


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_nearest_projection_is_finite_at_the_centre_and_on_the_axes(dtype):
    z = torch.tensor([[[0.0, 1.0, 0.0, -3.0, 0.0], [0.0, 0.0, -1.0, 0.0, 2.0]]], dtype=dtype, requires_grad=True)
    ab = torch.tensor([[[4.85], [2.15]]], dtype=dtype)
    p = project_nearest(z, ab)
    p.sum().backward()
    assert torch.isfinite(p).all() and torch.isfinite(z.grad).all()
    r = (p[0, 0] / 4.85) ** 2 + (p[0, 1] / 2.15) ** 2
    assert float((r - 1).abs().max().detach()) < 1e-4


def test_unknown_projection_is_refused():
    with pytest.raises(ValueError, match="collision_projection"):
        OptimizerConfig(collision_projection="radial")


def test_nearest_projection_gradients_are_the_implicit_functions():
    """The backward pass (implicit function at the root) against central differences of the
    converged projection, for the points and for the semi-axes."""
    z, ab = _points(n=60, seed=2)
    z = z.clone().requires_grad_(True)
    ab = ab.clone().requires_grad_(True)
    g = torch.as_tensor(np.random.default_rng(3).normal(size=(1, 2, 60)))
    (project_nearest(z, ab, newton_steps=20) * g).sum().backward()

    def f(zz, aa):
        with torch.no_grad():
            return float((project_nearest(zz, aa, newton_steps=20) * g).sum())

    h = 1e-6
    for x, grad in ((z, z.grad), (ab, ab.grad)):
        fd = torch.zeros_like(x)
        for i in np.ndindex(*x.shape):
            e = torch.zeros_like(x)
            e[i] = h
            fd[i] = (f(*(((z + e), ab) if x is z else (z, ab + e))) - f(*(((z - e), ab) if x is z else (z, ab - e))))
            fd[i] /= 2 * h
        torch.testing.assert_close(grad, fd, rtol=1e-4, atol=1e-6)
