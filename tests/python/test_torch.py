"""dragd3d.torch: gradcheck in float64 of PoissonSolver.solve, .jacobians and render; float32;
solve(jacobians(V)) gives V back."""
import numpy as np
import pytest
import torch

import dragd3d
from conftest import grid


@pytest.fixture
def mesh():
    return grid(5, 4)


def test_solve_inverts_jacobians(mesh):
    V, F = mesh
    s = dragd3d.torch.PoissonSolver(V, F)
    assert (s.num_vertices, s.num_faces) == (len(V), len(F))
    Vt = torch.tensor(V)
    J = s.jacobians(Vt)
    assert J.shape == (len(F), 3, 3) and J.dtype == torch.float64
    assert torch.allclose(J, s.rest_jacobians(), atol=1e-12)
    # The soft boundary keeps the bounding-box centre of all vertices: V comes back exactly.
    assert torch.allclose(s.solve(J), Vt, atol=1e-9)
    # A scaled pose: the solve of 2·J is V scaled by 2 about the bounding-box centre.
    c = (Vt.max(0).values + Vt.min(0).values) / 2
    assert torch.allclose(s.solve(2 * J), 2 * (Vt - c) + c, atol=1e-9)
    # Hard: the fixed vertices stay.
    h = dragd3d.torch.PoissonSolver(V, F, boundary="hard", fixed=[0, 4, 15, 19])
    X = h.solve(2 * J)
    assert torch.equal(X[[0, 4, 15, 19]], Vt[[0, 4, 15, 19]])
    assert not torch.allclose(X, Vt)


def test_gradcheck_solve_and_jacobians_float64(mesh):
    V, F = mesh
    for boundary, fixed in (("soft", None), ("hard", [0, 4, 19])):
        s = dragd3d.torch.PoissonSolver(V, F, boundary=boundary, fixed=fixed)
        J = (s.rest_jacobians() + 0.05 * torch.randn(len(F), 3, 3, dtype=torch.float64,
                                                   generator=torch.Generator().manual_seed(1)))
        J.requires_grad_(True)
        assert torch.autograd.gradcheck(s.solve, (J,), eps=1e-6, atol=1e-6)
    Vt = torch.tensor(V, requires_grad=True)
    assert torch.autograd.gradcheck(s.jacobians, (Vt,), eps=1e-6, atol=1e-6)


def test_float32_in_float32_out_with_gradients(mesh):
    V, F = mesh
    # No ties in the bounding box (the soft re-centring's gradient goes to the extreme vertices).
    V = V + 1e-3 * np.random.default_rng(5).standard_normal(V.shape)
    s = dragd3d.torch.PoissonSolver(V, F)
    V32 = torch.tensor(V, dtype=torch.float32, requires_grad=True)
    X = s.solve(s.jacobians(V32) * 1.1)
    assert X.dtype == torch.float32 and X.shape == V32.shape
    X.square().sum().backward()
    assert V32.grad is not None and V32.grad.dtype == torch.float32 and torch.isfinite(V32.grad).all()
    # Against float64.
    V64 = torch.tensor(V, requires_grad=True)
    s.solve(s.jacobians(V64) * 1.1).square().sum().backward()
    assert torch.allclose(V32.grad.double(), V64.grad, rtol=1e-4, atol=1e-5)


def oblique(res=24):
    return dragd3d.Camera(elevation_deg=20, azimuth_deg=30, distance=3, resolution=res)


def test_render_images_and_gradcheck_float64():
    V = np.array([[-0.6, -0.5, 0.0], [0.55, -0.45, 0.1], [0.05, 0.6, -0.1]])
    F = np.array([[0, 1, 2]])
    img = dragd3d.torch.render(torch.tensor(V, dtype=torch.float32), F, [oblique(32), dragd3d.canonical_view("front", 32)])
    assert img.shape == (2, 32, 32, 3) and img.dtype == torch.float32
    assert (img > 0).any() and (img == 0).any()  # the triangle on black
    w = torch.rand(1, 24, 24, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    base = torch.tensor(V)

    def f(x):  # one corner moving: shading, barycentrics and the silhouette's antialiasing
        Vx = base + torch.nn.functional.pad(x, (0, 0, 0, 2))
        return (dragd3d.torch.render(Vx, F, [oblique()], ambient=0.1, light_power=2.0, background=(0.1, 0.1, 0.1)) * w).sum()

    x = torch.tensor([[0.01, 0.02, -0.01]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(f, (x,), eps=1e-6, atol=1e-5, rtol=1e-3)
    g = torch.autograd.grad(f(x), x)[0]
    assert g.abs().max() > 1e-2


def test_render_texture_gradient_float64():
    V, F = grid(4, 4, size=1.2)
    V = V - V.mean(0)
    uv = torch.tensor(V[:, :2] / 1.3 + 0.5)
    tex = torch.rand(8, 8, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(3)).requires_grad_(True)
    cam = dragd3d.Camera(elevation_deg=0, azimuth_deg=0, distance=2.5, resolution=16)
    w = torch.rand(1, 16, 16, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(4))

    def f(t):
        return (dragd3d.torch.render(torch.tensor(V), F, [cam], uv=uv, fuv=F, texture=t, srgb=False,
                                     two_sided_lighting=True) * w).sum()

    assert torch.autograd.gradcheck(f, (tex,), eps=1e-6, atol=1e-6)
    assert torch.autograd.grad(f(tex), tex)[0].abs().sum() > 0
