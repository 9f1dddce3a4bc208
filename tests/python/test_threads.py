"""Importing dragd3d leaves torch's and OpenMP's process-wide state as the user has it: the module's
own calls run at its thread count (DRAGD3D_THREADS, or the cores adapted to the load) and restore
the caller's; dragd3d.torch and the user's torch code run at torch's count. At a fixed thread count
the CLI's OpenMP wait policy is applied when dragd3d is imported first, and the import warns with
the fix when libgomp was loaded before it (issue 39, rows 1 and 2)."""
import os
import subprocess
import sys
import textwrap

import dragd3d

SCRIPT = textwrap.dedent("""
    import json, sys
    import torch
    user = int(sys.argv[1])
    if user:
        torch.set_num_threads(user)
    before = torch.get_num_threads()
    import numpy as np
    import dragd3d, dragd3d.torch
    after_import = torch.get_num_threads()
    xs, ys = np.meshgrid(np.linspace(0, 1, 8), np.linspace(0, 1, 8))
    V = np.stack([xs.ravel(), ys.ravel(), 0.05 * np.sin(3 * xs.ravel())], axis=1)
    F = np.array([[y * 8 + x, y * 8 + x + 1, y * 8 + x + 9] for y in range(7) for x in range(7)]
                 + [[y * 8 + x, y * 8 + x + 9, y * 8 + x + 8] for y in range(7) for x in range(7)])
    seen = []
    e = dragd3d.Edit(V, F, handles=[27], targets=V[[27]] + [0, 0, 0.1], prior="none", iterations=4)
    after_edit = torch.get_num_threads()
    e.run(callback=lambda line: seen.append(torch.get_num_threads()))
    s = dragd3d.torch.PoissonSolver(V, F)
    s.solve(s.rest_jacobians())
    print(json.dumps({"before": before, "after_import": after_import, "after_edit": after_edit,
                      "in_callback": seen, "after_run": torch.get_num_threads(),
                      "step_threads": e.log[-1]["threads"], "module": dragd3d._dragd3d._threads()}))
""")


def run(user_threads, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("DRAGD3D_THREADS", "OMP_NUM_THREADS")}
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(user_threads)], capture_output=True, text=True,
                       env={**base, **env})
    assert r.returncode == 0, r.stderr
    import json
    return json.loads(r.stdout.strip().split("\n")[-1])


def test_torchs_thread_count_is_the_users_before_and_after_every_call():
    # OMP_NUM_THREADS=1: torch runs on one thread; dragd3d's own calls on DRAGD3D_THREADS=2.
    r = run(0, OMP_NUM_THREADS="1", DRAGD3D_THREADS="2", GOMP_SPINCOUNT="1000")
    assert r["before"] == 1, r
    assert r["after_import"] == r["after_edit"] == r["after_run"] == 1, r
    assert r["in_callback"] == [1] * 4, r  # the callback is the user's code
    assert r["step_threads"] == 2 and r["module"] == 2, r


def test_the_users_set_num_threads_is_kept():
    r = run(1, DRAGD3D_THREADS="2", GOMP_SPINCOUNT="1000")
    assert r["before"] == r["after_import"] == r["after_run"] == 1, r
    assert r["step_threads"] == 2, r
    r = run(2, DRAGD3D_THREADS="1")
    assert r["before"] == r["after_import"] == r["after_run"] == 2, r
    assert r["step_threads"] == 1, r


def warnings_of_import(imports, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY", "DRAGD3D_THREADS",
                                                             "DRAGD3D_ADAPTIVE_THREADS")}
    r = subprocess.run([sys.executable, "-W", "always", "-c", imports], capture_output=True, text=True,
                       env={**base, **env})
    assert r.returncode == 0, r.stderr
    return r.stderr


def test_libgomp_loaded_first_warns_with_the_fix():
    fix = f"GOMP_SPINCOUNT={dragd3d._dragd3d._openmp_spin_count}"
    err = warnings_of_import("import torch, dragd3d", DRAGD3D_THREADS="2")
    assert "DragD3DWarning" in err and fix in err and "import dragd3d before numpy and torch" in err, err
    # dragd3d first applies the policy; adaptive threads and a user's own policy need nothing.
    assert "DragD3DWarning" not in warnings_of_import("import dragd3d, torch", DRAGD3D_THREADS="2")
    assert "DragD3DWarning" not in warnings_of_import("import torch, dragd3d")
    assert "DragD3DWarning" not in warnings_of_import("import torch, dragd3d", DRAGD3D_THREADS="2", GOMP_SPINCOUNT="1000")
