"""The library's warnings reach Python's `warnings` (category dragd3d.DragD3DWarning: filterable,
-W error raises) and its other lines `logging` ("dragd3d"), never the process's stdout; messages
name the argument and the index, not an internal step (issue 39, rows 5-7)."""
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import dragd3d
import dragd3d.torch as dt
from conftest import grid


def two_grids():
    """Two separate grids; the handle is on the first."""
    V, F = grid()
    return np.vstack([V, V + [2, 0, 0]]), np.vstack([F, F + len(V)])


def test_a_library_warning_is_a_python_warning_not_stdout(capfd):
    V, F = two_grids()
    with pytest.warns(dragd3d.DragD3DWarning, match=r"region: 1 connected component\(s\) without a handle are left unchanged"):
        dragd3d.Edit(V, F, handles=[8], targets=V[[8]] + [0, 0, 0.1], prior="none", iterations=2)
    out, err = capfd.readouterr()
    assert "connected component" not in out + err
    assert issubclass(dragd3d.DragD3DWarning, UserWarning)


def test_warnings_filters_apply():
    V, F = two_grids()
    with warnings.catch_warnings():
        warnings.simplefilter("error", dragd3d.DragD3DWarning)
        with pytest.raises(dragd3d.DragD3DWarning):
            dragd3d.Edit(V, F, handles=[8], targets=V[[8]] + [0, 0, 0.1], prior="none", iterations=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # anything else would raise
        warnings.simplefilter("ignore", dragd3d.DragD3DWarning)
        dragd3d.Edit(V, F, handles=[8], targets=V[[8]] + [0, 0, 0.1], prior="none", iterations=2)


def test_read_mesh_warning(tmp_path, capfd):
    (tmp_path / "m.obj").write_text("mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n")
    with pytest.warns(dragd3d.DragD3DWarning, match="material library not found"):
        dragd3d.read_mesh(tmp_path / "m.obj")
    assert capfd.readouterr().out == ""


def test_adaptive_threads_lines_go_to_logging(tmp_path):
    # Another process keeps a core busy; with adaptive threads (DRAGD3D_THREADS unset) the module
    # says it uses fewer threads, through logging.
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("adaptive threads need 2 or more cores")
    script = (
        "import logging, sys, time\n"
        "logging.basicConfig(level=logging.DEBUG, stream=sys.stderr, format='LOG %(name)s %(levelname)s %(message)s')\n"
        "import dragd3d\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "from conftest import grid\n"
        "V, F = grid(30, 30)\n"
        "e = dragd3d.Edit(V, F, handles=[400], targets=V[[400]] + [0, 0, 0.1], prior='none', iterations=100000)\n"
        "t = time.time()\n"
        "while time.time() - t < 4:\n"
        "    e.step()\n")
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        env = {k: v for k, v in os.environ.items() if k not in ("DRAGD3D_THREADS", "DRAGD3D_ADAPTIVE_THREADS")}
        r = subprocess.run([sys.executable, "-c", script, os.path.dirname(__file__)], capture_output=True, text=True,
                           env=env, timeout=120)
    finally:
        busy.kill()
        busy.wait()
    assert r.returncode == 0, r.stderr
    assert "LOG dragd3d INFO other processes keep" in r.stderr, r.stderr[-2000:]
    assert "other processes keep" not in r.stdout


@pytest.mark.parametrize("bad, message", [
    (lambda V, F: (np.where(np.arange(len(V))[:, None] == 7, np.nan, V), F), r"V\[7, 0\] = nan is not finite"),
    (lambda V, F: (np.where(np.arange(len(V))[:, None] == 3, np.inf, V), F), r"V\[3, 0\] = inf is not finite"),
    (lambda V, F: (V, np.where(F == F.max(), len(V), F)), r"F\[\d+, \d\] = 30 is out of range \(V has 30 vertices\)"),
])
def test_bad_arrays_name_the_array_and_index(bad, message):
    V, F = bad(*grid())
    for make in (lambda: dragd3d.Edit(V, F, handles=[8], targets=[[0, 0, 0]], prior="none"),
                 lambda: dt.PoissonSolver(V, F), lambda: dragd3d.Mesh(V, F), lambda: dragd3d.operators(V, F)):
        with pytest.raises(dragd3d.InvalidInput, match=message):
            make()


def test_poisson_solver_singular_meshes_say_what_to_do():
    V, F = grid()
    with pytest.raises(dragd3d.Error, match=r"V\[30\] is in no face of F .*np.unique\(F\)") as e:
        dt.PoissonSolver(np.vstack([V, [[5, 5, 5]]]), F)
    assert "--keep-components" not in str(e.value)
    V2, F2 = two_grids()
    with pytest.raises(dragd3d.Error, match=r"F has 2 connected components .*one PoissonSolver per component") as e:
        dt.PoissonSolver(V2, F2)
    assert "--keep-components" not in str(e.value)
    with pytest.raises(dragd3d.Error, match=r"the one with vertex 30\) has no fixed vertex"):
        dt.PoissonSolver(V2, F2, boundary="hard", fixed=[0])
    dt.PoissonSolver(V2, F2, boundary="hard", fixed=[0, 30])  # each component fixed: fine


def test_duplicate_handles_with_different_targets_are_refused_or_warned_about():
    V, F = grid()
    with pytest.raises(dragd3d.InvalidInput, match=r"handles\[1\] = 8 is also handles\[0\], with another target"):
        dragd3d.Edit(V, F, handles=[8, 8], targets=[V[8] + 0.1, V[8] - 0.1], prior="none")
    # The spec's forms are the CLI's, which accepts them: a warning.
    with pytest.warns(dragd3d.DragD3DWarning, match=r"handles 0 and 1 are the same surface point with different targets"):
        dragd3d.Edit(V, F, handles=[{"vertex": 8, "offset": [0, 0, 0.1]}, {"vertex": 8, "offset": [0, 0, -0.1]}],
                     prior="none")


def test_the_default_prior_says_how_to_go_geometry_only(monkeypatch):
    V, F = grid()
    monkeypatch.setenv("HF_HOME", "/nonexistent")
    with pytest.raises(dragd3d.ModelLoadError, match=r"pass prior=\"none\" for a geometry-only edit"):
        dragd3d.Edit(V, F, handles=[8], targets=V[[8]] + 0.1, model="/nonexistent/sd")


def test_what_an_edit_accepts_but_warns_about():
    V, F = grid()
    far = np.vstack([V, [[50.0, 0, 0]]])
    with pytest.warns(dragd3d.DragD3DWarning, match=r"mesh: 1 vertices are in no face \(V\[30\] first\)"):
        dragd3d.Edit(far, F, handles=[8], targets=V[[8]] + 0.1, prior="none")
    with pytest.warns(dragd3d.DragD3DWarning, match=r"handle 0 lies on the region's boundary, which stays where it is"):
        dragd3d.Edit(V, F, handles=[10], targets=V[[10]] + 0.1, region=np.arange(6, 14), boundary="hard", prior="none")
    fin = np.vstack([V, [[0.1, 0.1, 0.5]]])
    with pytest.warns(dragd3d.DragD3DWarning, match=r"edges have three or more faces"):
        dragd3d.Edit(fin, np.vstack([F, [[F[0, 0], F[0, 2], 30]]]), handles=[8], targets=V[[8]] + 0.1, prior="none")
