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


def _bounded_spin():
    """The CLI's OpenMP wait policy (core/threads.h, DRAGD3D_OPENMP_BOUNDED_SPIN): at a fixed
    thread count (DRAGD3D_ADAPTIVE_THREADS=0, or DRAGD3D_THREADS >= 2 without
    DRAGD3D_ADAPTIVE_THREADS=1), unless the user set OMP_WAIT_POLICY or GOMP_SPINCOUNT, libgomp's
    threads spin a bounded GOMP_SPINCOUNT before they block; a spinning pool on a core that
    another process keeps busy stalls every parallel region (the 20k-face edit ran 7x slower).
    libgomp reads it once, when it is loaded, so this works only when dragd3d is imported before
    anything that loads libgomp (numpy with Debian's OpenMP OpenBLAS, torch): docs/python.md."""
    env = _os.environ
    if "OMP_WAIT_POLICY" in env or "GOMP_SPINCOUNT" in env:
        return
    adaptive = env.get("DRAGD3D_ADAPTIVE_THREADS")
    try:
        threads = int(env.get("DRAGD3D_THREADS", "0"))
    except ValueError:
        return  # the library reports the bad value
    if not (adaptive == "0" or (threads >= 2 and adaptive != "1")):
        return
    try:
        with open("/proc/self/maps") as maps:
            if any("libgomp" in line for line in maps):
                return  # too late: loaded with its own policy
    except OSError:
        return
    env["GOMP_SPINCOUNT"] = _build_info.openmp_spin_count


_bounded_spin()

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

from . import _dragd3d
from ._dragd3d import (Camera, Error, InvalidInput, IoError, Mesh, ModelLoadError, SolverError,
                       TopologyError, canonical_view, read_mesh, write_mesh)

__version__ = f"{_build_info.version} (commit {_build_info.commit})"
"""The version and git commit, as the first line of ``dragd3d --version`` prints them."""

__all__ = ["Camera", "Edit", "Error", "InvalidInput", "IoError", "Mesh", "ModelLoadError",
           "SolverError", "TopologyError", "arap", "canonical_view", "metrics", "read_mesh",
           "write_mesh", "__version__"]


def _is_array(x):
    return hasattr(x, "__array__") or hasattr(x, "detach") or (
        isinstance(x, (list, tuple)) and len(x) > 0 and not isinstance(x[0], dict))


def _faces_selection(sel, name, num_faces):
    """A region / rigid argument as the spec's JSON form: None, "all", a dict of the spec's
    forms, or a face-index array or boolean face mask (m,)."""
    if sel is None or isinstance(sel, (str, dict)):
        return sel
    import numpy as np
    a = np.asarray(sel.detach().cpu() if hasattr(sel, "detach") else sel)
    if a.ndim != 1:
        raise InvalidInput(f"{name}: expected a face-index array (k,) or a boolean face mask "
                           f"({num_faces},), got {a.dtype} array of shape {a.shape}")
    if a.dtype == bool:
        if a.shape[0] != num_faces:
            raise InvalidInput(f"{name}: a boolean face mask must have shape ({num_faces},), got {a.shape}")
        return {"faces": np.flatnonzero(a).tolist()}
    if a.size and a.dtype.kind not in "iu":
        raise InvalidInput(f"{name}: expected integer face indices or a boolean mask, got {a.dtype} array")
    return {"faces": a.astype(np.int64).tolist()}


def _handles_spec(handles, targets):
    """handles as the spec's list of dicts, or vertex indices (k,) with targets (k, 3)."""
    if targets is None:
        if not isinstance(handles, (list, tuple)) or not all(isinstance(h, dict) for h in handles):
            raise InvalidInput("handles: expected a list of the spec's handle dicts "
                               "([{\"vertex\": 691, \"offset\": [0, -0.12, 0.12]}]), or vertex indices with targets=")
        return list(handles)
    import numpy as np
    idx = np.asarray(handles.detach().cpu() if hasattr(handles, "detach") else handles)
    T = np.asarray(targets.detach().cpu() if hasattr(targets, "detach") else targets)
    if idx.ndim != 1 or (idx.size and idx.dtype.kind not in "iu"):
        raise InvalidInput(f"handles: expected integer vertex indices of shape (k,), got {idx.dtype} array of shape {idx.shape}")
    if T.ndim != 2 or T.shape != (idx.shape[0], 3) or T.dtype.kind not in "fiu":
        raise InvalidInput(f"targets: expected a float array of shape ({idx.shape[0]}, 3), got {T.dtype} array of shape {T.shape}")
    return [{"vertex": int(i), "target": [float(x) for x in t]} for i, t in zip(idx, T)]


class Edit(_dragd3d._Edit):
    """One DragD3D edit you can step: the job the CLI's ``dragd3d edit`` runs (job/edit_job.h).

    Build it from a specification -- ``Edit.from_spec(path_or_dict, **overrides)`` -- or from
    arrays -- ``Edit(V, F, handles=..., region=None, rigid=None, **settings)``, where settings are
    the spec's own fields (``prior="none"``, ``iterations=500``, ``weights={"user": 50}``, ...).
    Geometry-only edits need ``prior="none"``; the spec's default prior is DDS with Stable
    Diffusion 2.1-base from the local disk (``model=``, ``device="cuda"``).

    Attributes: ``vertices`` (n, 3) float64 in the input frame, ``handle_positions`` (k, 3),
    ``iteration``, ``iterations`` (the spec's total), ``resolved_spec`` (every default filled in;
    it repeats the run), ``log`` (the log.jsonl lines so far), ``region_faces``, ``mesh``.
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
        num_faces = len(F)
        spec = {"handles": _handles_spec(handles, targets)}
        r = _faces_selection(region, "region", num_faces)
        if r is not None:
            spec["region"] = r
        g = _faces_selection(rigid, "rigid", num_faces)
        if g is not None:
            spec["rigid"] = g
        super().__init__(spec, settings, V, F)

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
        previews or frames: those are made during the CLI's loop). Files are written atomically."""
        super().save(folder, renders, report)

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
        num_faces = len(F)
        s = {"handles": _handles_spec(handles, targets)}
        r = _faces_selection(region, "region", num_faces)
        if r is not None:
            s["region"] = r
        g = _faces_selection(rigid, "rigid", num_faces)
        if g is not None:
            s["rigid"] = g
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
