"""DragD3D for Blender: drag handles in the viewport (empties as their targets) and the mesh
follows, the result kept as the shape key "DragD3D". A client of ``dragd3d serve``'s HTTP API only
(docs/serve.md): it starts a local server, or talks to a remote one with a token (docs/blender.md).
"""

bl_info = {
    "name": "DragD3D",
    "author": "dragd3d",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > DragD3D",
    "description": "Drag handles and the mesh follows: Jacobian-field editing with rigidity control and a "
                   "diffusion prior, run by dragd3d serve",
    "doc_url": "https://github.com/dragd3d/dragd3d/blob/main/docs/blender.md",
    "category": "Mesh",
}

if "bpy" in locals():
    import importlib
    for _m in (client, mesh_data, session, props, api, operators, ui):  # noqa: F821 (reload)
        importlib.reload(_m)

import bpy  # noqa: E402

from . import client, mesh_data, session, props, api, operators, ui  # noqa: E402

_modules = (props, operators, ui)


def register():
    for m in _modules:
        m.register()


def unregister():
    for s in list(session.sessions.values()):
        if not s.finished:
            s.stop()
            s.finished = True
    session.sessions.clear()
    session.stop_local_server()
    for m in reversed(_modules):
        m.unregister()
