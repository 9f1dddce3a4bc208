"""read_mesh / write_mesh: NumPy arrays, everything the file carries kept, atomic writes."""
import os

import numpy as np
import pytest

import dragd3d
from conftest import MESHES, need

OBJ = """mtllib box.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0.5 0.5 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 -1
vn 0 0 1
g bottom
usemtl red
f 1/1/1 3/3/1 2/2/1
f 1/1/1 4/4/1 3/3/1
g top
usemtl blue
f 1/1/2 2/2/2 5/3/2
f 2/2/2 3/3/2 5/3/2
f 3/3/2 4/4/2 5/3/2
f 4/4/2 1/1/2 5/3/2
"""
MTL = """newmtl red
Kd 0.8 0.1 0.1
newmtl blue
Kd 0.1 0.1 0.8
map_Kd blue.png
"""


@pytest.fixture
def box(tmp_path):
    (tmp_path / "box.obj").write_text(OBJ)
    (tmp_path / "box.mtl").write_text(MTL)
    return tmp_path / "box.obj"


def test_read_mesh_arrays_and_attributes(box):
    m = dragd3d.read_mesh(box)
    assert m.V.shape == (5, 3) and m.V.dtype == np.float64
    assert m.F.shape == (6, 3) and m.F.dtype == np.int64
    assert m.F.min() == 0 and m.F.max() == 4
    assert m.UV.shape == (4, 2) and m.FUV.shape == (6, 3) and m.FUV.dtype == np.int64
    assert m.N.shape == (2, 3) and m.FN.shape == (6, 3)
    assert [x["name"] for x in m.materials] == ["red", "blue"]
    assert m.materials[1]["map_Kd"] == "blue.png" and m.materials[0]["Kd"] == pytest.approx([0.8, 0.1, 0.1])
    assert m.face_material.tolist() == [0, 0, 1, 1, 1, 1]
    assert m.groups == ["bottom", "top"] and m.face_group.tolist() == [0, 0, 1, 1, 1, 1]
    assert m.format == "obj" and m.source_path == str(box)


def test_write_mesh_keeps_everything_with_new_positions(box, tmp_path):
    m = dragd3d.read_mesh(box)
    V = m.V + np.array([0.125, 0, 1 / 3])
    out = tmp_path / "out" / "moved.obj"
    out.parent.mkdir()
    dragd3d.write_mesh(out, m, V=V)
    r = dragd3d.read_mesh(out)
    assert np.array_equal(r.V, V)  # shortest round-trip numbers: the same doubles
    for a in ("F", "UV", "FUV", "N", "FN", "face_material", "face_group"):
        assert np.array_equal(getattr(r, a), getattr(m, a)), a
    assert r.groups == m.groups and [x["name"] for x in r.materials] == ["red", "blue"]
    assert sorted(os.listdir(out.parent)) == ["moved.mtl", "moved.obj"]  # no temporary files left
    # V assigned on the mesh object, and other formats.
    m.V = V * 2
    dragd3d.write_mesh(tmp_path / "out" / "moved.ply", m)
    assert np.array_equal(dragd3d.read_mesh(tmp_path / "out" / "moved.ply").V, V * 2)


def test_write_mesh_never_overwrites_its_source(box):
    m = dragd3d.read_mesh(box)
    before = box.read_text()
    with pytest.raises(dragd3d.IoError, match="box.obj"):
        dragd3d.write_mesh(box, m, V=m.V * 2)
    assert box.read_text() == before


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(dragd3d.InvalidInput, match=r"F\[0, 2\] = 5 is out of range \(V has 3 vertices\)"):
        dragd3d.Mesh(np.zeros((3, 3)), np.array([[0, 1, 5]]))  # refused where it comes in
    with pytest.raises(dragd3d.InvalidInput):
        dragd3d.write_mesh(tmp_path / "bad.off", np.zeros((3, 3)), np.array([[0, 1, 3]]))
    m = dragd3d.Mesh(np.eye(3), np.array([[0, 1, 2]]))
    with pytest.raises(dragd3d.InvalidInput):
        dragd3d.write_mesh(tmp_path / "bad.off", m, V=np.zeros((2, 3)))
    assert os.listdir(tmp_path) == []
    with pytest.raises(dragd3d.IoError):
        dragd3d.write_mesh(tmp_path / "no" / "such" / "folder" / "x.off", dragd3d.Mesh(np.eye(3), np.array([[0, 1, 2]])))


def test_cgal_mesh():
    m = dragd3d.read_mesh(need(MESHES / "elephant.off"))
    assert m.V.shape == (2775, 3) and m.F.shape == (5558, 3)
    assert m.UV.size == 0 and m.FUV.size == 0 and m.materials == []
