"""The panel's operators. Each catches its errors and reports them on one line (the server's own
message where it sent one): the user sees a report, never a traceback."""

import bmesh
import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper
from mathutils import Vector

from . import api, mesh_data, session
from .client import DragD3DError, one_line


def guarded(execute):
    def run(self, context):
        try:
            return execute(self, context)
        except DragD3DError as e:
            session.report_log.append(("ERROR", str(e)))
            self.report({"ERROR"}, str(e))
        except Exception as e:
            message = f"DragD3D: {type(e).__name__}: {one_line(e)}"
            session.report_log.append(("ERROR", message))
            self.report({"ERROR"}, message)
        return {"CANCELLED"}
    return run


def mesh_object(context):
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        raise DragD3DError("select a mesh object")
    return obj


def selected_vertices(obj):
    if obj.mode == "EDIT":
        bm = bmesh.from_edit_mesh(obj.data)
        return [v.index for v in bm.verts if v.select]
    return [v.index for v in obj.data.vertices if v.select]


def running_session(obj):
    """The object's session while its job runs, else None."""
    s = session.sessions.get(obj.name)
    return s if s is not None and not s.finished else None


class DRAGD3D_OT_add_handles(bpy.types.Operator):
    """Add a handle at each selected vertex, with an empty at its position as its target"""
    bl_idname = "dragd3d.add_handles"
    bl_label = "Add Handles"
    bl_options = {"REGISTER", "UNDO"}

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        verts = selected_vertices(obj)
        if not verts:
            raise DragD3DError(f"{obj.name}: no vertices selected; select the handle vertices in Edit Mode")
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        base = mesh_data.base_positions(obj.data)
        have = {h.vertex for h in obj.dragd3d.handles}
        size = 0.03 * mesh_data.diagonal(obj) * max(obj.matrix_world.to_scale())
        collection = obj.users_collection[0] if obj.users_collection else context.scene.collection
        added = 0
        for v in verts:
            if v in have:
                continue
            empty = bpy.data.objects.new(f"{obj.name}.v{v}", None)
            empty.empty_display_type = "SPHERE"
            empty.empty_display_size = size
            empty.location = obj.matrix_world @ Vector(base[3 * v:3 * v + 3])
            empty["dragd3d_handle_of"] = obj.name
            collection.objects.link(empty)
            h = obj.dragd3d.handles.add()
            h.vertex = v
            h.empty = empty
            added += 1
        self.report({"INFO"}, f"DragD3D: {added} handle(s) added; move their empties to set the targets")
        return {"FINISHED"}


class DRAGD3D_OT_clear_handles(bpy.types.Operator):
    """Remove the handles and their empties"""
    bl_idname = "dragd3d.clear_handles"
    bl_label = "Clear Handles"
    bl_options = {"REGISTER", "UNDO"}

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        for h in obj.dragd3d.handles:
            if h.empty is not None and h.empty.get("dragd3d_handle_of") == obj.name:
                bpy.data.objects.remove(h.empty)
        obj.dragd3d.handles.clear()
        return {"FINISHED"}


class DRAGD3D_OT_group_from_selection(bpy.types.Operator):
    """Make the region or rigid vertex group from the selected vertices"""
    bl_idname = "dragd3d.group_from_selection"
    bl_label = "From Selection"
    bl_options = {"REGISTER", "UNDO"}

    which: EnumProperty(items=[("region", "Region", ""), ("rigid", "Rigid", "")])

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        verts = selected_vertices(obj)
        if not verts:
            raise DragD3DError(f"{obj.name}: no vertices selected")
        name = f"DragD3D {self.which}"
        mode = obj.mode
        if mode == "EDIT":
            bpy.ops.object.mode_set(mode="OBJECT")
        group = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
        group.remove(list(range(len(obj.data.vertices))))
        group.add(verts, 1.0, "REPLACE")
        if mode == "EDIT":
            bpy.ops.object.mode_set(mode="EDIT")
        setattr(obj.dragd3d, f"{self.which}_group", name)
        return {"FINISHED"}


class DRAGD3D_OT_run(bpy.types.Operator):
    """Run the edit on the server; the result goes into the DragD3D shape key as it streams"""
    bl_idname = "dragd3d.run"
    bl_label = "Run"

    live: BoolProperty(name="Live", description="Keep the job running and follow the empties until Stop")

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        if obj.mode == "EDIT":
            bpy.ops.object.mode_set(mode="OBJECT")
        s = obj.dragd3d
        handles = mesh_data.handle_targets(obj)
        session.start(obj, handles, empties=[h.empty.name for h in s.handles], live=self.live,
                      method=s.method, region_group=s.region_group or None,
                      rigid_group=s.rigid_group or None, **mesh_data.settings_dict(obj))
        return {"FINISHED"}


class DRAGD3D_OT_stop(bpy.types.Operator):
    """Stop the running job (its last pose stays in the shape key)"""
    bl_idname = "dragd3d.stop"
    bl_label = "Stop"

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        s = running_session(obj)
        if s is None:
            raise DragD3DError(f"{obj.name}: no job running")
        s.stop()
        return {"FINISHED"}


class DRAGD3D_OT_apply(bpy.types.Operator):
    """Bake the DragD3D shape key into the mesh (one undo step)"""
    bl_idname = "dragd3d.apply"
    bl_label = "Apply"
    bl_options = {"REGISTER", "UNDO"}

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        if running_session(obj) is not None:
            raise DragD3DError(f"{obj.name}: stop the running job first")
        if obj.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        mesh_data.apply_shape_key(obj)
        return {"FINISHED"}


class DRAGD3D_OT_revert(bpy.types.Operator):
    """Remove the DragD3D shape key: the mesh as it was"""
    bl_idname = "dragd3d.revert"
    bl_label = "Revert"
    bl_options = {"REGISTER", "UNDO"}

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        running = running_session(obj)
        if running is not None:
            running.stop()
            running._end("stopped", "")
        if not mesh_data.remove_shape_key(obj):
            raise DragD3DError(f"{obj.name} has no {mesh_data.SHAPE_KEY} shape key")
        obj.data.update()
        return {"FINISHED"}


class DRAGD3D_OT_export_spec(bpy.types.Operator, ExportHelper):
    """Write the dragd3d edit specification and the mesh, to rerun the edit with `dragd3d edit`"""
    bl_idname = "dragd3d.export_spec"
    bl_label = "Export Spec"
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    @guarded
    def execute(self, context):
        obj = mesh_object(context)
        api.export_spec(obj, self.filepath)
        self.report({"INFO"}, f"DragD3D: wrote {self.filepath}")
        return {"FINISHED"}


class DRAGD3D_OT_report(bpy.types.Operator):
    """Show a message of a running job as a report (used by the job's timer)"""
    bl_idname = "dragd3d.report"
    bl_label = "DragD3D Report"
    bl_options = {"INTERNAL"}

    level: StringProperty(default="INFO")
    message: StringProperty()

    def execute(self, context):
        self.report({self.level if self.level in ("INFO", "WARNING", "ERROR") else "INFO"}, self.message)
        return {"FINISHED"}


classes = (DRAGD3D_OT_add_handles, DRAGD3D_OT_clear_handles, DRAGD3D_OT_group_from_selection, DRAGD3D_OT_run,
           DRAGD3D_OT_stop, DRAGD3D_OT_apply, DRAGD3D_OT_revert, DRAGD3D_OT_export_spec, DRAGD3D_OT_report)


def register():
    for c in classes:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
