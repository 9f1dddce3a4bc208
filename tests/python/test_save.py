"""Edit.save() writes a specification that reproduces the saved vertices bit for bit at the same
thread count: the mesh copied beside it, the targets set from Python, the iterations done (issue
39, row 4)."""
import gc

import numpy as np

import dragd3d
from conftest import MESHES, cli, grid, need, read_json


def rerun_cli(folder, out):
    cli("edit", folder / "spec.resolved.json", "--out", out, "--quiet", "--no-renders", "--no-report")
    return dragd3d.read_mesh(out / "mesh.off").V


def test_array_edit_with_new_targets_saved_mid_run_reruns_bit_for_bit(tmp_path):
    V, F = grid(9, 8)
    tip = 40
    e = dragd3d.Edit(V, F, handles=[tip], targets=V[[tip]] + [0, 0, 0.2], prior="none", iterations=60)
    e.step(10)
    e.set_targets(V[[tip]] + [0.05, 0, 0.25])  # the live drag
    e.step(15)
    e.set_targets(V[[tip]] + [0.1, 0.02, 0.3])
    e.step(5)  # 30 of 60 iterations
    saved = e.vertices
    e.save(tmp_path / "saved", renders=False, report=False)
    del e
    gc.collect()  # the array edit's temporary mesh goes with it
    spec = read_json(tmp_path / "saved" / "spec.resolved.json")
    assert spec["mesh"] == "input/mesh.off" and spec["iterations"] == 30
    assert [c["iteration"] for c in spec["target_schedule"]] == [10, 25]
    assert np.array_equal(dragd3d.read_mesh(tmp_path / "saved" / "mesh.off").V, saved)
    assert np.array_equal(rerun_cli(tmp_path / "saved", tmp_path / "cli"), saved)
    again = dragd3d.Edit.from_spec(tmp_path / "saved" / "spec.resolved.json")
    again.run()
    assert np.array_equal(again.vertices, saved)


def test_spec_edit_saved_after_some_iterations_reruns_them(tmp_path, elephant_spec):
    e = dragd3d.Edit.from_spec(elephant_spec, iterations=40)
    e.step(12)
    e.save(tmp_path / "saved", renders=False, report=False)
    spec = read_json(tmp_path / "saved" / "spec.resolved.json")
    assert spec["iterations"] == 12 and spec["mesh"] == "input/elephant.off" and "output" not in spec
    assert (tmp_path / "saved" / "input" / "elephant.off").exists()
    cli("edit", tmp_path / "saved" / "spec.resolved.json", "--out", tmp_path / "cli", "--quiet", "--no-renders",
        "--no-report")
    assert np.array_equal(dragd3d.read_mesh(tmp_path / "cli" / "elephant.off").V, e.vertices)
    # resolved_spec says the same while the edit goes on.
    assert e.resolved_spec["iterations"] == 12
    need(MESHES / "elephant.off")
