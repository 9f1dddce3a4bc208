#!/usr/bin/env python3
"""torch code timed before and after `import dragd3d` (BENCHMARKS.md "Python module: import order"):
the import must leave torch's thread count, and so the speed of the user's own torch code, as it was.

    OMP_NUM_THREADS=1 DRAGD3D_THREADS=2 PYTHONPATH=build/python python3 bench/python_import_threads.py
"""
import time, statistics, torch
def t(f, n=2000):
    ts = []
    for _ in range(n):
        a = time.perf_counter(); f(); ts.append(time.perf_counter() - a)
    return statistics.median(ts) * 1e3
x = torch.randn(100000); V = torch.randn(20000, 3, dtype=torch.float64); idx = torch.randint(0, 20000, (60000,))
b1, b2, n0 = t(lambda: x.sum()), t(lambda: V[idx]), torch.get_num_threads()
import dragd3d  # noqa: F401  (the import is what is measured)
a1, a2, n1 = t(lambda: x.sum()), t(lambda: V[idx]), torch.get_num_threads()
print(f"threads {n0} -> {n1}; x.sum() {b1:.3f} -> {a1:.3f} ms; V[idx] {b2:.3f} -> {a2:.3f} ms")
