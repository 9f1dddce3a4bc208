"""dragd3d: DragD3D mesh editing from Python (docs/python.md).

NumPy arrays in and out -- positions V (n, 3) float64 and triangles F (m, 3) int64, 0-based --
over the same library as the ``dragd3d`` CLI, so an edit gives the CLI's vertices bit for bit.

    read_mesh(path) / write_mesh(path, mesh, V=None)   meshes with everything their file carries
    Edit.from_spec(spec, **overrides) / Edit(V, F, handles=...)   an edit you can step
    arap(...)                                           the ARAP baseline on the same inputs
    metrics(rest, result, F, spec=None)                 what ``dragd3d metrics --json`` reports
    dragd3d.torch                                       PoissonSolver and render, with autograd

Errors are ``InvalidInput`` (a ValueError), ``IoError`` (an OSError), ``TopologyError``,
``SolverError`` and ``ModelLoadError``, all ``dragd3d.Error``, with the CLI's one-line messages.
"""
import os as _os
import re as _re

from . import _build_info


def _fixed_thread_count():
    """Whether the module's thread count is fixed at 2 or more (core/threads.h): then the CLI
    gives libgomp a bounded spin (DRAGD3D_OPENMP_BOUNDED_SPIN), unless the user chose a policy."""
    env = _os.environ
    if "OMP_WAIT_POLICY" in env or "GOMP_SPINCOUNT" in env:
        return False
    adaptive = env.get("DRAGD3D_ADAPTIVE_THREADS")
    try:
        threads = int(env.get("DRAGD3D_THREADS", "0"))
    except ValueError:
        return False  # the library reports the bad value
    return adaptive == "0" or (threads >= 2 and adaptive != "1")


def _libgomp_loaded():
    try:
        with open("/proc/self/maps") as maps:
            return any("libgomp" in line for line in maps)
    except OSError:
        return False


def _bounded_spin():
    """The CLI's OpenMP wait policy at a fixed thread count (core/threads.h): libgomp's threads
    spin a bounded GOMP_SPINCOUNT before they block; a spinning pool on a core that another
    process keeps busy stalls every parallel region (Edit.step on 20k faces ran 4.7x slower under
    load, BENCHMARKS.md "Python module: import order"). libgomp reads it once, when it is loaded: when something
    loaded it before dragd3d (numpy with Debian's OpenMP OpenBLAS, torch), it is too late, and
    the import warns with the fix (returns False)."""
    if not _fixed_thread_count():
        return True
    if _libgomp_loaded():
        return False
    _os.environ["GOMP_SPINCOUNT"] = _build_info.openmp_spin_count
    return True


_spin_applied = _bounded_spin()

# The extension links the LibTorch it was built against; torch must be that one (its Python
# types are what tensors cross as), and must be imported first.
import torch as _torch


def _torch_release(version):
    m = _re.match(r"(\d+)\.(\d+)\.(\d+)", version)
    return m.group(0) if m else version


if _torch_release(_torch.__version__) != _build_info.torch_version:
    raise ImportError(
        f"dragd3d was built against LibTorch {_build_info.torch_version}, but this torch is "
        f"{_torch.__version__} (LibTorch {_torch_release(_torch.__version__)}): install the matching "
        "python3-torch or rebuild dragd3d against this one")

import inspect as _inspect
import warnings as _warnings

from . import _dragd3d
from ._dragd3d import (Camera, DragD3DWarning, Error, InvalidInput, IoError, Mesh, ModelLoadError,
                       SolverError, TopologyError)

if not _spin_applied:
    _warnings.warn(
        "libgomp (OpenMP) was loaded before dragd3d, by numpy or torch, so at this fixed thread count "
        "(DRAGD3D_THREADS) its threads spin after each parallel region as libgomp does by default: while "
        "other processes keep a core busy, Edit.step runs several times slower. Fix: start Python with "
        f"GOMP_SPINCOUNT={_build_info.openmp_spin_count} in its environment (the CLI's policy; in a notebook, "
        "the kernel's environment), or import dragd3d before numpy and torch", DragD3DWarning, stacklevel=2)

__version__ = f"{_build_info.version} (commit {_build_info.commit})"
"""The version and git commit, as the first line of ``dragd3d --version`` prints them."""

__all__ = ["Camera", "DragD3DWarning", "Edit", "Error", "InvalidInput", "IoError", "Mesh",
           "ModelLoadError", "SolverError", "TopologyError", "arap", "canonical_view", "metrics",
           "operators", "read_mesh", "write_mesh", "__version__"]


def _signature(cls, template):
    """Gives a native class the signature of `template` (inspect.signature, help())."""
    sig = _inspect.signature(template)
    cls.__signature__ = sig.replace(parameters=list(sig.parameters.values()))


def _mesh_signature(V, F):
    """Mesh(V, F): positions V (n, 3) and triangles F (m, 3) only."""


def _camera_signature(elevation_deg=15.0, azimuth_deg=0.0, distance=3.0, fov_deg=60.0, resolution=512,
                      width=None, height=None):
    """Camera(...)"""


_signature(Mesh, _mesh_signature)
_signature(Camera, _camera_signature)


def read_mesh(path):
    """read_mesh(path) -> Mesh: reads .obj (+ .mtl), .ply, .off, .gltf or .glb.

    The Mesh unpacks as its arrays: ``V, F = read_mesh(path)`` (V (n, 3) float64, F (m, 3)
    int64); ``mesh.UV``, ``mesh.materials``, ... hold the rest of what the file carries. Raises
    IoError naming the file.
    """
    return _dragd3d._read_mesh(path)


def write_mesh(path, mesh, F=None, *, V=None):
    """write_mesh(path, mesh, V=None) or write_mesh(path, V, F): writes a mesh in the format that
    path's extension names (.obj, .ply, .off, .gltf, .glb).

    ``mesh`` is a Mesh (everything it carries is written; ``V`` (n, 3), when given, replaces its
    positions), or the positions V (n, 3) themselves with the triangles F (m, 3). Atomic (a
    temporary file renamed); never overwrites the mesh's own source file. Raises IoError,
    InvalidInput.
    """
    if not isinstance(mesh, Mesh):
        if F is None:
            raise InvalidInput("write_mesh: give a Mesh, or the positions V (n, 3) and the triangles F (m, 3)")
        if V is not None:
            raise InvalidInput("write_mesh: V= replaces a Mesh's positions; with arrays, pass write_mesh(path, V, F)")
        mesh = Mesh(mesh, F)
    elif F is not None:
        raise InvalidInput("write_mesh: F: a Mesh carries its own triangles")
    _dragd3d._write_mesh(path, mesh, V)


def canonical_view(name, resolution=512):
    """canonical_view(name, resolution=512) -> Camera: 'front', 'side', 'back' or 'top', the
    previews' views (the normalised frame: the mesh fitted into [-1, 1]^3)."""
    return _dragd3d.canonical_view(name, resolution)


def operators(V, F):
    """operators(V, F) -> (G, A, L): the mesh's differential operators as scipy.sparse CSR
    matrices (float64), as ``igl.grad`` and ``robust_laplacian`` give them.

    G (3m, n) is the per-face gradient ∇: row 3f + k is the k-th component of the constant
    gradient on face f of a piecewise-linear field on the vertices (face Jacobians are
    ``(G @ V).reshape(m, 3, 3).transpose(0, 2, 1)``); A (3m, 3m) is diagonal, each face's area
    three times; L = Gᵀ A G (n, n) is the cotangent Laplacian, symmetric positive
    semi-definite with a positive diagonal (rows sum to 0). V (n, 3) float, F (m, 3) integer.
    """
    import scipy.sparse
    return tuple(scipy.sparse.csr_matrix((data, indices, indptr), shape=shape)
                 for data, indices, indptr, shape in _dragd3d._operators(V, F))


def _as_numpy(x):
    import numpy as np
    return np.asarray(x.detach().cpu() if hasattr(x, "detach") else x)


def _indices(sel, name, size, what):
    """An index argument as int64 indices (k,): integer indices in [0, size) or a boolean mask of
    shape (size,), the same everywhere (handles, region, rigid, fixed); floats are refused. `what`
    names what the indices count ("vertices", "faces")."""
    import numpy as np
    one = {"vertices": "vertex", "faces": "face"}[what]
    a = _as_numpy(sel)
    if a.ndim != 1:
        raise InvalidInput(f"{name}: expected {one} indices (k,) or a boolean mask ({size},), "
                           f"got {a.dtype} array of shape {a.shape}")
    if a.dtype == bool:
        if a.shape[0] != size:
            raise InvalidInput(f"{name}: a boolean {one} mask must have shape ({size},), got ({a.shape[0]},)")
        return np.flatnonzero(a).astype(np.int64)
    if a.size and a.dtype.kind not in "iu":
        raise InvalidInput(f"{name}: expected integer {one} indices or a boolean mask ({size},), got a "
                           f"{a.dtype} array (indices are not rounded: convert with .astype(int) if you mean them)")
    a = a.astype(np.int64)
    bad = np.flatnonzero((a < 0) | (a >= size))
    if bad.size:
        raise InvalidInput(f"{name}[{bad[0]}] = {a[bad[0]]} is out of range (the mesh has {size} {what})")
    return a


def _faces_selection(sel, name, num_faces):
    """A region / rigid argument as the spec's JSON form: None, "all", a dict of the spec's
    forms, or face indices or a boolean face mask (m,)."""
    if sel is None or isinstance(sel, (str, dict)):
        return sel
    return {"faces": _indices(sel, name, num_faces, "faces").tolist()}


def _handles_spec(handles, targets, num_vertices):
    """handles as the spec's list of dicts, or vertex indices (k,) / a boolean vertex mask with
    targets (k, 3)."""
    if targets is None:
        if not isinstance(handles, (list, tuple)) or not all(isinstance(h, dict) for h in handles):
            raise InvalidInput("handles: expected a list of the spec's handle dicts "
                               "([{\"vertex\": 691, \"offset\": [0, -0.12, 0.12]}]), or vertex indices with targets=")
        return list(handles)
    idx = _indices(handles, "handles", num_vertices, "vertices")
    T = _as_numpy(targets)
    if T.ndim != 2 or T.shape != (idx.shape[0], 3) or T.dtype.kind not in "fiu":
        raise InvalidInput(f"targets: expected a float array of shape ({idx.shape[0]}, 3), got {T.dtype} array of shape {T.shape}")
    seen = {}
    for k, (i, t) in enumerate(zip(idx.tolist(), T.tolist())):
        if i in seen and T[seen[i]].tolist() != t:
            raise InvalidInput(f"handles[{k}] = {i} is also handles[{seen[i]}], with another target: "
                               "one target per vertex")
        seen.setdefault(i, k)
    return [{"vertex": int(i), "target": [float(x) for x in t]} for i, t in zip(idx, T)]


def _selection_spec(handles, targets, region, rigid, V, F):
    """The spec of an array-built Edit or arap: handles, region and rigid in the spec's forms."""
    spec = {"handles": _handles_spec(handles, targets, len(V))}
    for key, sel in (("region", region), ("rigid", rigid)):
        s = _faces_selection(sel, key, len(F))
        if s is not None:
            spec[key] = s
    return spec


class Edit(_dragd3d._Edit):
    """One DragD3D edit you can step: the job the CLI's ``dragd3d edit`` runs (job/edit_job.h).

    Build it from a specification -- ``Edit.from_spec(path_or_dict, **overrides)`` -- or from
    arrays -- ``Edit(V, F, handles=..., region=None, rigid=None, **settings)``, where settings are
    the spec's own fields (``prior="none"``, ``iterations=500``, ``weights={"user": 50}``, ...).
    Geometry-only edits need ``prior="none"``; the spec's default prior is DDS with Stable
    Diffusion 2.1-base from the local disk (``model=``, ``device="cuda"``).

    Attributes: ``vertices`` (n, 3) float64 in the input frame, ``handle_positions`` (k, 3),
    ``iteration``, ``iterations`` (the spec's total), ``resolved_spec`` (every default filled in,
    the iterations done and the targets set so far: it repeats the run), ``log`` (the log.jsonl
    lines so far), ``region_faces``, ``mesh``. Per face: ``rotations()``, ``stretches()``,
    ``jacobians()``.
    ``step``/``run`` release the GIL while they iterate; Ctrl-C raises KeyboardInterrupt after the
    current iteration and leaves the edit usable.
    """

    def __init__(self, V, F, *, handles, targets=None, region=None, rigid=None, **settings):
        """Edit(V, F, *, handles, targets=None, region=None, rigid=None, **settings)

        V (n, 3) float positions, F (m, 3) integer triangles. handles: the spec's handle dicts
        (``[{"vertex": 691, "offset": [0, -0.12, 0.12]}]``), or vertex indices (k,) with
        ``targets`` (k, 3) absolute positions (mesh units). region / rigid: the spec's forms
        (``"all"``, ``{"faces": [...]}``, ``{"sphere": {"center": [x, y, z], "radius": r}}``) or a
        face-index array or boolean face mask (m,); region=None is the spec's default ("all").
        The result equals ``Edit.from_spec`` of the same specification, bit for bit.
        """
        spec = _selection_spec(handles, targets, region, rigid, V, F)
        try:
            super().__init__(spec, settings, V, F)
        except ModelLoadError as e:
            if "prior" in settings:
                raise
            raise ModelLoadError(f"{e} (the prior is the spec's default, \"dds\", which needs Stable Diffusion "
                                 "weights; pass prior=\"none\" for a geometry-only edit)") from None

    @classmethod
    def from_spec(cls, spec, **overrides):
        """Edit.from_spec(spec, **overrides) -> Edit

        spec: an edit specification file (str or PathLike; its paths relative to its folder) or
        a dict of the same JSON (paths relative to the current folder). overrides: the spec's
        own field names, merged into it as ``dragd3d edit``'s flags are (RFC 7386: dicts merge,
        None removes), e.g. ``iterations=200, prior="none", seed=1``. Raises InvalidInput /
        IoError with the CLI's message naming the file and field.
        """
        self = cls.__new__(cls)
        _dragd3d._Edit.__init__(self, spec, overrides)
        return self

    def step(self, n=1):
        """step(n=1) -> dict: n iterations; the last one's log.jsonl line (loss terms: loss,
        user, reg, boundary, prior, max_handle_error, lr, ms, ...). Raises InvalidInput when the
        spec's ``iterations`` are all done."""
        return super().step(n)

    def run(self, iterations=None, callback=None):
        """run(iterations=None, callback=None) -> dict | None: the remaining iterations (at most
        ``iterations`` of them); ``callback(line)`` gets each log line, and returning False stops.
        Returns the last line (None when nothing ran)."""
        return super().run(iterations, callback)

    def set_targets(self, T):
        """set_targets(T): new targets (k, 3), input frame, one per handle in order (the live
        drag). The optimisation goes on from the current parameters."""
        super().set_targets(T)

    def save(self, folder, renders=True, report=True):
        """save(folder, renders=True, report=True): writes what ``dragd3d edit`` writes for the
        state reached -- the mesh (the input's format and name), log.jsonl (the lines so far and
        the final summary), spec.resolved.json, before/after pictures and report.html (no
        previews or frames: those are made during the CLI's loop). Files are written atomically.

        spec.resolved.json reproduces the saved mesh: ``dragd3d edit folder/spec.resolved.json``
        (or ``Edit.from_spec`` of it, then ``run()``) gives its vertices bit for bit at the same
        thread count. It names a copy of the input mesh in ``folder/input/``, its ``iterations``
        are those done and its ``target_schedule`` holds every ``set_targets`` (before which
        iteration, which targets). Saved before the first step, it keeps the spec's iterations.
        """
        super().save(folder, renders, report)

    def _matrices(self, which, as_torch):
        a = self._face_matrices(which)
        if as_torch:
            return _torch.from_numpy(a)
        return a

    def rotations(self, as_torch=False):
        """rotations(as_torch=False) -> (m, 3, 3) float64: each face's rotation R_f at the current
        parameters (the 6-D representation's matrix, DESIGN §1.2), for every face of the mesh in
        its order; the identity outside the region. A NumPy array, or a torch tensor with
        ``as_torch=True`` (a copy; no graph). Raises InvalidInput under ``parameterisation`` free."""
        return self._matrices("rotations", as_torch)

    def stretches(self, as_torch=False):
        """stretches(as_torch=False) -> (m, 3, 3) float64: each face's symmetric stretch S_f at the
        current parameters (the identity outside the region); as rotations()."""
        return self._matrices("stretches", as_torch)

    def jacobians(self, as_torch=False):
        """jacobians(as_torch=False) -> (m, 3, 3) float64: each face's Jacobian J_f = Vᵀ∇_fᵀ of the
        current vertices (``vertices``), ∇ the rest mesh's gradient operator (input frame, as
        ``dragd3d.operators``); row r is the gradient of coordinate r on the face, so at the rest
        pose J_f is the projection onto the face's plane. M_f = R_f S_f J_f^rest is what the Poisson
        solve matched, in the normalised frame."""
        return self._matrices("jacobians", as_torch)

    def __repr__(self):
        if not self._constructed():
            return "<dragd3d.Edit (construction failed)>"
        return f"<dragd3d.Edit iteration {self.iteration} of {self.iterations}>"


def arap(spec=None, F=None, *, V=None, handles=None, targets=None, region=None, rigid=None,
         method="sre_arap", arap_iterations=50, tolerance=1e-6, **overrides):
    """arap(spec, **overrides) or arap(V=V, F=F, handles=..., region=...) -> (n, 3) float64

    The ARAP baseline (CGAL's SR-ARAP, or ``method="arap"``) on the inputs an Edit takes: the same
    region (its boundary fixed), each handle a control vertex -- what ``dragd3d arap`` computes.
    ``arap_iterations`` and ``tolerance`` are ARAP's own (the spec's ``iterations`` belong to
    the DragD3D optimiser).
    """
    if V is not None:
        s = _selection_spec(handles, targets, region, rigid, V, F)
        return _dragd3d._arap(s, overrides, V, F, method, arap_iterations, tolerance)
    if spec is None:
        raise InvalidInput("arap: give a specification (path or dict), or V=, F= and handles=")
    return _dragd3d._arap(spec, overrides, None, None, method, arap_iterations, tolerance)


def metrics(rest, result, F, spec=None, self_intersections=True):
    """metrics(rest, result, F, spec=None, self_intersections=True) -> dict

    The quality metrics of ``result`` (n, 3) against ``rest`` (n, 3), triangles F (m, 3): the
    dict ``dragd3d metrics --json`` prints (docs/metrics.md) -- handle errors, flipped faces,
    distortion, rigid faces, self-intersections, volume, displacement outside the region. With
    ``spec`` (path or dict) its handles, region and rigidity mask are measured, resolved against
    rest as ``dragd3d edit`` resolves them; ``self_intersections=False`` skips the CGAL test.
    """
    return _dragd3d._metrics(rest, result, F, spec, self_intersections)

from . import torch  # noqa: E402  dragd3d.torch
