#!/usr/bin/env python3
"""The Python module's costs (BENCHMARKS.md "Python module"):

1. Edit.step() called from Python against `dragd3d edit`'s own loop, geometry-only, on a 20k-face
   mesh, same machine, interleaved. The CLI's iterations per second come from two runs that
   differ only in --iterations (N0, N1): (N1 - N0) / (t1 - t0) cancels the set-up and the outputs.
   Python's are a timed loop of single step() calls on an Edit built from the same spec.
2. PoissonSolver.solve forward + backward (torch autograd) against two raw CHOLMOD solves with
   the same factor (the floor: forward and adjoint are one solve each).

    PYTHONPATH=build/python DRAGD3D_THREADS=2 python3 bench/python_bench.py [--binary build/app/dragd3d] [--reps 5]

3. --steps-only: only the median milliseconds of one Edit.step on the 20k-face mesh (medians of
   --reps runs of 200 steps), for comparing import orders and wait policies; numpy imported
   before dragd3d (libgomp loaded first) is

    PYTHONPATH=build/python DRAGD3D_THREADS=2 python3 -c "import numpy, runpy, sys; \
        sys.argv = ['python_bench.py', '--steps-only']; runpy.run_path('bench/python_bench.py', run_name='__main__')"
"""
import warnings

with warnings.catch_warnings(record=True) as _import_warnings:  # reported below (the wait policy's)
    warnings.simplefilter("always")
    import dragd3d  # first: before numpy loads libgomp, so the CLI's wait policy applies (docs/python.md)
    import dragd3d.torch

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch


def grid(n):
    """An n×n vertex grid, gently curved: 2(n-1)² triangles (n = 101: 20000)."""
    xs, ys = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.stack([xs.ravel(), ys.ravel(), 0.1 * np.sin(3 * xs.ravel()) * np.cos(2 * ys.ravel())], axis=1)
    F = []
    for y in range(n - 1):
        for x in range(n - 1):
            a = y * n + x
            F += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return V, np.asarray(F, dtype=np.int64)


def cli_seconds(binary, spec, iterations, out):
    t = time.perf_counter()
    subprocess.run([binary, "edit", spec, "--iterations", str(iterations), "--out", out, "--quiet", "--no-renders",
                    "--no-report", "--preview-every", "0"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def python_its(spec, iterations):
    """Iterations per second of a loop of step() calls, and the share of its wall time that the
    library's Edit::step took (its own "ms"; the rest is what the binding adds)."""
    e = dragd3d.Edit.from_spec(spec, iterations=iterations + 1)
    e.step()  # the first iteration allocates; the CLI's difference cancels it too
    t = time.perf_counter()
    step_ms = 0.0
    for _ in range(iterations):
        step_ms += e.step()["ms"]
    wall = time.perf_counter() - t
    return iterations / wall, step_ms / 1e3 / wall


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default=str(pathlib.Path(__file__).resolve().parents[1] / "build" / "app" / "dragd3d"))
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--n0", type=int, default=20)
    ap.add_argument("--n1", type=int, default=220)
    ap.add_argument("--steps-only", action="store_true", help="only time Edit.step (see the file comment)")
    args = ap.parse_args()
    for w in _import_warnings:
        print(f"import warning: {w.message}")

    work = pathlib.Path(tempfile.mkdtemp(prefix="dragd3d-pybench-"))
    V, F = grid(101)
    dragd3d.write_mesh(work / "grid.off", dragd3d.Mesh(V, F))
    centre = 50 * 101 + 50
    spec = {"mesh": "grid.off", "prior": "none", "preview_every": 0,
            "handles": [{"vertex": centre, "offset": [0, 0, 0.2]}],
            "region": {"sphere": {"center": V[centre].tolist(), "radius": 0.45}}}
    (work / "spec.json").write_text(json.dumps(spec))
    spec_path = str(work / "spec.json")
    e = dragd3d.Edit.from_spec(spec_path, iterations=1)
    print(f"mesh: {len(F)} faces, region {len(e.region_faces)} faces; threads {dragd3d._dragd3d._threads()}; "
          f"DRAGD3D_THREADS={os.environ.get('DRAGD3D_THREADS', '(unset)')}, "
          f"GOMP_SPINCOUNT={os.environ.get('GOMP_SPINCOUNT', '(unset)')}")
    del e
    if args.steps_only:
        medians = []
        for rep in range(args.reps):
            e = dragd3d.Edit.from_spec(spec_path, iterations=args.n1 - args.n0 + 1)
            e.step()
            times = []
            for _ in range(args.n1 - args.n0):
                t = time.perf_counter()
                e.step()
                times.append(time.perf_counter() - t)
            medians.append(statistics.median(times) * 1e3)
            print(f"rep {rep}: Edit.step median {medians[-1]:.2f} ms (load average {os.getloadavg()[0]:.1f})")
        print(f"Edit.step: median of the runs' medians {statistics.median(medians):.2f} ms")
        return 0

    ratios, cli_rates, py_rates, shares = [], [], [], []
    for rep in range(args.reps):
        t0 = cli_seconds(args.binary, spec_path, args.n0, str(work / "out0"))
        t1 = cli_seconds(args.binary, spec_path, args.n1, str(work / "out1"))
        cli_rate = (args.n1 - args.n0) / (t1 - t0)
        py_rate, share = python_its(spec_path, args.n1 - args.n0)
        ratios.append(py_rate / cli_rate)
        cli_rates.append(cli_rate)
        py_rates.append(py_rate)
        shares.append(share)
        print(f"rep {rep}: CLI {cli_rate:.1f} it/s, Python Edit.step {py_rate:.1f} it/s, ratio {py_rate / cli_rate:.3f}; "
              f"Edit::step's share of the Python loop {share:.4f}")
    print(f"Edit::step's share of the Python loop's wall time: median {statistics.median(shares):.4f}")
    print(f"Edit.step / CLI loop: median of the ratios {statistics.median(ratios):.3f}, ratio of the medians "
          f"{statistics.median(py_rates) / statistics.median(cli_rates):.3f} (CLI median {statistics.median(cli_rates):.1f} "
          f"it/s, Python median {statistics.median(py_rates):.1f} it/s)")

    # PoissonSolver.solve forward + backward against two raw solves.
    s = dragd3d.torch.PoissonSolver(V, F)
    J = (s.rest_jacobians() * 1.05).requires_grad_(True)
    G = torch.randn(len(V), 3, dtype=torch.float64)
    b = torch.randn(len(V), 3, dtype=torch.float64)

    def fwd_bwd():
        J.grad = None
        s.solve(J).backward(G)

    def two_raw():
        s.solve_raw(b)
        s.solve_raw(b)

    for f in (fwd_bwd, two_raw):
        f()
    a_times, r_times = [], []
    for _ in range(30):  # interleaved
        t = time.perf_counter()
        fwd_bwd()
        a_times.append(time.perf_counter() - t)
        t = time.perf_counter()
        two_raw()
        r_times.append(time.perf_counter() - t)
    a, r = statistics.median(a_times) * 1e3, statistics.median(r_times) * 1e3
    print(f"PoissonSolver.solve fwd+bwd {a:.2f} ms, two raw CHOLMOD solves {r:.2f} ms: ratio {a / r:.2f} "
          f"({len(V)} vertices, {len(F)} faces)")


if __name__ == "__main__":
    sys.exit(main())
