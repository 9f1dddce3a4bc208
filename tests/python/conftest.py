"""Shared fixtures of the Python module's tests (run by CTest, label python: tests/python/CMakeLists.txt
sets PYTHONPATH to the build tree's package, DRAGD3D_BINARY, DRAGD3D_DATA_DIR, DRAGD3D_SOURCE_DIR
and the tests' fixed DRAGD3D_THREADS)."""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("DRAGD3D_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
DATA_DIR = pathlib.Path(os.environ.get("DRAGD3D_DATA_DIR", SOURCE_DIR / "data"))
BINARY = os.environ.get("DRAGD3D_BINARY", str(SOURCE_DIR / "build" / "app" / "dragd3d"))
MESHES = DATA_DIR / "cgal" / "meshes"


def cli(*args, check=True):
    """Runs the dragd3d CLI; returns (exit code, stdout + stderr)."""
    r = subprocess.run([BINARY, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"dragd3d {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}")
    return r.returncode, r.stdout


def cli_error(*args):
    """The CLI's one-line error message for a failing command (without "dragd3d: error: ")."""
    code, out = cli(*args, check=False)
    assert code == 1, out
    assert out.startswith("dragd3d: error: ") and out.count("\n") == 1, out
    return out[len("dragd3d: error: "):].rstrip("\n")


def grid(nx=6, ny=5, size=1.0, z_wave=0.05):
    """A gently curved open grid: (nx*ny, 3) float64 vertices, 2(nx-1)(ny-1) triangles."""
    xs, ys = np.meshgrid(np.linspace(0, size, nx), np.linspace(0, size * 0.8, ny))
    V = np.stack([xs.ravel(), ys.ravel(), z_wave * np.sin(3 * xs.ravel()) * np.cos(2 * ys.ravel())], axis=1)
    F = []
    for y in range(ny - 1):
        for x in range(nx - 1):
            a = y * nx + x
            F += [[a, a + 1, a + nx + 1], [a, a + nx + 1, a + nx]]
    return V, np.asarray(F, dtype=np.int64)


def write_off(path, V, F):
    with open(path, "w") as f:
        f.write(f"OFF\n{len(V)} {len(F)} 0\n")
        for v in V:
            f.write(" ".join(repr(float(x)) for x in v) + "\n")
        for t in F:
            f.write("3 " + " ".join(str(int(i)) for i in t) + "\n")


def need(path):
    if not pathlib.Path(path).exists():
        pytest.skip(f"{path} is missing (scripts/setup.sh extracts the CGAL meshes)")
    return pathlib.Path(path)


@pytest.fixture
def elephant_spec():
    need(MESHES / "elephant.off")
    return SOURCE_DIR / "examples" / "elephant_trunk.json"


def read_json(path):
    with open(path) as f:
        return json.load(f)
