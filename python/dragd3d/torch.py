"""dragd3d.torch: the Poisson solve, face Jacobians and the renderer as torch autograd functions.

They are the library's own differentiable LibTorch ops (geometry/poisson_op.h,
render/renderer.h), so their graphs are torch's graphs: ``.backward()`` and
``torch.autograd.gradcheck`` work on them, in float32 and float64. The solve runs in float64
(CHOLMOD) whatever the input's dtype; the result has the input's dtype.
"""
import numpy as _np
import torch as _torch

from . import _dragd3d

__all__ = ["PoissonSolver", "render"]


class PoissonSolver:
    """PoissonSolver(V, F, boundary="soft", fixed=None): the Neural Jacobian Fields Poisson solve,
    factored once (CHOLMOD).

    V (n, 3) rest positions, F (m, 3) triangles (one connected component). ``solve(J)`` gives
    the vertices (n, 3) whose face Jacobians best match J (m, 3, 3) (least squares, weighted by
    face area): L V = ∇ᵀA J. The translation (L's null space) is fixed as in DESIGN §1.1:
    ``boundary="soft"`` pins one vertex, then translates so that the bounding-box centre of the
    ``fixed`` vertices (default: all) stays where it is in V; ``boundary="hard"`` keeps the
    ``fixed`` vertices at their rest positions (Dirichlet). Backward of solve is one more solve
    with the same factor.
    """

    def __init__(self, V, F, boundary="soft", fixed=None):
        if fixed is not None:
            fixed = [int(i) for i in _np.asarray(fixed).reshape(-1)]
        self._solver = _dragd3d._PoissonSolver(V, F, boundary, fixed)
        self.F = _torch.as_tensor(_np.asarray(F.detach().cpu() if hasattr(F, "detach") else F), dtype=_torch.int64)

    @property
    def num_vertices(self):
        """n, the vertex count."""
        return self._solver.num_vertices

    @property
    def num_faces(self):
        """m, the face count."""
        return self._solver.num_faces

    def solve(self, J):
        """solve(J) -> V: J (m, 3, 3) float32/float64 target Jacobians (row r = the gradient of
        coordinate r), differentiable; returns (n, 3) of J's dtype."""
        return self._solver.solve(J)

    def jacobians(self, V):
        """jacobians(V) -> J: face Jacobians (m, 3, 3) of positions V (n, 3) float32/float64,
        differentiable: J_f = Vᵀ∇_fᵀ, row r the gradient of coordinate r on face f.
        ``solve(jacobians(V))`` is V up to the translation that ``boundary``/``fixed`` fix."""
        return self._solver.jacobians(V)

    def rest_jacobians(self):
        """The Jacobians (m, 3, 3) float64 of the rest positions."""
        return self._solver.rest_jacobians()

    def solve_raw(self, b):
        """solve_raw(b) -> x: one raw solve L x = b (n, 3) float64 with the factor, no autograd
        and no translation (benchmarks: the floor a solve is compared against)."""
        return self._solver.solve_raw(b)


def render(V, F, cameras, *, uv=None, fuv=None, texture=None, face_albedo=None,
           background=(0.0, 0.0, 0.0), light_power=5.0, ambient=0.0, antialias=True, srgb=True,
           smooth_normals=True, two_sided_lighting=False):
    """render(V, F, cameras, ...) -> images (B, H, W, 3)

    The differentiable renderer of the prior (DESIGN §1.4, §1.6): V (n, 3) float32/float64
    positions in the cameras' (normalised) frame, F (m, 3) triangles, cameras a list of
    ``dragd3d.Camera`` (same size). Gradients flow to V (barycentrics, normals, lighting and
    silhouettes through the antialiasing) and to ``texture``. Optional: ``uv`` (t, 2) texture
    coordinates (v up) with ``fuv`` (m, 3) and ``texture`` (H, W, 3) linear RGB albedo;
    ``face_albedo`` (m, 3) linear RGB of untextured faces (default 0.5 grey); ``background``
    sRGB; a point light at the camera of power ``light_power``. Images are sRGB in [0, 1]
    (``srgb=False``: linear), of V's dtype.
    """
    if isinstance(cameras, _dragd3d.Camera):
        cameras = [cameras]
    return _dragd3d._render(V, F, list(cameras), uv, fuv, texture, face_albedo, list(background),
                            light_power, ambient, antialias, srgb, smooth_normals, two_sided_lighting)
