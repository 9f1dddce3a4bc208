"""dragd3d.torch: the Poisson solve, face Jacobians and the renderer as torch autograd functions.

They are the library's own differentiable LibTorch ops (geometry/poisson_op.h,
render/renderer.h), so their graphs are torch's graphs: ``.backward()`` and
``torch.autograd.gradcheck`` work on them, in float32 and float64. The solve runs in float64
(CHOLMOD) whatever the input's dtype; the result has the input's dtype.
"""
import torch as _torch

from . import InvalidInput, _as_numpy, _dragd3d, _indices

__all__ = ["PoissonSolver", "render"]


def _as_tensor(x):
    """A tensor as it is (its graph kept); anything else NumPy reads, as a tensor of its values."""
    return x if isinstance(x, _torch.Tensor) else _torch.as_tensor(_as_numpy(x))


class PoissonSolver:
    """PoissonSolver(V, F, boundary="soft", fixed=None): the Neural Jacobian Fields Poisson solve,
    factored once (CHOLMOD).

    V (n, 3) rest positions, F (m, 3) triangles (one connected component; every vertex in a
    face). ``fixed``: vertex indices or a boolean mask (n,), as everywhere in dragd3d (floats
    are refused). ``solve(J)`` gives
    the vertices (n, 3) whose face Jacobians best match J (m, 3, 3) (least squares, weighted by
    face area): L V = ∇ᵀA J. The translation (L's null space) is fixed as in DESIGN §1.1:
    ``boundary="soft"`` pins one vertex, then translates so that the bounding-box centre of the
    ``fixed`` vertices (default: all) stays where it is in V; ``boundary="hard"`` keeps the
    ``fixed`` vertices at their rest positions (Dirichlet; ``fixed`` is then required).
    Backward of solve is one more solve with the same factor. The solve runs at torch's thread
    count (``torch.set_num_threads``), as the rest of the user's torch code.
    """

    def __init__(self, V, F, boundary="soft", fixed=None):
        n = len(V)
        if fixed is not None:
            fixed = _indices(fixed, "fixed", n, "vertices").tolist()
        elif boundary == "hard":
            raise InvalidInput("PoissonSolver: boundary=\"hard\" needs fixed=, the vertices kept at their rest "
                               "positions (indices or a boolean mask (n,)); fixed=None is for boundary=\"soft\" "
                               "(the bounding-box centre of all vertices stays put)")
        self._solver = _dragd3d._PoissonSolver(V, F, boundary, fixed)
        self.F = _torch.as_tensor(_as_numpy(F), dtype=_torch.int64)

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
        coordinate r; a tensor, or a NumPy array), differentiable; returns (n, 3) of J's dtype.

        With ``boundary="soft"`` the translation comes from the bounding box of the ``fixed``
        vertices, a max/min: where two vertices tie for an extreme coordinate (a symmetric mesh at
        its rest pose), the re-centring is not differentiable and backward gives one subgradient
        (torch's max/min rule), so a finite-difference gradcheck fails there; away from ties (or
        with ``boundary="hard"``) the gradient is exact."""
        return self._solver.solve(_as_tensor(J))

    def jacobians(self, V):
        """jacobians(V) -> J: face Jacobians (m, 3, 3) of positions V (n, 3) float32/float64 (a
        tensor, or a NumPy array), differentiable: J_f = Vᵀ∇_fᵀ, row r the gradient of coordinate
        r on face f. ``solve(jacobians(V))`` is V up to the translation that ``boundary``/``fixed``
        fix."""
        return self._solver.jacobians(_as_tensor(V))

    def rest_jacobians(self):
        """The Jacobians (m, 3, 3) float64 of the rest positions."""
        return self._solver.rest_jacobians()

    def solve_raw(self, b):
        """solve_raw(b) -> x: one raw solve L x = b (n, 3) float64 with the factor, no autograd
        and no translation (benchmarks: the floor a solve is compared against)."""
        return self._solver.solve_raw(b)


def render(V, F, cameras, *, uv=None, fuv=None, texture=None, face_albedo=None, mesh=None,
           background=(0.0, 0.0, 0.0), light_power=5.0, ambient=0.0, antialias=True, srgb=True,
           smooth_normals=True, two_sided_lighting=False):
    """render(V, F, cameras, ...) -> images (B, H, W, 3)

    The differentiable renderer of the prior (DESIGN §1.4, §1.6): V (n, 3) float32/float64
    positions in the cameras' (normalised) frame, F (m, 3) triangles, cameras a list of
    ``dragd3d.Camera`` (same size). Gradients flow to V (barycentrics, normals, lighting and
    silhouettes through the antialiasing) and to ``texture``. Optional: ``uv`` (t, 2) texture
    coordinates (v up) with ``fuv`` (m, 3) and ``texture`` (H, W, 3) linear RGB albedo;
    ``face_albedo`` (m, 3) linear RGB of untextured faces (default 0.5 grey). Or ``mesh``, a
    ``dragd3d.Mesh`` with F its faces: its materials as the prior renders them -- every
    material's texture (map_Kd / baseColorTexture) on that material's faces, Kd elsewhere,
    vertex colours (F may then be None). ``background`` sRGB; a point light at the camera of
    power ``light_power``. Images are sRGB in [0, 1] (``srgb=False``: linear), of V's dtype. V
    may be a NumPy array (no gradient then).
    """
    if isinstance(cameras, _dragd3d.Camera):
        cameras = [cameras]
    if F is None and mesh is not None:
        F = mesh.F
    return _dragd3d._render(_as_tensor(V), F, list(cameras), uv, fuv, texture, face_albedo, mesh, list(background),
                            light_power, ambient, antialias, srgb, smooth_normals, two_sided_lighting)
