"""The README's picture of the add-on: Blender with a window (under Xvfb here), the elephant with a
handle dragged live by its empty, the DragD3D tab of the sidebar showing the running job. Every
step is the add-on's own code on Blender's own event loop (its timers, not a test's loop).

    xvfb-run -s "-screen 0 1500x900x24" blender --factory-startup -p 0 0 1500 900 \\
        --enable-event-simulate --python tests/blender/screenshot.py -- \\
        --zip build/blender/dragd3d_blender.zip --binary build/app/dragd3d \\
        --data data/cgal/meshes --out docs/images/blender.png

(BLENDER_USER_SCRIPTS and BLENDER_USER_CONFIG pointed at a temporary folder keep the install out of
the user's own Blender.)
"""

import math
import os
import sys
import time

import bpy
from mathutils import Euler, Vector

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from blender_scene import add_mesh_object, clear_objects, install_addon  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:]
ARGS = dict(zip(argv[0::2], argv[1::2]))


def view3d():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                region = next(r for r in area.regions if r.type == "WINDOW")
                ui = next(r for r in area.regions if r.type == "UI")
                return window, area, region, ui
    raise RuntimeError("no 3D view")


state = {"step": 0, "t0": 0.0}


def setup():
    install_addon(ARGS["--zip"], ARGS["--binary"])
    clear_objects()
    obj = add_mesh_object("elephant", os.path.join(ARGS["--data"], "elephant.off"))
    mesh = obj.data
    obj.rotation_euler = (math.radians(90), 0, 0)  # the OFF file's y up -> Blender's z up
    bpy.context.view_layer.update()
    n = len(mesh.vertices)
    tip = max(range(n), key=lambda i: mesh.vertices[i].co.x)
    p = mesh.vertices[tip].co.copy()
    d = max(obj.dimensions)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    for v in mesh.vertices:
        v.select = (v.co - p).length < 0.3 * d
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.dragd3d.group_from_selection(which="region")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    mesh.vertices[tip].select = True
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.dragd3d.add_handles()
    bpy.ops.object.mode_set(mode="OBJECT")
    obj.dragd3d.prior = "none"
    # The mesh as it was, as a wireframe beside the edit.
    ghost = bpy.data.objects.new("elephant (before)", mesh.copy())
    ghost.matrix_world = obj.matrix_world
    ghost.display_type = "WIRE"
    ghost.hide_select = True
    bpy.context.scene.collection.objects.link(ghost)
    state.update(obj=obj, d=d, empty=obj.dragd3d.handles[0].empty)
    state["start"] = state["empty"].location.copy()
    window, area, region, ui = view3d()
    space = area.spaces.active
    space.show_region_ui = True
    space.overlay.show_floor = True
    space.shading.color_type = "OBJECT"
    obj.color = (0.75, 0.72, 0.68, 1.0)
    for o in bpy.context.view_layer.objects:
        o.select_set(o == obj)
    r3d = space.region_3d
    r3d.view_perspective = "PERSP"
    r3d.view_rotation = Euler((math.radians(75), 0.0, math.radians(35))).to_quaternion()
    with bpy.context.temp_override(window=window, area=area, region=region):
        bpy.ops.view3d.view_selected()
    r3d.view_distance *= 1.15


def tick():
    step = state["step"]
    window, area, region, ui = view3d()
    if step == 0:
        window.event_simulate(type="ESC", value="PRESS", x=window.width // 2, y=window.height // 2)  # the splash
        window.event_simulate(type="ESC", value="RELEASE", x=window.width // 2, y=window.height // 2)
        setup()
    elif step == 1:
        # A click on the sidebar's fourth tab (Item, Tool, View, DragD3D): the tab strip is the
        # region's right edge, each tab about 60 pixels tall from the region's top.
        x = ui.x + ui.width - 10
        y = ui.y + ui.height - 170
        window.event_simulate(type="MOUSEMOVE", value="NOTHING", x=x, y=y)
        window.event_simulate(type="LEFTMOUSE", value="PRESS", x=x, y=y)
        window.event_simulate(type="LEFTMOUSE", value="RELEASE", x=x, y=y)
        window.event_simulate(type="MOUSEMOVE", value="NOTHING", x=region.x + 50, y=region.y + 50)
    elif step in (2, 3):
        pass
    elif step == 4:
        bpy.ops.dragd3d.run(live=True)
        state["t0"] = time.monotonic()
    elif step < 200:
        t = time.monotonic() - state["t0"]
        d = state["d"]
        if t >= 2.0 and "final_t" not in state:
            state["final_t"] = time.monotonic()  # before any tick of the add-on sees the last move
        state["empty"].location = state["start"] + Vector((0.0, -0.10 * d, 0.25 * d)) * min(t / 2.0, 1.0)
        # Once the empty is at its last position, wait for the mesh to show it: the last target
        # posted and a frame from after it in the shape key (software GL under load can make the
        # event loop slow, so this waits on the add-on's state, not on a clock).
        from dragd3d_blender import session
        s = session.sessions.get(state["obj"].name)
        done = False
        if s is not None and "final_t" in state:
            posted = [it for (tp, it) in s.target_times if tp >= state["final_t"]]
            done = bool(posted) and s.applied_iteration > posted[0] + 50
        if done or t > 60:
            with bpy.context.temp_override(window=window, area=area):
                bpy.ops.screen.screenshot_area(filepath=ARGS["--out"])
            print("SCREENSHOT", ARGS["--out"], flush=True)
            state["step"] = 200
            return 0.05
    elif step == 200:
        bpy.ops.dragd3d.stop()
    elif step > 210:
        bpy.ops.wm.quit_blender()
        return None
    state["step"] += 1
    return 0.05


bpy.app.timers.register(tick, first_interval=1.0)
