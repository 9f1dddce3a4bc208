"""arap(...) == `dragd3d arap`; metrics(...) == `dragd3d metrics --json`."""
import json

import numpy as np

import dragd3d
from conftest import MESHES, cli, read_json


def test_arap_equals_the_cli(elephant_spec, tmp_path):
    cli("arap", elephant_spec, "--out", tmp_path / "arap", "--quiet")
    cli_V = dragd3d.read_mesh(tmp_path / "arap" / "elephant.off").V
    V = dragd3d.arap(elephant_spec)
    assert np.array_equal(V, cli_V)
    rest = dragd3d.read_mesh(MESHES / "elephant.off")
    assert not np.array_equal(V, rest.V)
    spec = read_json(elephant_spec)
    by_arrays = dragd3d.arap(V=rest.V, F=rest.F, handles=spec["handles"], region=spec["region"])
    assert np.array_equal(by_arrays, cli_V)
    assert not np.array_equal(dragd3d.arap(elephant_spec, method="arap", arap_iterations=3), cli_V)


def test_metrics_equal_the_cli(elephant_spec, tmp_path):
    e = dragd3d.Edit.from_spec(elephant_spec, iterations=20)
    e.run()
    rest = dragd3d.read_mesh(MESHES / "elephant.off")
    result = tmp_path / "result.off"
    dragd3d.write_mesh(result, rest, V=e.vertices)
    _, out = cli("metrics", MESHES / "elephant.off", result, "--spec", elephant_spec, "--json")
    expected = json.loads(out)
    got = dragd3d.metrics(rest.V, e.vertices, rest.F, spec=elephant_spec)
    for k in ("input", "result"):
        expected.pop(k)
    assert got.pop("spec") == str(elephant_spec) == expected.pop("spec")
    assert got == expected
    assert got["handle_error"]["handles"] == 1 and got["handle_error"]["max"] > 0
    # Without a spec: the whole mesh is the region, no handles.
    _, out = cli("metrics", MESHES / "elephant.off", result, "--json", "--no-self-intersections")
    expected = json.loads(out)
    got = dragd3d.metrics(rest.V, e.vertices, rest.F, self_intersections=False)
    for k in ("input", "result", "spec"):
        expected.pop(k)
    got.pop("spec")
    assert got == expected
