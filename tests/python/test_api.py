"""The Python habits a researcher brings (issue 39, row 10 and the missing pieces): `V, F =
read_mesh(p)`, write_mesh of arrays, real signatures, read-only copies, NumPy into the torch ops,
per-face rotations / stretches / Jacobians, the operators as scipy.sparse, render with a Mesh's
materials, and the stubs checked by mypy --strict on the docs' snippets."""
import inspect
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse
import torch

import dragd3d
import dragd3d.torch as dt
from conftest import SOURCE_DIR, grid


def test_read_mesh_unpacks_and_write_mesh_takes_arrays(tmp_path):
    V, F = grid()
    dragd3d.write_mesh(tmp_path / "a.off", V, F)
    V2, F2 = dragd3d.read_mesh(tmp_path / "a.off")
    assert np.array_equal(V2, V) and np.array_equal(F2, F)
    dragd3d.write_mesh(tmp_path / "b.obj", dragd3d.read_mesh(tmp_path / "a.off"), V=V + 1)
    assert np.array_equal(dragd3d.read_mesh(tmp_path / "b.obj").V, V + 1)
    with pytest.raises(dragd3d.InvalidInput, match="give a Mesh, or the positions V"):
        dragd3d.write_mesh(tmp_path / "c.off", V)


def test_mesh_arrays_are_read_only_copies():
    V, F = grid()
    mesh = dragd3d.Mesh(V, F)
    with pytest.raises(ValueError, match="read-only"):
        mesh.V[0] = 99
    mesh.V = V + 1  # a whole new array is the way
    assert np.array_equal(mesh.V, V + 1)


def public(module):
    return [getattr(module, n) for n in module.__all__ if not n.startswith("__")]


def test_every_public_callable_has_a_signature():
    for obj in public(dragd3d) + public(dragd3d.torch):
        if inspect.isclass(obj) and issubclass(obj, BaseException):
            continue
        if callable(obj):
            sig = inspect.signature(obj)  # raises ValueError for a bare native function
            assert ": handle" not in str(sig), (obj, sig)  # pybind11's untyped py::handle
    assert list(inspect.signature(dragd3d.read_mesh).parameters) == ["path"]
    assert list(inspect.signature(dragd3d.Mesh).parameters) == ["V", "F"]
    assert "elevation_deg" in inspect.signature(dragd3d.Camera).parameters
    assert list(inspect.signature(dragd3d.operators).parameters) == ["V", "F"]
    for name in ("rotations", "stretches", "jacobians"):
        assert "as_torch" in inspect.signature(getattr(dragd3d.Edit, name)).parameters


def test_numpy_into_the_torch_ops():
    V, F = grid()
    s = dt.PoissonSolver(V, F)
    J = s.jacobians(V)  # NumPy in
    assert isinstance(J, torch.Tensor) and J.dtype == torch.float64
    assert torch.allclose(s.solve(J.numpy()), torch.from_numpy(V), atol=1e-9)
    images = dt.render(V.astype(np.float32) - 0.5, F, [dragd3d.Camera(resolution=16)])
    assert images.shape == (1, 16, 16, 3)


def test_operators_are_scipy_csr_and_match_the_solver():
    V, F = grid()
    G, A, L = dragd3d.operators(V, F)
    for M in (G, A, L):
        assert isinstance(M, scipy.sparse.csr_matrix) and M.dtype == np.float64
    assert G.shape == (3 * len(F), len(V)) and A.shape == (3 * len(F),) * 2 and L.shape == (len(V),) * 2
    assert abs(L - G.T @ A @ G).max() < 1e-12
    assert np.allclose(L @ np.ones(len(V)), 0, atol=1e-12) and abs(L - L.T).max() < 1e-12
    J = (G @ V).reshape(len(F), 3, 3).transpose(0, 2, 1)
    assert np.allclose(J, dt.PoissonSolver(V, F).rest_jacobians().numpy(), atol=1e-12)
    assert np.allclose(A.diagonal()[::3].sum(), 0.8, atol=1e-2)  # the grid's area, about 1 × 0.8


def test_edit_per_face_matrices():
    V, F = grid()
    region = np.arange(20)
    e = dragd3d.Edit(V, F, handles=[8], targets=V[[8]] + [0, 0, 0.15], region=region, prior="none", iterations=30)
    eye = np.broadcast_to(np.eye(3), (len(F), 3, 3))
    assert np.array_equal(e.rotations(), eye) and np.array_equal(e.stretches(), eye)
    e.run()
    R, S, J = e.rotations(), e.stretches(), e.jacobians()
    assert R.shape == S.shape == J.shape == (len(F), 3, 3)
    outside = np.setdiff1d(np.arange(len(F)), region)
    assert np.array_equal(R[outside], eye[outside]) and np.array_equal(S[outside], eye[outside])
    assert not np.allclose(R[region], eye[region])  # the region rotated
    assert np.allclose(R @ R.transpose(0, 2, 1), eye, atol=1e-9) and np.allclose(np.linalg.det(R), 1)
    assert np.allclose(S, S.transpose(0, 2, 1))
    G, _, _ = dragd3d.operators(V, F)
    assert np.allclose(J, (G @ e.vertices).reshape(len(F), 3, 3).transpose(0, 2, 1), atol=1e-12)
    assert torch.equal(e.rotations(as_torch=True), torch.from_numpy(R))


def test_render_with_a_meshs_textures(tmp_path):
    # Two materials, each with its own texture (red, blue); the prior's renderer samples each.
    import struct
    import zlib

    def png(path, rgb):
        raw = b"".join(b"\x00" + bytes(rgb) * 2 for _ in range(2))
        chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 2, 8, 2, 0, 0, 0))
                         + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))

    png(tmp_path / "red.png", (255, 0, 0))
    png(tmp_path / "blue.png", (0, 0, 255))
    (tmp_path / "m.mtl").write_text("newmtl r\nKd 1 1 1\nmap_Kd red.png\nnewmtl b\nKd 1 1 1\nmap_Kd blue.png\n")
    (tmp_path / "m.obj").write_text(
        "mtllib m.mtl\nv -1 -1 0\nv 0 -1 0\nv 0 1 0\nv -1 1 0\nv 1 -1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
        "usemtl r\nf 1/1 2/2 3/3\nf 1/1 3/3 4/3\nusemtl b\nf 2/1 5/2 6/3\nf 2/1 6/3 3/3\n")
    mesh = dragd3d.read_mesh(tmp_path / "m.obj")
    V = torch.tensor(mesh.V * 0.8, dtype=torch.float32, requires_grad=True)
    img = dt.render(V, None, [dragd3d.Camera(elevation_deg=0, azimuth_deg=0, resolution=32)], mesh=mesh,
                    two_sided_lighting=True)[0]
    left, right = img[16, 11], img[16, 21]  # x < 0 is material r's half, seen from +z (image x mirrored)
    assert right[0] > 0.3 and right[1] < 0.05 and right[2] < 0.05, right  # red texture on r's faces
    assert left[2] > 0.3 and left[0] < 0.05 and left[1] < 0.05, left  # blue on b's
    img.sum().backward()
    assert V.grad.abs().sum() > 0


def test_stubs_pass_mypy_strict_on_the_docs_snippets(tmp_path):
    try:
        import mypy  # noqa: F401
    except ImportError:
        pytest.skip("needs python3-mypy (scripts/setup.sh installs it)")
    blocks = re.findall(r"```python\n(.*?)```", (SOURCE_DIR / "docs" / "python.md").read_text(), flags=re.S)
    (tmp_path / "snippets.py").write_text("\n".join(blocks))
    package = pathlib.Path(dragd3d.__file__).parent.parent
    # --allow-untyped-calls: torch 1.13's own Tensor.backward has no annotations (not ours to give).
    r = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--allow-untyped-calls", "--no-incremental",
                        "--cache-dir", str(tmp_path / "cache"),
                        "--follow-imports", "silent", "--ignore-missing-imports", str(tmp_path / "snippets.py")],
                       capture_output=True, text=True, env={**os.environ, "MYPYPATH": str(package)})
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_soft_modes_subgradient_at_ties_is_what_the_docs_say():
    # A symmetric grid at its rest pose: the bounding box of the re-centring has ties, so the
    # soft solve's gradient is a subgradient there (gradcheck fails) and exact away from them.
    V, F = grid(4, 4, z_wave=0.0)
    s = dt.PoissonSolver(V, F)
    J0 = s.rest_jacobians()
    rest = J0.clone().requires_grad_(True)
    assert not torch.autograd.gradcheck(s.solve, (rest,), raise_exception=False, eps=1e-6, atol=1e-5)
    away = (J0 + 0.05 * torch.randn(J0.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(1)))
    assert torch.autograd.gradcheck(s.solve, (away.requires_grad_(True),), eps=1e-6, atol=1e-5)
    hard = dt.PoissonSolver(V, F, boundary="hard", fixed=[0])
    assert torch.autograd.gradcheck(hard.solve, (rest,), eps=1e-6, atol=1e-5)
    assert "subgradient" in inspect.getdoc(dt.PoissonSolver.solve)
    docs = (SOURCE_DIR / "docs" / "python.md").read_text()
    assert "subgradient" in docs and "fixed=None" in docs
