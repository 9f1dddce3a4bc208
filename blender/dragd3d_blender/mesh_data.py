"""The object's base mesh as the server sees it, and the edit specification built from the
add-on's settings.

The edit works on the base mesh in object space: the vertex positions of the mesh data (the basis
shape key when there are shape keys), modifiers not applied. Quads and n-gons go to the server as
Blender's own triangulation of them (``loop_triangles``); the server's vertices are the mesh's
vertices in the same order, so the result maps back one to one.
"""

import hashlib
import math
from array import array

import numpy as np
from mathutils import Vector

from .client import DragD3DError

SHAPE_KEY = "DragD3D"
# The face-corner colour attribute that shows a result's flipped faces (red; white elsewhere).
FLIPPED_ATTRIBUTE = "DragD3D flipped"

# The edit's settings when neither the panel nor a script sets them: the panel's properties start
# from these (props.py) and api.edit_object() fills what a script leaves out with them, so both
# run the same edit. Geometry only: the prior needs a model.
DEFAULTS = {
    "method": "edit",
    "mode": "default",
    "prior": "none",
    "iterations": 300,
    "boundary": "soft",
    "device": "cpu",
    "seed": 0,
    "weights": {"user": 50.0, "boundary": 100.0},
}


def base_positions(mesh):
    """Flat float32 array of the base positions (#V×3)."""
    co = array("f", [0.0]) * (3 * len(mesh.vertices))
    keys = mesh.shape_keys
    if keys and keys.reference_key:
        keys.reference_key.data.foreach_get("co", co)
    else:
        mesh.vertices.foreach_get("co", co)
    return co


def triangles(mesh):
    """Blender's triangulation (#T×3 vertex indices, flat uint32 NumPy array: Blender's own type,
    which foreach_get copies three times faster than a converted one)."""
    mesh.calc_loop_triangles()
    tris = np.empty(3 * len(mesh.loop_triangles), dtype=np.uint32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return tris


def ply_bytes(positions, tris):
    """A binary little-endian PLY of the mesh, the upload's form: float32 positions as Blender
    holds them (so unmoved vertices come back bit for bit) and int32 triangles. Built with NumPy
    in one pass (a 1M-face mesh in well under a second, off the main thread)."""
    p = np.asarray(positions, dtype=np.float32).astype("<f4", copy=False)
    t = np.asarray(tris).astype("<i4", copy=False).reshape(-1, 3)
    faces = np.empty(len(t), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = t
    header = (f"ply\nformat binary_little_endian 1.0\ncomment dragd3d_blender: the base mesh, triangulated\n"
              f"element vertex {len(p) // 3}\nproperty float x\nproperty float y\nproperty float z\n"
              f"element face {len(t)}\nproperty list uchar int vertex_indices\nend_header\n").encode("ascii")
    return b"".join((header, p.tobytes(), faces.tobytes()))


def triangle_polygons(mesh):
    """Which polygon each triangle of triangles() comes from (#T int32): Blender's face index of a
    face the server names."""
    mesh.calc_loop_triangles()
    out = np.empty(len(mesh.loop_triangles), dtype=np.uint32)
    mesh.loop_triangles.foreach_get("polygon_index", out)
    return out.astype(np.int64)


def show_flipped(obj, polygons):
    """Colours `polygons` red in the face-corner colour attribute FLIPPED_ATTRIBUTE (white
    elsewhere) and selects them; with none, removes the attribute. A generator: yields between
    its steps (a dense mesh's corners take a while); show_flipped_now() runs it."""
    mesh = obj.data
    old = mesh.attributes.get(FLIPPED_ATTRIBUTE)
    if old is not None:
        mesh.attributes.remove(old)
    if not len(polygons):
        return
    n = len(mesh.polygons)
    starts = np.empty(n, dtype=np.uint32)
    totals = np.empty(n, dtype=np.uint32)
    mesh.polygons.foreach_get("loop_start", starts)
    mesh.polygons.foreach_get("loop_total", totals)
    yield
    flipped = np.zeros(n, dtype=bool)
    flipped[np.asarray(polygons, dtype=np.int64)] = True
    colours = np.ones((len(mesh.loops), 4), dtype=np.float32)
    order = np.argsort(starts, kind="stable")  # the polygons in the order of their corners
    corner_flipped = np.repeat(flipped[order], totals[order])
    colours[corner_flipped, 1:3] = 0.0
    yield
    attr = mesh.attributes.new(FLIPPED_ATTRIBUTE, "BYTE_COLOR", "CORNER")
    attr.data.foreach_set("color", colours.ravel())
    yield
    mesh.polygons.foreach_set("select", flipped)
    mesh.update()


def obj_bytes(positions, tris):
    """An OBJ file of the mesh. repr() of each float32 value as a double is exact, so the server
    reads the very values Blender holds and unmoved vertices come back bit for bit."""
    out = ["# dragd3d_blender: the base mesh, triangulated\n"]
    p = positions
    out.extend(f"v {p[i]!r} {p[i + 1]!r} {p[i + 2]!r}\n" for i in range(0, len(p), 3))
    t = tris
    out.extend(f"f {t[i] + 1} {t[i + 1] + 1} {t[i + 2] + 1}\n" for i in range(0, len(t), 3))
    return "".join(out).encode("ascii")


def mesh_digest(data):
    return hashlib.sha256(data).hexdigest()[:16]


GROUP_CHUNK = 50_000  # vertices read per step of iter_group_vertices (~40 ms)


def iter_group_vertices(obj, name, what):
    """A generator that yields between chunks of vertices and returns the indices of the vertices
    in vertex group `name` with a weight above 0 (`yield from` it; group_vertices() runs it)."""
    group = obj.vertex_groups.get(name)
    if group is None:
        raise DragD3DError(f"{what} vertex group {name!r}: {obj.name} has no such vertex group")
    gi = group.index
    verts = obj.data.vertices
    out = []
    for start in range(0, len(verts), GROUP_CHUNK):
        if start:
            yield
        out.extend(v.index for v in verts[start:start + GROUP_CHUNK] if any(g.group == gi and g.weight > 0.0 for g in v.groups))
    if not out:
        raise DragD3DError(f"{what} vertex group {name!r} of {obj.name} is empty: assign vertices to it, or pick another")
    return out


def group_vertices(obj, name, what):
    """Indices of the vertices in vertex group `name` with a weight above 0."""
    steps = iter_group_vertices(obj, name, what)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def local_target(obj, empty):
    """The empty's position in the object's local coordinates (its world position mapped back)."""
    return tuple(obj.matrix_world.inverted() @ empty.matrix_world.translation)


def handle_targets(obj):
    """[(vertex, (x, y, z))] from the object's handles and their empties, local coordinates."""
    s = obj.dragd3d
    out = []
    for h in s.handles:
        if h.empty is None:
            raise DragD3DError(f"handle at vertex {h.vertex}: its empty was deleted; clear the handles and add them again")
        out.append((h.vertex, local_target(obj, h.empty)))
    return out


def settings_dict(obj):
    """The spec fields the panel sets (the spec's own names)."""
    s = obj.dragd3d
    d = {
        "mode": s.mode,
        "prior": s.prior,
        "iterations": s.iterations,
        "boundary": s.boundary,
        "device": s.device,
        "seed": s.seed,
        "weights": {"user": s.weight_user, "boundary": s.weight_boundary},
    }
    if s.prompt:
        d["prompt"] = s.prompt
    if s.model:
        d["model"] = s.model
    return d


def check_handles(obj, handles):
    """Handles [(vertex, (x, y, z))] that name a vertex of `obj` and a finite target."""
    n = len(obj.data.vertices)
    if not handles:
        raise DragD3DError(f"{obj.name}: no handles; select vertices in Edit Mode and press Add Handles")
    for k, (v, t) in enumerate(handles):
        if not 0 <= int(v) < n:
            raise DragD3DError(f"{obj.name}: handle {k + 1} is at vertex {v}, out of range ({n} vertices): "
                               f"clear the handles and add them again")
        if not all(math.isfinite(float(c)) for c in t[:3]):
            raise DragD3DError(f"{obj.name}: the target of the handle at vertex {v} is not a finite point "
                               f"({', '.join(f'{float(c):g}' for c in t[:3])}): move its empty to a real position")


def build_spec(obj, mesh_path, handles, region_group=None, rigid_group=None, groups=None, **settings):
    """The edit specification (schema/edit_spec.schema.json) of an edit of `obj`'s base mesh.
    `handles` [(vertex, (x, y, z))] in local coordinates; `groups` {"region"/"rigid": vertices}
    already read (else read here); `settings` spec fields merged on top."""
    check_handles(obj, handles)
    groups = dict(groups or {})
    for what, name in (("region", region_group), ("rigid", rigid_group)):
        if name and what not in groups:
            groups[what] = group_vertices(obj, name, what)
    spec = {"mesh": mesh_path, "handles": []}
    for v, t in handles:
        spec["handles"].append({"vertex": int(v), "target": [float(t[0]), float(t[1]), float(t[2])]})
    spec["region"] = {"vertices": groups["region"]} if region_group else "all"
    if rigid_group:
        spec["rigid"] = {"vertices": groups["rigid"]}
    for key, value in settings.items():
        if key == "weights" and isinstance(value, dict):
            spec.setdefault("weights", {}).update(value)
        elif value is not None:
            spec[key] = value
    if region_group:
        region = set(spec["region"]["vertices"])
        for k, h in enumerate(spec["handles"]):
            if h["vertex"] not in region:
                raise DragD3DError(
                    f"{obj.name}: the handle at vertex {h['vertex']} is outside the region (vertex group "
                    f"{region_group!r}): add the vertex to the group or move the handle")
    return spec


def ensure_shape_key(obj):
    """The DragD3D shape key (made with a basis when the mesh has none), at value 1."""
    mesh = obj.data
    created_basis = False
    if mesh.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
        created_basis = True
    key = mesh.shape_keys.key_blocks.get(SHAPE_KEY)
    if key is None:
        key = obj.shape_key_add(name=SHAPE_KEY, from_mix=False)
        if created_basis:
            obj["dragd3d_created_basis"] = True
    key.value = 1.0
    return key


def remove_shape_key(obj):
    """Removes the DragD3D key, and the basis too when the add-on made it and nothing else uses it."""
    keys = obj.data.shape_keys
    if keys is None:
        return False
    key = keys.key_blocks.get(SHAPE_KEY)
    if key is None:
        return False
    obj.shape_key_remove(key)
    keys = obj.data.shape_keys
    if obj.get("dragd3d_created_basis") and keys is not None and len(keys.key_blocks) == 1:
        obj.shape_key_remove(keys.key_blocks[0])
    if "dragd3d_created_basis" in obj:
        del obj["dragd3d_created_basis"]
    return True


def apply_shape_key(obj):
    """Bakes DragD3D into the base mesh (and every other shape key keeps its offset from the basis)."""
    mesh = obj.data
    keys = mesh.shape_keys
    key = keys.key_blocks.get(SHAPE_KEY) if keys else None
    if key is None:
        raise DragD3DError(f"{obj.name} has no {SHAPE_KEY} shape key to apply: run an edit first")
    n = len(mesh.vertices)
    new = array("f", [0.0]) * (3 * n)
    key.data.foreach_get("co", new)
    old = array("f", [0.0]) * (3 * n)
    keys.reference_key.data.foreach_get("co", old)
    for other in keys.key_blocks:
        if other == key or other == keys.reference_key:
            continue
        co = array("f", [0.0]) * (3 * n)
        other.data.foreach_get("co", co)
        for i in range(3 * n):
            co[i] += new[i] - old[i]
        other.data.foreach_set("co", co)
    keys.reference_key.data.foreach_set("co", new)
    mesh.vertices.foreach_set("co", new)
    remove_shape_key(obj)
    mesh.update()


def diagonal(obj):
    p = base_positions(obj.data)
    if not p:
        return 1.0
    lo = [min(p[c::3]) for c in range(3)]
    hi = [max(p[c::3]) for c in range(3)]
    return max((Vector(hi) - Vector(lo)).length, 1e-9)
