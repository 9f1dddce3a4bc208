"""200 edits built, stepped and dropped in one process grow its resident memory by < 50 MB."""
import gc

import numpy as np

import dragd3d
from conftest import grid


def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS in /proc/self/status")


def test_200_edits_do_not_leak():
    V, F = grid(30, 30)  # 1682 faces
    target = (V[435] + [0, 0, 0.1])[None, :]

    def one():
        e = dragd3d.Edit(V, F, handles=np.array([435]), targets=target, prior="none", iterations=5)
        e.step(2)
        return e.vertices

    for _ in range(10):  # warm-up: allocator pools, LibTorch's thread pool
        one()
    gc.collect()
    before = rss_mb()
    for _ in range(200):
        one()
    gc.collect()
    grown = rss_mb() - before
    print(f"RSS grew {grown:.1f} MB over 200 edits")
    assert grown < 50
