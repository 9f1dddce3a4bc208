"""Errors: every bad input of the CLI's bad-spec tests (tests/e2e/edit_test.cpp, BadSpec) raises the
right exception with the CLI's message; wrong shapes and dtypes name the argument."""
import math

import numpy as np
import pytest

import dragd3d
from conftest import cli_error, grid

GOOD = '[{"vertex": 4, "offset": [0, 0, 0.1]}]'


def spec_with(handles, rest=""):
    return '{"mesh": "tri.off", "handles": ' + handles + rest + "}"


@pytest.fixture
def folder(tmp_path):
    # BadSpec's mesh: a 2×2 grid of squares, 8 triangles.
    lines = ["OFF", "9 8 0"]
    lines += [f"{x * 0.5} {y * 0.5} 0" for y in range(3) for x in range(3)]
    for y in range(2):
        for x in range(2):
            a = 3 * y + x
            lines += [f"3 {a} {a + 1} {a + 4}", f"3 {a} {a + 4} {a + 3}"]
    (tmp_path / "tri.off").write_text("\n".join(lines) + "\n")
    return tmp_path


CASES = {
    "unknown_key": (spec_with(GOOD, ', "iteratons": 10'), "iteratons: unknown key", dragd3d.InvalidInput),
    "unknown_nested_key": (spec_with('[{"vertex": 4, "offset": [0, 0, 0.1], "weight": 2}]'),
                           "handles[0].weight: unknown key", dragd3d.InvalidInput),
    "handle_index_out_of_range": (spec_with('[{"vertex": 9, "offset": [0, 0, 0.1]}]'),
                                  "handles[0].vertex = 9 is out of range", dragd3d.InvalidInput),
    "handle_face_out_of_range": (spec_with('[{"face": 8, "barycentric": [1, 0, 0], "offset": [0, 0, 0.1]}]'),
                                 "handles[0].face = 8 is out of range", dragd3d.InvalidInput),
    "barycentric_sum": (spec_with('[{"face": 2, "barycentric": [0.5, 0.3, 0.3], "offset": [0, 0, 0.1]}]'),
                        "handles[0].barycentric", dragd3d.InvalidInput),
    "empty_region": (spec_with(GOOD, ', "region": {"faces": []}'), "region", dragd3d.InvalidInput),
    "region_without_the_handle": (spec_with('[{"vertex": 8, "offset": [0, 0, 0.1]}]', ', "region": {"faces": [0, 1]}'),
                                  "handles[0].vertex = 8 is not on any face of the region", dragd3d.InvalidInput),
    "nan_target": (spec_with('[{"vertex": 4, "target": [0.5, NaN, 0]}]'), "handles[0].target[1] = NaN",
                   dragd3d.InvalidInput),
    "missing_mesh_file": ('{"mesh": "missing.obj", "handles": ' + GOOD + "}", 'mesh = "missing.obj": file not found',
                          dragd3d.InvalidInput),
    "iterations_not_positive": (spec_with(GOOD, ', "iterations": 0'), "iterations = 0 must be positive",
                                dragd3d.InvalidInput),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_spec_file_raises_the_cli_message(case, folder):
    text, field, kind = CASES[case]
    spec = folder / "spec.json"
    spec.write_text(text)
    message = cli_error("edit", spec, "--prior", "none", "--out", folder / "out")
    assert field in message
    with pytest.raises(kind) as e:
        dragd3d.Edit.from_spec(spec, prior="none")
    assert str(e.value) == message
    assert isinstance(e.value, ValueError) and isinstance(e.value, dragd3d.Error)
    assert not (folder / "out").exists()


def test_override_errors_match_the_cli_flags(folder):
    spec = folder / "spec.json"
    spec.write_text(spec_with(GOOD))
    message = cli_error("edit", spec, "--prior", "none", "--iterations", "-3")
    with pytest.raises(dragd3d.InvalidInput) as e:
        dragd3d.Edit.from_spec(spec, prior="none", iterations=-3)
    assert str(e.value) == message and "iterations = -3 must be positive" in message
    # A non-finite override is reported at its field, as a file with that number is.
    with pytest.raises(dragd3d.InvalidInput, match=r"learning_rate = NaN"):
        dragd3d.Edit.from_spec(spec, prior="none", learning_rate=math.nan)


def test_dict_spec_errors_name_the_field(folder):
    V, F = grid(3, 3)
    with pytest.raises(dragd3d.InvalidInput, match=r"handles\[0\]\.vertex = 99 is out of range"):
        dragd3d.Edit(V, F, handles=[{"vertex": 99, "offset": [0, 0, 0.1]}], prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"handles\[0\]\.target\[1\] = NaN"):
        dragd3d.Edit(V, F, handles=np.array([4]), targets=np.array([[0.5, np.nan, 0]]), prior="none")
    with pytest.raises(dragd3d.InvalidInput, match="iteratons: unknown key"):
        dragd3d.Edit(V, F, handles=[{"vertex": 4, "offset": [0, 0, 0.1]}], prior="none", iteratons=3)


def test_io_errors_are_oserrors_with_the_cli_message(tmp_path):
    missing = tmp_path / "missing.off"
    message = cli_error("metrics", missing, missing)
    with pytest.raises(dragd3d.IoError) as e:
        dragd3d.read_mesh(missing)
    assert str(e.value) == message
    assert isinstance(e.value, OSError)
    (tmp_path / "bad.off").write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    message = cli_error("metrics", tmp_path / "bad.off", tmp_path / "bad.off")
    with pytest.raises(dragd3d.IoError) as e:
        dragd3d.read_mesh(tmp_path / "bad.off")
    assert str(e.value) == message


def test_shapes_and_dtypes_name_the_argument():
    V, F = grid(3, 3)
    h = [{"vertex": 4, "offset": [0, 0, 0.1]}]
    with pytest.raises(dragd3d.InvalidInput, match=r"^V: expected a float array of shape \(n, 3\), got float64 array of shape \(9, 2\)$"):
        dragd3d.Edit(V[:, :2], F, handles=h, prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"^F: expected an integer array of shape \(m, 3\), got float64 array"):
        dragd3d.Edit(V, F.astype(float), handles=h, prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"^targets: expected a float array of shape \(1, 3\)"):
        dragd3d.Edit(V, F, handles=np.array([4]), targets=np.zeros((2, 3)), prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"^region: a boolean face mask must have shape \(8,\)"):
        dragd3d.Edit(V, F, handles=h, region=np.ones(3, dtype=bool), prior="none")
    with pytest.raises(dragd3d.InvalidInput, match=r"^V: expected a float array of shape \(n, 3\), got <U1 array"):
        dragd3d.Mesh(np.array([["a", "b", "c"]]), F)
    m = dragd3d.Mesh(V, F)
    with pytest.raises(dragd3d.InvalidInput, match=r"^V: 4 rows, but the mesh has 9 vertices$"):
        dragd3d.write_mesh("/tmp/never.off", m, V=V[:4])
    import torch
    s = dragd3d.torch.PoissonSolver(V, F)
    with pytest.raises(dragd3d.InvalidInput, match=r"^J: expected shape \(8, 3, 3\), got \(8, 3\)$"):
        s.solve(torch.zeros(8, 3, dtype=torch.float64))
    with pytest.raises(dragd3d.InvalidInput, match=r"^V: expected a float32 or float64 tensor of shape \(9, 3\), got Long$"):
        s.jacobians(torch.zeros(9, 3, dtype=torch.int64))


def test_unwritable_output_folder_is_the_clis_io_error(folder):
    spec = folder / "spec.json"
    spec.write_text(spec_with(GOOD, ', "iterations": 3'))
    (folder / "file").write_text("x")
    out = folder / "file" / "out"
    message = cli_error("edit", spec, "--prior", "none", "--out", out)
    assert message.startswith("output = ")
    e = dragd3d.Edit.from_spec(spec, prior="none")
    e.run()
    with pytest.raises(dragd3d.IoError) as err:
        e.save(out)
    assert str(err.value) == message and isinstance(err.value, OSError)
