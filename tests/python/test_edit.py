"""dragd3d.Edit: the CLI's results bit for bit, arrays == spec, live targets, Ctrl-C, the GIL, save()."""
import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import dragd3d
from conftest import MESHES, SOURCE_DIR, cli, grid, need, read_json

ITERATIONS = 25


@pytest.mark.parametrize("example", ["elephant_trunk", "armadillo_arm", "femur_stretch"])
def test_from_spec_equals_cli_bit_for_bit(example, tmp_path):
    spec = SOURCE_DIR / "examples" / f"{example}.json"
    need((spec.parent / read_json(spec)["mesh"]).resolve())
    out = tmp_path / "cli"
    cli("edit", spec, "--iterations", ITERATIONS, "--out", out, "--quiet")
    e = dragd3d.Edit.from_spec(spec, iterations=ITERATIONS)
    e.run()
    assert e.iteration == ITERATIONS
    mesh_name = pathlib.Path(read_json(spec)["mesh"]).name
    cli_V = dragd3d.read_mesh(out / mesh_name).V
    rest = dragd3d.read_mesh((spec.parent / read_json(spec)["mesh"]).resolve()).V
    assert not np.array_equal(cli_V, rest)  # the edit moved something
    assert np.array_equal(e.vertices, cli_V)
    # Same log numbers as the CLI's log.jsonl (timings aside).
    cli_log = [json.loads(l) for l in open(out / "log.jsonl")]
    for a, b in zip(e.log, cli_log):
        for k in ("iteration", "loss", "user", "reg", "boundary", "max_handle_error", "lr"):
            assert a[k] == b[k], (k, a, b)
    final = e.summary()
    for k in ("loss", "user", "reg", "boundary", "max_handle_error", "iterations_done", "flipped_faces", "roi_faces"):
        assert final[k] == cli_log[-1][k], k


def test_spec_dict_and_overrides_equal_the_file(elephant_spec):
    spec = read_json(elephant_spec)
    spec["mesh"] = str((elephant_spec.parent / spec["mesh"]).resolve())
    a = dragd3d.Edit.from_spec(spec, iterations=10)
    b = dragd3d.Edit.from_spec(elephant_spec, iterations=10)
    a.run()
    b.step(4)
    b.step(6)
    assert np.array_equal(a.vertices, b.vertices)
    assert a.resolved_spec["iterations"] == 10
    assert b.resolved_spec["handles"][0]["resolved_from"] is not None


def test_arrays_equal_spec(elephant_spec):
    mesh = dragd3d.read_mesh(MESHES / "elephant.off")
    spec = read_json(elephant_spec)
    by_spec = dragd3d.Edit.from_spec(elephant_spec, iterations=15)
    by_arrays = dragd3d.Edit(mesh.V, mesh.F, handles=spec["handles"], region=spec["region"], prior="none",
                             iterations=15)
    by_spec.run()
    by_arrays.run()
    assert np.array_equal(by_spec.vertices, by_arrays.vertices)
    # Arrays forms: vertex indices + targets, region as a face-index array and as a boolean mask.
    target = mesh.V[691] + np.array([0.0, -0.12, 0.12])
    faces = by_spec.region_faces
    mask = np.zeros(len(mesh.F), dtype=bool)
    mask[faces] = True
    for region in (faces, mask):
        e = dragd3d.Edit(mesh.V, mesh.F, handles=np.array([691]), targets=target[None, :], region=region,
                         prior="none", iterations=15)
        e.run()
        assert np.array_equal(e.vertices, by_spec.vertices)


def test_set_targets_follows_a_moved_handle():
    V, F = grid(8, 8)
    h = 27  # an interior vertex
    e = dragd3d.Edit(V, F, handles=np.array([h]), targets=(V[h] + [0, 0, 0.1])[None, :], prior="none",
                     iterations=400)
    e.step(150)
    first = e.handle_positions[0].copy()
    assert np.linalg.norm(first - (V[h] + [0, 0, 0.1])) < 0.03
    moved = V[h] + [0.05, 0, -0.1]
    e.set_targets(moved[None, :])
    e.step(200)
    assert e.iteration == 350
    now = e.handle_positions[0]
    assert np.linalg.norm(now - moved) < 0.03 < np.linalg.norm(first - moved)
    with pytest.raises(dragd3d.InvalidInput, match="T"):
        e.set_targets(np.zeros((2, 2)))


def test_run_callback_stops_and_iterations_bound():
    V, F = grid()
    e = dragd3d.Edit(V, F, handles=[{"vertex": 14, "offset": [0, 0, 0.1]}], prior="none", iterations=30)
    seen = []
    last = e.run(callback=lambda line: seen.append(line["iteration"]) or len(seen) < 5)
    assert seen == [0, 1, 2, 3, 4] and last["iteration"] == 4 and e.iteration == 5
    e.run(iterations=3)
    assert e.iteration == 8
    e.run()
    assert e.iteration == 30
    assert e.run() is None
    with pytest.raises(dragd3d.InvalidInput, match="all its 30 iterations"):
        e.step()


CHILD = textwrap.dedent("""
    import sys, dragd3d, numpy as np
    sys.path.insert(0, {tests!r})
    from conftest import grid
    V, F = grid(40, 40)
    e = dragd3d.Edit(V, F, handles=np.array([820]), targets=(V[820] + [0, 0, 0.2])[None, :], prior="none",
                     iterations=100000)
    e.step()
    print("ready", flush=True)
    try:
        e.run()
    except KeyboardInterrupt:
        stopped = e.iteration
        print("interrupted", stopped, flush=True)
        e.step(3)
        assert e.iteration == stopped + 3
        print("continued", e.iteration, np.isfinite(e.vertices).all(), flush=True)
""")


def test_sigint_stops_after_one_iteration_and_the_edit_continues():
    p = subprocess.Popen([sys.executable, "-c", CHILD.format(tests=str(pathlib.Path(__file__).parent))],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=120)
    elapsed = time.monotonic() - sent
    lines = out.split("\n")
    assert lines[0].startswith("interrupted"), out
    stopped = int(lines[0].split()[1])
    assert stopped > 1
    assert lines[1] == f"continued {stopped + 3} True", out
    assert p.returncode == 0, out
    assert elapsed < 20  # one iteration of a 3k-face edit, not the 100000


SELF_SIGNAL = textwrap.dedent("""
    import os, signal, sys, threading, dragd3d, numpy as np
    sys.path.insert(0, {tests!r})
    from conftest import grid
    V, F = grid(40, 40)
    e = dragd3d.Edit(V, F, handles=np.array([820]), targets=(V[820] + [0, 0, 0.2])[None, :], prior="none",
                     iterations=100000)
    sent = []
    def interrupt():
        while e.iteration < 20:  # reads wait for the current iteration: between two iterations
            pass
        sent.append(e.iteration)
        os.kill(os.getpid(), signal.SIGINT)
    threading.Thread(target=interrupt).start()
    try:
        e.run()
    except KeyboardInterrupt:
        print(sent[0], e.iteration, flush=True)
""")


def test_sigint_ends_the_run_after_the_current_iteration():
    r = subprocess.run([sys.executable, "-c", SELF_SIGNAL.format(tests=str(pathlib.Path(__file__).parent))],
                       capture_output=True, text=True, timeout=120)
    sent, stopped = map(int, r.stdout.split())
    # The signal came after `sent` iterations: the run ends there (it landed between two) or after
    # the one iteration that was in progress.
    assert sent >= 20 and sent <= stopped <= sent + 1, r.stdout


def test_other_threads_run_while_it_iterates():
    V, F = grid(40, 40)
    e = dragd3d.Edit(V, F, handles=np.array([820]), targets=(V[820] + [0, 0, 0.2])[None, :], prior="none",
                     iterations=60)
    ticks = []
    done = threading.Event()

    def ticker():
        while not done.is_set():
            ticks.append(e.iteration)  # reads take the edit's lock between iterations
            time.sleep(0.002)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        e.run()
    finally:
        done.set()
        t.join()
    # The ticker ran during the run and saw it progress (not only before and after).
    inside = [i for i in ticks if 0 < i < 60]
    assert len(set(inside)) >= 5, ticks


def test_save_writes_the_cli_outputs(elephant_spec, tmp_path):
    e = dragd3d.Edit.from_spec(elephant_spec, iterations=12)
    e.step(12)
    e.save(tmp_path / "out", renders=False, report=False)
    for f in ("elephant.off", "log.jsonl", "spec.resolved.json"):
        assert (tmp_path / "out" / f).exists(), f
    assert np.array_equal(dragd3d.read_mesh(tmp_path / "out" / "elephant.off").V, e.vertices)
    log = [json.loads(l) for l in open(tmp_path / "out" / "log.jsonl")]
    assert len(log) == 13 and log[-1]["final"] and not log[-1]["partial"]
    # The resolved spec repeats the run.
    again = dragd3d.Edit.from_spec(tmp_path / "out" / "spec.resolved.json")
    again.run()
    assert np.array_equal(again.vertices, e.vertices)
    assert not [p for p in os.listdir(tmp_path / "out") if "tmp" in p]
