"""The add-on's settings: per object (handles, masks, the edit's fields) and in the preferences
(which server)."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from .mesh_data import DEFAULTS


class DRAGD3D_PG_handle(bpy.types.PropertyGroup):
    vertex: IntProperty(name="Vertex", description="The mesh vertex this handle drags", min=0)
    empty: PointerProperty(name="Target", type=bpy.types.Object,
                           description="The empty whose position is the handle's target")


class DRAGD3D_PG_settings(bpy.types.PropertyGroup):
    handles: CollectionProperty(type=DRAGD3D_PG_handle)
    region_group: StringProperty(name="Region", description="Vertex group of the region of influence "
                                 "(faces whose corners are all in it); empty: the whole mesh")
    rigid_group: StringProperty(name="Rigid", description="Vertex group kept rigid; empty: none")
    method: EnumProperty(name="Method", items=[
        ("edit", "DragD3D", "Jacobian-field edit with the rigidity mask and the prior"),
        ("arap", "ARAP", "As-rigid-as-possible baseline on the same handles and region")], default=DEFAULTS["method"])
    mode: EnumProperty(name="Mode", items=[
        ("default", "Default", "Rotations and stretch, the paper's default weights"),
        ("stretch", "Stretch", "Favour stretching"),
        ("rotation", "Rotation", "Favour rotations (bending)")], default=DEFAULTS["mode"])
    prior: EnumProperty(name="Prior", items=[
        ("none", "None", "Geometry only (fast; no model needed)"),
        ("dds", "DDS", "Delta denoising score on renders"),
        ("sds", "SDS", "Score distillation sampling on renders")], default=DEFAULTS["prior"])
    prompt: StringProperty(name="Prompt", description="What the object is (for the prior)")
    model: StringProperty(name="Model", description="Stable Diffusion model folder or Hugging Face id "
                          "(empty: the server's default)")
    device: StringProperty(name="Device", default=DEFAULTS["device"], description="cpu, cuda or cuda:N")
    iterations: IntProperty(name="Iterations", default=DEFAULTS["iterations"], min=1, soft_max=5000)
    seed: IntProperty(name="Seed", default=DEFAULTS["seed"], min=0)
    boundary: EnumProperty(name="Boundary", items=[
        ("soft", "Soft", "Boundary loss (the paper's)"),
        ("hard", "Hard", "Region boundary fixed")], default=DEFAULTS["boundary"])
    weight_user: FloatProperty(name="Handles weight", default=DEFAULTS["weights"]["user"], min=0.0)
    weight_boundary: FloatProperty(name="Boundary weight", default=DEFAULTS["weights"]["boundary"], min=0.0)
    show_settings: BoolProperty(name="Settings", default=False)


class DRAGD3D_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    binary: StringProperty(name="dragd3d binary", subtype="FILE_PATH",
                           description="The dragd3d executable for the local server (empty: dragd3d on PATH)")
    server_url: StringProperty(name="Server URL", description="A running dragd3d serve, e.g. "
                               "http://gpu-box:8080 (empty: start one on this machine)")
    token: StringProperty(name="Token", subtype="PASSWORD", description="The remote server's API token")
    token_file: StringProperty(name="Token file", subtype="FILE_PATH",
                               description="A file whose first line is the token (instead of Token)")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "binary")
        layout.prop(self, "server_url")
        col = layout.column()
        col.enabled = bool(self.server_url)
        col.prop(self, "token")
        col.prop(self, "token_file")


classes = (DRAGD3D_PG_handle, DRAGD3D_PG_settings, DRAGD3D_AP_preferences)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Object.dragd3d = PointerProperty(type=DRAGD3D_PG_settings)


def unregister():
    del bpy.types.Object.dragd3d
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
