"""The add-on in Blender with a window (under Xvfb), on Blender's own event loop: the timers the
add-on registers drive a live job (not a test's loop, as in addon_test.py), an empty moved by a
timer is followed, and a server killed during the run ends in a report shown as a popup and in the
status bar, the mesh as it was. Run by run_blender_test.py --window; passes when it prints
"BLENDER TEST PASSED: ui".
"""

import os
import sys
import time

import bpy
from mathutils import Vector

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from blender_scene import add_mesh_object, clear_objects, install_addon  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:]
ARGS = dict(zip(argv[0::2], argv[1::2]))
DEADLINE = time.monotonic() + float(ARGS.get("--limit", "240"))


def fail(message):
    print(f"FAIL: {message}", flush=True)
    bpy.ops.wm.quit_blender()


state = {"step": "setup"}


def setup():
    w = bpy.context.window_manager.windows[0]
    w.event_simulate(type="ESC", value="PRESS", x=w.width // 2, y=w.height // 2)  # the splash
    w.event_simulate(type="ESC", value="RELEASE", x=w.width // 2, y=w.height // 2)
    install_addon(ARGS["--zip"], ARGS["--binary"])
    clear_objects()
    obj = add_mesh_object("elephant", os.path.join(ARGS["--data"], "elephant.off"))
    mesh = obj.data
    n = len(mesh.vertices)
    tip = max(range(n), key=lambda i: mesh.vertices[i].co.x)
    p = mesh.vertices[tip].co.copy()
    d = max(obj.dimensions)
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
    state.update(obj=obj, tip=tip, d=d, empty=obj.dragd3d.handles[0].empty)
    state["basis"] = [tuple(v.co) for v in mesh.vertices]
    bpy.ops.dragd3d.run(live=True)


def key_point(obj, tip):
    keys = obj.data.shape_keys
    k = keys.key_blocks.get("DragD3D") if keys else None
    return Vector(k.data[tip].co) if k else None


def tick():
    from_step = state["step"]
    if time.monotonic() > DEADLINE:
        fail(f"ran past the limit at step {from_step}")
        return None
    if from_step == "setup":
        setup()
        state["step"] = "started"
        return 0.1
    from dragd3d_blender import session
    obj, tip, d = state["obj"], state["tip"], state["d"]
    s = session.sessions.get(obj.name)
    if s.finished and from_step != "killed":
        fail(f"the job ended early: {s.status} {s.error}")
        return None
    if from_step == "started" and s.iteration > 20:
        state["job"] = s.job_id
        state["target"] = state["empty"].location + Vector((0.0, 0.05 * d, 0.08 * d))
        state["empty"].location = state["target"]  # the timers must see the move and post it
        state["step"] = "moved"
    elif from_step == "moved":
        q = key_point(obj, tip)
        if q is not None and (obj.matrix_world @ q - state["target"]).length < 0.01 * d:
            if s.job_id != state["job"]:
                fail("the job changed")
                return None
            print(f"[ui_test] live job {s.job_id} followed the empty: iteration {s.iteration}", flush=True)
            state["pid"] = s.server.process.pid
            s.server.process.kill()
            state["step"] = "killed"
    elif from_step == "killed" and s.finished:
        expected = f"the dragd3d server (pid {state['pid']}) exited during the run (killed by signal 9)"
        if s.status != "failed" or expected not in s.error:
            fail(f"after the kill: {s.status} {s.error!r}")
            return None
        if session.last_error["message"] != s.error:
            fail("the status bar does not show the error")
            return None
        keys = obj.data.shape_keys
        if (keys is not None and "DragD3D" in keys.key_blocks) or [tuple(v.co) for v in obj.data.vertices] != state["basis"]:
            fail("the mesh changed")
            return None
        if ARGS.get("--screenshot"):
            w = bpy.context.window_manager.windows[0]
            with bpy.context.temp_override(window=w):
                bpy.ops.screen.screenshot(filepath=ARGS["--screenshot"])
        print(f"[ui_test] report: {s.error}", flush=True)
        print("BLENDER TEST PASSED: ui", flush=True)
        bpy.ops.wm.quit_blender()
        return None
    return 0.1


bpy.app.timers.register(tick, first_interval=1.0)
