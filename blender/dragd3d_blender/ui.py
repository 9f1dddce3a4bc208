"""The "DragD3D" tab in the 3D view's sidebar, and the running job in the status bar."""

import textwrap
import time

import bpy

from . import session


def _progress(s):
    if s.iterations and s.iterations < session.LIVE_ITERATIONS:
        text = f"{s.iterations_done}/{s.iterations}"
    else:
        text = f"{s.iterations_done}"
    if s.handle_error_pct is not None:
        text += f"  handle error {s.handle_error_pct:.2f}%"
    return text


class DRAGD3D_PT_panel(bpy.types.Panel):
    bl_idname = "DRAGD3D_PT_panel"
    bl_label = "DragD3D"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "DragD3D"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        st = obj.dragd3d

        box = layout.box()
        row = box.row()
        row.label(text=f"Handles: {len(st.handles)}", icon="EMPTY_DATA")
        row = box.row(align=True)
        row.operator("dragd3d.add_handles", icon="ADD")
        row.operator("dragd3d.clear_handles", text="", icon="X")
        for h in st.handles[:8]:
            box.label(text=f"v{h.vertex} → {h.empty.name if h.empty else '(deleted)'}")
        if len(st.handles) > 8:
            box.label(text=f"… {len(st.handles) - 8} more")

        box = layout.box()
        for which in ("region", "rigid"):
            row = box.row(align=True)
            row.prop_search(st, f"{which}_group", obj, "vertex_groups", text=which.capitalize())
            op = row.operator("dragd3d.group_from_selection", text="", icon="RESTRICT_SELECT_OFF")
            op.which = which

        col = layout.column()
        col.prop(st, "method", expand=True)
        col.prop(st, "mode")
        col.prop(st, "iterations")
        col.prop(st, "prior")
        if st.prior != "none":
            col.prop(st, "prompt")
            col.prop(st, "model")
        col.prop(st, "device")
        layout.prop(st, "show_settings", icon="TRIA_DOWN" if st.show_settings else "TRIA_RIGHT", emboss=False)
        if st.show_settings:
            col = layout.column()
            col.prop(st, "weight_user")
            col.prop(st, "weight_boundary")
            col.prop(st, "boundary")
            col.prop(st, "seed")

        s = session.sessions.get(obj.name)
        running = s is not None and not s.finished
        row = layout.row(align=True)
        row.scale_y = 1.4
        if running:
            row.operator("dragd3d.stop", icon="PAUSE")
        else:
            row.operator("dragd3d.run", icon="PLAY").live = False
            row.operator("dragd3d.run", text="Live", icon="REC").live = True
        if s is not None:
            box = layout.box()
            box.label(text=f"Job {s.job_id or '-'}: {s.status}" + (" (live)" if s.live and running else ""))
            box.label(text=_progress(s))
            if s.error:
                # Wrapped to the sidebar's width: a label cuts its text at the edge.
                width = max(20, int(context.region.width / (7 * context.preferences.system.ui_scale)))
                for k, line in enumerate(textwrap.wrap(s.error, width)):
                    box.label(text=line, icon="ERROR" if k == 0 else "BLANK1")
        row = layout.row(align=True)
        row.operator("dragd3d.apply", icon="CHECKMARK")
        row.operator("dragd3d.revert", icon="LOOP_BACK")
        layout.operator("dragd3d.export_spec", icon="EXPORT")


def draw_status(self, context):
    running = [s for s in session.sessions.values() if not s.finished]
    if running:
        s = running[0]
        self.layout.label(text=f"DragD3D {s.obj_name}: {_progress(s)}", icon="MOD_MESHDEFORM")
    elif session.last_error["message"] and time.monotonic() - session.last_error["time"] < session.ERROR_SHOWN_S:
        row = self.layout.row()
        row.alert = True
        row.label(text=f"DragD3D: {session.last_error['message']}", icon="ERROR")


classes = (DRAGD3D_PT_panel,)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.STATUSBAR_HT_header.append(draw_status)


def unregister():
    bpy.types.STATUSBAR_HT_header.remove(draw_status)
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
