"""For scripts and pipelines: edit an object without the panel, or write the edit as a
``dragd3d edit`` specification.

    import dragd3d_blender.api as d
    r = d.edit_object(obj, handles=[(691, (0.1, 0.3, 0.2))], region_group="trunk",
                      iterations=300, prior="none")
    r.shape_key, r.summary["max_handle_error_pct"]
    d.export_spec(obj, "/tmp/trunk/edit.json", handles=[(691, (0.1, 0.3, 0.2))], region_group="trunk")

Targets are in the object's local coordinates; ``settings`` are the spec's own fields
(``iterations``, ``prior``, ``mode``, ``weights``, ``prompt``, ``model``, ``device``, ``seed``,
``boundary``, ...). The server is the add-on's: the URL in its preferences, else a local
``dragd3d serve`` (the binary from the preferences or PATH). Errors raise DragD3DError with the
server's one-line message.
"""

import json
import os

import bpy

from . import mesh_data, session
from .client import DragD3DError

__all__ = ["edit_object", "export_spec", "EditResult", "DragD3DError"]


class EditResult:
    """What edit_object() returns: the shape key, the job's final log line, its id and status.
    With wait=False, ``session`` is running: poll ``session.finished`` (a timer drives it)."""

    def __init__(self, obj, s):
        self.object = obj
        self.session = s

    @property
    def shape_key(self):
        keys = self.object.data.shape_keys
        return keys.key_blocks.get(mesh_data.SHAPE_KEY) if keys else None

    @property
    def summary(self):
        return self.session.summary

    @property
    def job_id(self):
        return self.session.job_id

    @property
    def status(self):
        return self.session.status

    @property
    def error(self):
        return self.session.error


def leave_edit_mode(obj):
    """Object Mode for `obj`, as the panel's Run switches to it (the result goes into a shape key,
    which Edit Mode would overwrite). \\raises DragD3DError when Blender refuses."""
    if obj.mode != "EDIT":
        return
    try:
        with bpy.context.temp_override(active_object=obj, object=obj):
            bpy.ops.object.mode_set(mode="OBJECT")
    except (RuntimeError, TypeError):
        pass
    if obj.mode == "EDIT":
        raise DragD3DError(f"{obj.name} is in Edit Mode and Blender would not leave it: switch to Object Mode (Tab), then run")


def edit_object(obj, handles, region_group=None, rigid_group=None, wait=True, method=mesh_data.DEFAULTS["method"],
                timeout=None, **settings):
    """Runs a DragD3D edit (method "arap": the ARAP baseline) of `obj`'s base mesh; the result goes
    into its DragD3D shape key. `handles` [(vertex index, (x, y, z) target, local)]; `region_group`
    / `rigid_group` vertex group names (None: the whole mesh / no rigid part). wait=True blocks until
    the job ends (a job over `timeout` seconds is stopped); wait=False returns at once, a timer
    driving the job. Settings not given are the panel's defaults (mesh_data.DEFAULTS: geometry
    only, 300 iterations). An object in Edit Mode is switched to Object Mode first, as Run does.
    \\raises DragD3DError (a failed job too, when waiting; a job past `timeout` is stopped, the mesh
    left as it was)."""
    if obj is None or obj.type != "MESH":
        raise DragD3DError("edit_object: expected a mesh object")
    leave_edit_mode(obj)
    merged = {k: v for k, v in mesh_data.DEFAULTS.items() if k != "method"}
    merged.update(settings)
    s = session.start(obj, handles, empties=None, method=method, region_group=region_group,
                      rigid_group=rigid_group, timer=not wait, **merged)
    result = EditResult(obj, s)
    if wait:
        s.wait(timeout)
        if s.error:
            raise DragD3DError(s.error)
    return result


def export_spec(obj, path, handles=None, region_group=None, rigid_group=None, **settings):
    """Writes the `dragd3d edit` specification of the edit at `path` and the mesh beside it
    (``<stem>.obj``, triangulated, the base mesh in object space, Blender's vertex order), so that
    ``dragd3d edit PATH`` reruns it. Without `handles`: the object's handles, empties and panel
    settings. Returns the spec (a dict)."""
    if handles is None:
        handles = mesh_data.handle_targets(obj)
        s = obj.dragd3d
        region_group = region_group if region_group is not None else (s.region_group or None)
        rigid_group = rigid_group if rigid_group is not None else (s.rigid_group or None)
        merged = mesh_data.settings_dict(obj)
        merged.update(settings)
        settings = merged
    path = os.path.abspath(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    mesh_name = stem + ".obj"
    spec = mesh_data.build_spec(obj, mesh_name, handles, region_group, rigid_group, **settings)
    data = mesh_data.obj_bytes(mesh_data.base_positions(obj.data), mesh_data.triangles(obj.data))
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    for target, payload in ((os.path.join(folder, mesh_name), data),
                            (path, (json.dumps(spec, indent=1) + "\n").encode("utf-8"))):
        tmp = target + ".tmp"
        with open(tmp, "wb") as f:
            f.write(payload)
        os.replace(tmp, target)
    return spec
