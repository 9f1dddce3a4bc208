"""The DragD3D add-on in headless Blender (run by run_blender_test.py, one case per process).

Cases:
  edit      the elephant (handles through the operators, a region vertex group), a quad mesh
            (through the API) and an object with a non-identity transform: the shape key against
            `dragd3d edit` of the spec that export_spec wrote, vertices outside the region bit-equal
            to the basis, the basis unchanged, Apply then undo
  live      Live: an empty moved while the job runs; the same job follows it
  errors    no binary, a server that dies during a run, an empty vertex group, a handle outside the
            region, a bad field: each a report with a one-line message, the mesh unchanged
  bench     latency (empty moved -> the mesh shows it) and frames applied per second, 20k faces
  network   a server that never answers and one frozen (SIGSTOP) during a live job: the Run and the
            Stop return at once, no tick holds the main thread, the failure reported within the
            stream's timeout, the mesh as it was (issue 36 row 3)
  scripting api.edit_object from Edit Mode with the panel's defaults, and its timeout (rows 2, 4)
  upload    the mesh as binary PLY, sent once for several runs; a mesh over --max-upload reported
            with the object, the size, the limit and the option (row 1)
  messages  a zero-area triangle of an n-gon named as Blender's face; a NaN target (rows 5, 8)
  result    a result far from its targets flagged; iterations counted from 1; the flipped faces
            shown, as many as `dragd3d metrics` counts (row 7, issue 35)
  orphan    Blender killed (SIGKILL) during a job: run_blender_test.py checks that the local server
            and its folder are gone (row 6)
  dense     Suzanne at subdivision level 5 (~1M triangles): click to first iteration and the longest
            main-loop gap (BENCHMARKS.md "Blender add-on latency")

Background Blender runs no event loop, so timers never fire: the cases drive the session's
tick() (the very function the add-on's timer calls) in a loop.
"""

import json
import math
import os
import signal
import socket
import statistics
import struct
import subprocess
import sys
import time
from array import array

import bpy
from mathutils import Matrix, Vector

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from blender_scene import add_mesh_object, install_addon  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:]
ARGS = dict(zip(argv[0::2], argv[1::2]))
OUT = ARGS["--out"]
DATA = ARGS["--data"]
BINARY = ARGS["--binary"]


def log(*a):
    print("[addon_test]", *a, flush=True)


def check(cond, message):
    if not cond:
        raise AssertionError(message)


# -- set-up -------------------------------------------------------------------------------------
def enable_addon():
    install_addon(ARGS["--zip"], BINARY)
    prefs = bpy.context.preferences.addons["dragd3d_blender"].preferences
    # A window's undo stack starts with the loaded file's step; background Blender's starts empty.
    bpy.ops.ed.undo_push(message="DragD3D test: start")
    import dragd3d_blender
    check(os.path.realpath(dragd3d_blender.__file__).startswith(os.path.realpath(os.environ["BLENDER_USER_SCRIPTS"])),
          f"the add-on was not loaded from the installed zip: {dragd3d_blender.__file__}")
    return prefs


def make_object(name, off, matrix=None):
    return add_mesh_object(name, os.path.join(DATA, off), matrix)


def coords(seq):
    a = array("f", [0.0]) * (3 * len(seq))
    seq.foreach_get("co", a)
    return a


def key_coords(obj, name="DragD3D"):
    keys = obj.data.shape_keys
    check(keys is not None and name in keys.key_blocks, f"{obj.name}: no {name} shape key")
    return coords(keys.key_blocks[name].data)


def basis_coords(obj):
    keys = obj.data.shape_keys
    return coords(keys.reference_key.data) if keys else coords(obj.data.vertices)


def diag(a):
    lo = [min(a[c::3]) for c in range(3)]
    hi = [max(a[c::3]) for c in range(3)]
    return math.dist(lo, hi)


def select_only(obj, verts):
    bpy.ops.object.mode_set(mode="OBJECT")
    for v in obj.data.vertices:
        v.select = False
    for e in obj.data.edges:
        e.select = False
    for p in obj.data.polygons:
        p.select = False
    for i in verts:
        obj.data.vertices[i].select = True
    bpy.ops.object.mode_set(mode="EDIT")


def drive(s, until, timeout=120.0, gaps=None):
    """Calls the session's tick() (the timer's function) until `until()` or the session ends.
    `gaps`: a list that gets each tick's duration (what the tick holds Blender's main loop)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if until():
            return True
        t0 = time.monotonic()
        delay = s.tick()
        if gaps is not None:
            gaps.append(time.monotonic() - t0)
        if delay is None:
            return until()
        time.sleep(delay)
    return False


def start_remote(name, *extra):
    """A `dragd3d serve` of the test's own on loopback, with a token file: (process, url, root,
    token file)."""
    token_file = os.path.join(OUT, name + ".token")
    with open(token_file, "w") as f:
        f.write("remote-test-token-0123456789\n")
    os.chmod(token_file, 0o600)
    root = os.path.join(OUT, name + "_root")
    os.makedirs(root, exist_ok=True)
    p = subprocess.Popen([BINARY, "serve", "--root", root, "--port", "0", "--token-file", token_file, *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    line = p.stdout.readline().decode()
    url = line.split()[2].rstrip("/")
    check(url.startswith("http://127.0.0.1:"), f"the remote server printed {line!r}")
    return p, url, root, token_file


def timed(op, *args, **kw):
    """Seconds `op` held the main thread."""
    t0 = time.monotonic()
    op(*args, **kw)
    return time.monotonic() - t0


def read_obj_vertices(path):
    out = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                out.extend(float(w) for w in line.split()[1:4])
    return out


def f32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def cli_edit(spec_path, name):
    out = os.path.join(OUT, name + "-cli")
    p = subprocess.run([BINARY, "edit", spec_path, "--out", out], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    check(p.returncode == 0, f"dragd3d edit {spec_path}: {p.stdout.decode(errors='replace')}")
    mesh = os.path.join(out, os.path.basename(json.load(open(spec_path))["mesh"]))
    return read_obj_vertices(mesh)


def check_against_cli(obj, result_session, spec_path, name, basis_before):
    """The shape key == `dragd3d edit` of the exported spec (float32 rounding); outside the region
    bit-equal to the basis; the basis unchanged."""
    key = key_coords(obj)
    cli = cli_edit(spec_path, name)
    check(len(cli) == len(key), f"{name}: the CLI wrote {len(cli) // 3} vertices, the key has {len(key) // 3}")
    worst = 0.0
    for k, c in zip(key, cli):
        ulp = max(abs(f32(c)), 1e-30) * 2.0 ** -23
        worst = max(worst, abs(k - f32(c)) / ulp)
    check(worst <= 1.0, f"{name}: the shape key differs from dragd3d edit by {worst:.1f} float32 ulp")
    roi = set(result_session.roi)
    basis = basis_coords(obj)
    check(bytes(basis) == bytes(basis_before), f"{name}: the basis changed")
    outside = [i for i in range(len(obj.data.vertices)) if i not in roi]
    for i in outside:
        check(bytes(key[3 * i:3 * i + 3]) == bytes(basis[3 * i:3 * i + 3]),
              f"{name}: vertex {i} is outside the region but moved")
    moved = max(abs(a - b) for a, b in zip(key, basis))
    check(moved > 1e-4 * diag(basis), f"{name}: nothing moved")
    log(f"{name}: key == dragd3d edit within {worst:.2f} ulp; {len(outside)} vertices outside the region unmoved")
    return key


def apply_then_undo(obj, key):
    name = obj.name
    basis_before = basis_coords(obj)
    # The finished run pushed its own undo step ("DragD3D edit"); Apply, run as a button runs it
    # (Python's bpy.ops pushes no undo step unless asked: the third argument), is one step more.
    bpy.ops.dragd3d.apply("EXEC_DEFAULT", True)
    obj = bpy.data.objects[name]
    check(obj.data.shape_keys is None or "DragD3D" not in obj.data.shape_keys.key_blocks, "Apply left the key")
    check(bytes(coords(obj.data.vertices)) == bytes(key), "Apply: the mesh is not the shape key's")
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    check(bytes(key_coords(obj)) == bytes(key), "undo of Apply: the DragD3D key is not back")
    check(bytes(basis_coords(obj)) == bytes(basis_before), "undo of Apply: the basis is not back")
    log(f"{name}: Apply then undo restores the key and the basis")
    return obj


# -- cases --------------------------------------------------------------------------------------
def trunk_setup(obj, radius=0.3):
    """The elephant's trunk tip (lowest-y... the vertex farthest along +x) as a handle, and a region
    group around it, through the operators."""
    from dragd3d_blender import mesh_data
    base = mesh_data.base_positions(obj.data)
    n = len(obj.data.vertices)
    tip = max(range(n), key=lambda i: base[3 * i])
    p = Vector(base[3 * tip:3 * tip + 3])
    d = diag(base)
    region = [i for i in range(n) if (Vector(base[3 * i:3 * i + 3]) - p).length < radius * d]
    select_only(obj, region)
    bpy.ops.dragd3d.group_from_selection(which="region")
    select_only(obj, [tip])
    bpy.ops.dragd3d.add_handles()
    bpy.ops.object.mode_set(mode="OBJECT")
    check(len(obj.dragd3d.handles) == 1 and obj.dragd3d.handles[0].vertex == tip, "Add Handles did not add the tip")
    empty = obj.dragd3d.handles[0].empty
    check(empty is not None and empty.name == f"{obj.name}.v{tip}", "the handle's empty is missing or misnamed")
    world = obj.matrix_world @ p
    check((empty.matrix_world.translation - world).length < 1e-5 * d, "the empty is not at the vertex")
    return tip, region, empty, d


def arap_trunk():
    """A second elephant, "elephant_arap", with a "trunk" vertex group around the trunk's tip and a
    target that ARAP folds one face to reach: (object, tip, target, diagonal, basis)."""
    a = make_object("elephant_arap", "elephant.off")
    ab = basis_coords(a)
    ad = diag(ab)
    tip = max(range(len(a.data.vertices)), key=lambda i: ab[3 * i])
    g = a.vertex_groups.new(name="trunk")
    pa = Vector(ab[3 * tip:3 * tip + 3])
    g.add([i for i in range(len(a.data.vertices)) if (Vector(ab[3 * i:3 * i + 3]) - pa).length < 0.3 * ad], 1.0, "REPLACE")
    return a, tip, tuple(pa + Vector((0.0, 0.08 * ad, 0.05 * ad))), ad, ab


def case_edit():
    enable_addon()
    from dragd3d_blender import api, session

    # 1. The elephant, through the operators.
    obj = make_object("elephant", "elephant.off")
    tip, region, empty, d = trunk_setup(obj)
    st = obj.dragd3d
    st.iterations, st.prior = 150, "none"
    empty.location = empty.location + Vector((0.0, 0.08 * d, 0.05 * d))
    bpy.context.view_layer.update()
    basis_before = basis_coords(obj)
    bpy.ops.dragd3d.run()
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.finished), "the elephant's edit did not finish")
    check(s.status == "done" and not s.error, f"elephant: {s.status} {s.error}")
    check(s.frames_applied >= 1, "no frame applied")
    spec_path = os.path.join(OUT, "elephant", "edit.json")
    api.export_spec(obj, spec_path)
    spec = json.load(open(spec_path))
    check(spec["region"] == {"vertices": sorted(region)}, "the exported region is not the vertex group")
    check(spec["handles"][0]["vertex"] == tip, "the exported handle is not the tip")
    key = check_against_cli(obj, s, spec_path, "elephant", basis_before)
    t = Vector(spec["handles"][0]["target"])
    got = Vector(key[3 * tip:3 * tip + 3])
    check((got - t).length < 0.01 * d, f"elephant: the handle ended {(got - t).length / d:.2%} of the diagonal from its target")
    obj = apply_then_undo(obj, key)

    # 2. A quad mesh, through the API: triangulated for the server, mapped back per vertex.
    q = make_object("torus_quad", "torus_quad.off")
    check(all(len(p.vertices) == 4 for p in q.data.polygons), "torus_quad is not all quads")
    qb = basis_coords(q)
    qd = diag(qb)
    handles = [(0, tuple(Vector(qb[0:3]) + Vector((0.0, 0.0, 0.15 * qd))))]
    settings = dict(iterations=120, prior="none")
    r = api.edit_object(q, handles=handles, **settings)
    check(r.status == "done" and r.summary is not None and r.shape_key is not None, f"torus_quad: {r.status} {r.error}")
    check(len(r.shape_key.data) == len(q.data.vertices), "the key does not cover every vertex")
    check(all(len(p.vertices) == 4 for p in q.data.polygons), "the quads were changed")
    spec_path = os.path.join(OUT, "torus_quad", "edit.json")
    api.export_spec(q, spec_path, handles=handles, **settings)
    check_against_cli(q, r.session, spec_path, "torus_quad", qb)

    # 2b. N-gons (hexagons and quads), through the API.
    pm = make_object("corner_poly", "corner_poly.off")
    check(max(len(p.vertices) for p in pm.data.polygons) == 6, "corner_poly.off has no hexagons")
    pb = basis_coords(pm)
    pd = diag(pb)
    handles = [(0, tuple(Vector(pb[0:3]) + Vector((0.05 * pd, 0.0, 0.1 * pd))))]
    r = api.edit_object(pm, handles=handles, **settings)
    check(r.status == "done", f"corner_poly: {r.status} {r.error}")
    spec_path = os.path.join(OUT, "corner_poly", "edit.json")
    api.export_spec(pm, spec_path, handles=handles, **settings)
    check_against_cli(pm, r.session, spec_path, "corner_poly", pb)

    # 2c. ARAP beside it: the same handle and region on the elephant, through the API.
    a, tip_a, target, ad, ab = arap_trunk()
    r = api.edit_object(a, handles=[(tip_a, target)], region_group="trunk", method="arap")
    check(r.status == "done" and r.shape_key is not None, f"ARAP: {r.status} {r.error}")
    got = Vector(key_coords(a)[3 * tip_a:3 * tip_a + 3])
    check((got - Vector(target)).length < 0.01 * ad, f"ARAP: the handle ended {(got - Vector(target)).length / ad:.2%} of the diagonal away")
    check(bytes(basis_coords(a)) == bytes(ab), "ARAP: the basis changed")
    log("ARAP: done, the handle on its target")

    # 3. An object with a non-identity transform and a modifier: targets in object space, the
    # base mesh (not the evaluated one) edited.
    m = Matrix.Translation((2.0, -1.0, 0.5)) @ Matrix.Rotation(0.7, 4, Vector((0.3, 1.0, 0.2)).normalized()) @ Matrix.Diagonal((1.5, 0.8, 1.2, 1.0))
    t_obj = make_object("elephant_moved", "elephant.off", m)
    t_obj.modifiers.new("subdivision", "SUBSURF").levels = 1
    # Coordinates with every float32 digit in use (CGAL's files have six), so that "unmoved
    # vertices bit-equal to the basis" also checks that the mesh reaches the server exactly.
    t_obj.data.transform(Matrix.Rotation(0.3, 4, "Z"))
    t_obj.data.update()
    tip, region, empty, d = trunk_setup(t_obj)
    t_obj.dragd3d.iterations, t_obj.dragd3d.prior = 150, "none"
    world_target = empty.matrix_world.translation + Vector((0.0, 0.0, 0.1 * d))
    empty.location = world_target
    bpy.context.view_layer.update()
    basis_before = basis_coords(t_obj)
    bpy.ops.dragd3d.run()
    s = session.sessions[t_obj.name]
    check(drive(s, lambda: s.finished), "the moved elephant's edit did not finish")
    check(s.status == "done", f"elephant_moved: {s.status} {s.error}")
    spec_path = os.path.join(OUT, "elephant_moved", "edit.json")
    spec = api.export_spec(t_obj, spec_path)
    check(len(read_obj_vertices(os.path.join(OUT, "elephant_moved", "edit.obj"))) == 3 * len(t_obj.data.vertices),
          "the exported mesh is not the base mesh")
    local = m.inverted() @ world_target
    check((Vector(spec["handles"][0]["target"]) - local).length < 1e-6 * d, "the target is not the empty in object space")
    key = check_against_cli(t_obj, s, spec_path, "elephant_moved", basis_before)
    got = t_obj.matrix_world @ Vector(key[3 * tip:3 * tip + 3])
    check((got - world_target).length < 0.01 * d * 1.5, "the moved elephant's handle missed the empty")
    apply_then_undo(t_obj, key)


def case_live():
    enable_addon()
    from dragd3d_blender import session
    obj = make_object("elephant", "elephant.off")
    tip, region, empty, d = trunk_setup(obj)
    obj.dragd3d.prior = "none"
    empty.location = empty.location + Vector((0.0, 0.05 * d, 0.0))
    bpy.context.view_layer.update()
    bpy.ops.dragd3d.run(live=True)
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.iteration >= 30, 60), f"live: the job did not get going ({s.status} {s.error})")
    job = s.job_id
    it0 = s.iteration
    frames0 = s.frames_applied
    target_world = empty.matrix_world.translation + Vector((0.0, -0.1 * d, 0.08 * d))
    empty.location = target_world
    bpy.context.view_layer.update()
    local = obj.matrix_world.inverted() @ target_world

    def reached():
        if s.frames_applied == frames0:
            return False
        key = key_coords(obj)
        return (Vector(key[3 * tip:3 * tip + 3]) - local).length < 0.01 * d

    check(drive(s, reached, 90), f"live: the handle did not reach the new target ({s.status} {s.error})")
    check(not s.finished and s.job_id == job, "live: the job changed")
    status = s.conn.status(job)
    check(status["id"] == job and status["status"] == "running", f"live: the server's job is {status['status']}")
    check(status["iteration"] > it0, "live: the iteration did not grow")
    check((Vector(status["targets"][0]) - local).length < 1e-6 * d, "live: the server's target is not the empty's")
    sched = status["target_schedule"]
    check(sched and (Vector(sched[-1]["targets"][0]) - local).length < 1e-6 * d and sched[-1]["iteration"] >= it0,
          f"live: the move is not in the job's target schedule: {sched}")
    it1 = status["iteration"]
    drive(s, lambda: s.iteration > it1 + 5, 30)
    bpy.ops.dragd3d.stop()
    check(drive(s, lambda: s.finished, 30), "live: Stop did not end the job")
    check(s.status == "stopped", f"live: ended as {s.status} {s.error}")
    log(f"live: job {job} followed the empty (iterations {it0} -> {s.iteration}, {s.frames_applied} frames applied)")


def expect_report(op, needle, **kw):
    """Runs an operator that must fail with a report (bpy.ops raises it as RuntimeError in the
    background) naming `needle`, in one line, with no traceback."""
    try:
        op(**kw)
    except RuntimeError as e:
        text = str(e)
        check("Traceback" not in text, f"a traceback instead of a report: {text}")
        check(needle in text, f"the report {text!r} does not say {needle!r}")
        check(len(text.strip().splitlines()) == 1, f"the report is not one line: {text!r}")
        log(f"report: {text.strip()}")
        return text
    raise AssertionError(f"no report for {needle!r}")


def no_key_and_mesh(obj, basis):
    """The mesh as it was: no DragD3D key, the vertices bit-equal to `basis`."""
    keys = obj.data.shape_keys
    check(keys is None or "DragD3D" not in keys.key_blocks, f"{obj.name}: a DragD3D key was left behind")
    check(bytes(coords(obj.data.vertices)) == bytes(basis), f"{obj.name}: the mesh changed")


def elephant_with_handle():
    """The elephant with its trunk tip as a handle and a region group around it, geometry only:
    (object, tip, region, empty, diagonal, basis)."""
    obj = make_object("elephant", "elephant.off")
    tip, region, empty, d = trunk_setup(obj)
    obj.dragd3d.prior = "none"
    return obj, tip, region, empty, d, basis_coords(obj)


def case_errors():
    prefs = enable_addon()
    from dragd3d_blender import api, session
    from dragd3d_blender.client import DragD3DError
    obj, tip, region, empty, d, basis = elephant_with_handle()

    def unchanged():
        no_key_and_mesh(obj, basis)

    # No binary: nothing in the preferences, none on PATH.
    session.stop_local_server()
    prefs.binary = ""
    path = os.environ["PATH"]
    os.environ["PATH"] = os.pathsep.join(p for p in path.split(os.pathsep) if not os.path.exists(os.path.join(p, "dragd3d")))
    expect_report(bpy.ops.dragd3d.run, "no dragd3d binary")
    prefs.binary = os.path.join(OUT, "missing", "dragd3d")
    expect_report(bpy.ops.dragd3d.run, "not an executable file")
    # No preference, dragd3d on PATH: that one.
    prefs.binary = ""
    os.environ["PATH"] = os.path.dirname(BINARY) + os.pathsep + os.environ["PATH"]
    obj.dragd3d.iterations = 10
    bpy.ops.dragd3d.run()
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.finished) and s.status == "done", f"dragd3d from PATH: {s.status} {s.error}")
    check(os.path.samefile(s.server.binary, BINARY), f"the server ran {s.server.binary}")
    bpy.ops.dragd3d.revert("EXEC_DEFAULT", True)
    session.stop_local_server()
    os.environ["PATH"] = path
    prefs.binary = BINARY
    unchanged()

    # An empty vertex group, and a handle outside the region.
    obj.vertex_groups.new(name="nothing")
    obj.dragd3d.region_group = "nothing"
    expect_report(bpy.ops.dragd3d.run, "is empty")
    obj.dragd3d.region_group = "DragD3D region"
    obj.dragd3d.rigid_group = "nothing"
    expect_report(bpy.ops.dragd3d.run, "is empty")
    obj.dragd3d.rigid_group = ""
    far = [i for i in range(len(obj.data.vertices)) if i not in set(region)][0]
    obj.dragd3d.handles[0].vertex = far
    expect_report(bpy.ops.dragd3d.run, "outside the region")
    obj.dragd3d.handles[0].vertex = tip
    unchanged()

    # The server's own one-line message for what only it checks.
    obj.dragd3d.mode = "rotation"
    try:
        api.edit_object(obj, handles=[(tip, (0.0, 0.0, 0.0))], iterations=10, prior="none", weights={"user": -1})
        raise AssertionError("a negative weight was accepted")
    except DragD3DError as e:
        check(str(e) == "elephant: weights.user = -1 must be >= 0", f"not the server's message: {e}")
        log(f"server message: {e}")
    unchanged()

    # A "remote" server (the URL in the preferences) with a token: the right one works, a wrong one
    # is the server's 401 message as a report.
    remote, url, root, token_file = start_remote("remote")
    try:
        prefs.server_url = url
        prefs.token = "wrong-token-wrong-token"
        # The network part of a start runs on a thread: its failure is reported by the timer.
        bpy.ops.dragd3d.run()
        s = session.sessions[obj.name]
        check(drive(s, lambda: s.finished), "the run with a wrong token did not end")
        check(s.status == "failed" and s.error.startswith("elephant: wrong token: "), f"wrong token: {s.status} {s.error!r}")
        check(session.report_log[-1] == ("ERROR", s.error), "the wrong token was not reported")
        log(f"report: {s.error}")
        unchanged()
        prefs.token = ""
        prefs.token_file = token_file
        obj.dragd3d.iterations = 30
        bpy.ops.dragd3d.run()
        s = session.sessions[obj.name]
        check(drive(s, lambda: s.finished), "the remote run did not finish")
        check(s.server is None and s.conn.url == url, "the run did not go to the configured server")
        check(s.status == "done", f"remote: {s.status} {s.error}")
        uploaded = os.listdir(os.path.join(root, "uploads"))
        check(uploaded == ["elephant.ply"] or sorted(uploaded) == [".incoming", "elephant.ply"], f"uploads: {uploaded}")
        log(f"remote server {url} with a token: job {s.job_id} done")
        # The mesh went once; a server that lost it gets it again.
        os.remove(os.path.join(root, "uploads", "elephant.ply"))
        bpy.ops.dragd3d.run()
        s = session.sessions[obj.name]
        check(drive(s, lambda: s.finished) and s.status == "done", f"remote rerun: {s.status} {s.error}")
        check(os.path.isfile(os.path.join(root, s.spec["mesh"])), f"remote rerun: {s.spec['mesh']} was not sent again")
        bpy.ops.dragd3d.revert("EXEC_DEFAULT", True)
        unchanged()
    finally:
        remote.terminate()
        remote.wait()
        prefs.server_url = ""
        prefs.token_file = ""

    # The server dies during a run: a report that names it, the mesh as it was.
    obj.dragd3d.iterations = 1_000_000
    bpy.ops.dragd3d.run()
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.frames_applied >= 2, 60), f"no frames before the kill ({s.status} {s.error})")
    pid = s.server.process.pid
    s.server.process.kill()
    check(drive(s, lambda: s.finished, 30), "the session did not notice the server's death")
    check(s.status == "failed", f"after the kill: {s.status}")
    check(f"the dragd3d server (pid {pid}) exited during the run (killed by signal 9)" in s.error, f"the report: {s.error!r}")
    check(session.report_log and session.report_log[-1] == ("ERROR", s.error), "the death was not reported")
    log(f"report: {s.error}")
    unchanged()
    # The next run starts a fresh server.
    obj.dragd3d.iterations = 20
    bpy.ops.dragd3d.run()
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.finished), "the run after the kill did not finish")
    check(s.status == "done" and s.server.process.pid != pid, f"no fresh server: {s.status} {s.error}")


def case_bench():
    """Latency (an empty moved -> the mesh in Blender shows that target's effect) and frames applied
    per second while live, on the 20k-face mesh of the browser editor's benchmark
    (ChineseDragon-10kv.off); beside it, in the same run, the stream's own latency (the move -> the
    first frame with it received by the add-on's thread), which the editor's figure also measures."""
    enable_addon()
    from dragd3d_blender import session
    obj = make_object("dragon", "ChineseDragon-10kv.off")
    faces = len(obj.data.polygons)
    check(faces >= 19000, f"{faces} faces")
    tip, region, empty, d = trunk_setup(obj, 0.4)
    obj.dragd3d.prior = "none"
    bpy.ops.dragd3d.run(live=True)
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.iteration >= 10, 60), f"bench: no start ({s.error})")
    base = empty.matrix_world.translation.copy()
    lat, stream = [], []
    t_start = time.monotonic()
    f_start = s.frames_applied
    for k in range(40):
        empty.location = base + Vector((0.0, 0.03 * d * math.sin(0.5 * k), 0.03 * d * math.cos(0.5 * k)))
        bpy.context.view_layer.update()
        t0 = time.monotonic()

        def posted():
            with s._lock:
                return [it for (t, it) in s.target_times if t >= t0]

        # The mesh shows the move once a frame from an iteration after the target's is applied.
        check(drive(s, lambda: bool(posted()) and s.applied_iteration > posted()[0], 10), "bench: the move never showed")
        it = posted()[0]
        lat.append((min(t for (t, i) in s.frame_times if t >= t0 and i > it) - t0) * 1000.0)
        with s._lock:
            arrived = [t for (t, i) in s.frame_arrivals if t >= t0 and i > it]
        stream.append((arrived[0] - t0) * 1000.0)
    secs = time.monotonic() - t_start
    fps = (s.frames_applied - f_start) / secs
    bpy.ops.dragd3d.stop()
    drive(s, lambda: s.finished, 30)
    med = statistics.median(lat)
    roi_faces = sum(1 for p in obj.data.polygons if all(v in set(s.roi) for v in p.vertices))
    result = {"mesh": "ChineseDragon-10kv.off", "faces": faces, "roi_vertices": len(s.roi), "roi_faces": roi_faces,
              "moves": len(lat), "latency_ms_median": round(med, 1),
              "latency_ms_p90": round(sorted(lat)[int(0.9 * len(lat)) - 1], 1), "latency_ms_max": round(max(lat), 1),
              "stream_latency_ms_median": round(statistics.median(stream), 1),
              "frames_applied_per_s": round(fps, 1), "iterations": s.iteration}
    with open(os.path.join(OUT, "bench.json"), "w") as f:
        json.dump(result, f)
    log("bench:", json.dumps(result))
    check(med <= 100.0, f"median latency {med:.0f} ms > 100 ms")
    check(fps >= 20.0, f"{fps:.1f} frames applied per second < 20")


MAIN_THREAD_LIMIT_S = 0.5  # far below the 15-30 s these used to hold it, with room for a busy machine


def reported_unanswered(s, t0, held, gaps, what, obj, basis):
    """Drives `s` to its end: failed with "... (frozen or unreachable)" within the client's timeout
    of `t0` (the event stream's silence or a request's, whichever comes first), no call on the main
    thread (`held` by the button, then each tick) long, the mesh as it was."""
    from dragd3d_blender import client
    check(drive(s, lambda: s.finished, 3 * client.TIMEOUT, gaps), f"{what}: the run never ended")
    took = time.monotonic() - t0
    check(s.status == "failed" and f"{client.TIMEOUT:.0f} s" in s.error and "(frozen or unreachable)" in s.error
          and s.error.startswith(obj.name + ": "), f"{what}: {s.status} {s.error!r}")
    check(took < client.TIMEOUT + 5, f"{what}: reported after {took:.1f} s")
    check(max(held, *gaps) < MAIN_THREAD_LIMIT_S, f"{what}: the main thread was held {max(held, *gaps):.2f} s")
    no_key_and_mesh(obj, basis)
    log(f"{what}: reported after {took:.1f} s; the button held the main thread {held * 1000:.0f} ms, the longest "
        f"tick {max(gaps) * 1000:.0f} ms: {s.error}")


def case_network():
    prefs = enable_addon()
    from dragd3d_blender import session
    obj, tip, region, empty, d, basis = elephant_with_handle()

    # 1. A server that takes connections and never answers: a listening socket nobody serves.
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen(16)
    try:
        prefs.server_url = f"http://127.0.0.1:{silent.getsockname()[1]}"
        prefs.token = "silent-test-token-0123456789"
        t0 = time.monotonic()
        click = timed(bpy.ops.dragd3d.run)
        s = session.sessions[obj.name]
        reported_unanswered(s, t0, click, [], "silent server (Run)", obj, basis)
    finally:
        silent.close()
        prefs.token = ""

    # 2. A server frozen (SIGSTOP) during a live job, then Stop pressed and an empty moved.
    remote, url, root, token_file = start_remote("frozen")
    try:
        prefs.server_url, prefs.token_file = url, token_file
        bpy.ops.dragd3d.run(live=True)
        s = session.sessions[obj.name]
        check(drive(s, lambda: s.frames_applied >= 2, 60), f"frozen: the job did not get going ({s.status} {s.error})")
        os.kill(remote.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        empty.location = empty.location + Vector((0.0, 0.02 * d, 0.0))
        bpy.context.view_layer.update()
        gaps = []
        drive(s, lambda: False, 0.5, gaps)  # the move is posted to the frozen server
        stop = timed(bpy.ops.dragd3d.stop)
        reported_unanswered(s, t0, stop, gaps, "frozen server (Stop)", obj, basis)
    finally:
        os.kill(remote.pid, signal.SIGCONT)
        remote.terminate()
        remote.wait()
        prefs.server_url = prefs.token_file = ""


def case_scripting():
    enable_addon()
    from dragd3d_blender import api, mesh_data, session
    from dragd3d_blender.client import DragD3DError
    obj, tip, region, empty, d, basis = elephant_with_handle()
    target = tuple(Vector(basis[3 * tip:3 * tip + 3]) + Vector((0.0, 0.05 * d, 0.0)))
    # From Edit Mode, no settings: Object Mode as Run leaves it, and the panel's defaults.
    bpy.ops.object.mode_set(mode="EDIT")
    r = api.edit_object(obj, handles=[(tip, target)], region_group="DragD3D region", timeout=300)
    check(obj.mode == "OBJECT", f"edit_object left the object in {obj.mode}")
    check(r.status == "done" and r.shape_key is not None, f"from Edit Mode: {r.status} {r.error}")
    panel = mesh_data.settings_dict(make_object("fresh", "elephant.off"))
    bpy.context.view_layer.objects.active = obj
    for k, v in panel.items():
        check(r.session.spec.get(k) == v, f"edit_object's {k} = {r.session.spec.get(k)!r}, the panel's {v!r}")
    check(r.session.spec["prior"] == "none", "the default is not geometry only")
    check(r.session.iterations_done == panel["iterations"], f"{r.session.iterations_done} iterations counted")
    check(f"after {panel['iterations']} iterations" in session.report_log[-1][1], f"the report: {session.report_log[-1]}")
    log(f"from Edit Mode with the panel's defaults: {session.report_log[-1][1]}")
    bpy.ops.dragd3d.revert()
    no_key_and_mesh(obj, basis)
    # The timeout is honoured, even when the object sits in Edit Mode (the result held back).
    bpy.ops.object.mode_set(mode="EDIT")
    t0 = time.monotonic()
    try:
        api.edit_object(obj, handles=[(tip, target)], iterations=1_000_000, timeout=3)
        raise AssertionError("a job past its timeout returned")
    except DragD3DError as e:
        took = time.monotonic() - t0
        check("did not finish within timeout=3 s" in str(e) and str(e).startswith("elephant: "), f"timeout: {e}")
        check(took < 3 + 2, f"edit_object(timeout=3) returned after {took:.1f} s")
        log(f"timeout: after {took:.1f} s: {e}")
    no_key_and_mesh(obj, basis)


def case_upload():
    prefs = enable_addon()
    from dragd3d_blender import api
    from dragd3d_blender.client import DragD3DError
    remote, url, root, token_file = start_remote("upload", "--max-upload", "1")
    try:
        prefs.server_url, prefs.token_file = url, token_file
        obj, tip, region, empty, d, basis = elephant_with_handle()
        target = tuple(Vector(basis[3 * tip:3 * tip + 3]) + Vector((0.0, 0.05 * d, 0.0)))
        for _ in range(2):
            r = api.edit_object(obj, handles=[(tip, target)], region_group="DragD3D region", iterations=10)
            check(r.status == "done", f"upload: {r.status} {r.error}")
        uploaded = sorted(f for f in os.listdir(os.path.join(root, "uploads")) if not f.startswith("."))
        check(uploaded == ["elephant.ply"], f"two runs of one mesh uploaded {uploaded}")
        path = os.path.join(root, "uploads", "elephant.ply")
        with open(path, "rb") as f:
            head = f.read(200)
        check(head.startswith(b"ply\nformat binary_little_endian 1.0\n"), f"not binary PLY: {head[:60]!r}")
        obj.data.calc_loop_triangles()
        body = 12 * len(obj.data.vertices) + 13 * len(obj.data.loop_triangles)
        size = os.path.getsize(path)
        check(body < size < body + 400, f"elephant.ply is {size} bytes, the arrays {body}")
        log(f"the mesh went once, as binary PLY of {size} bytes")
        # Over --max-upload: the object, the size, the limit and the option.
        bpy.ops.mesh.primitive_grid_add(x_subdivisions=300, y_subdivisions=300, size=2)
        grid = bpy.context.active_object
        try:
            api.edit_object(grid, handles=[(0, (0.0, 0.0, 1.0))], iterations=10)
            raise AssertionError("a mesh over --max-upload was accepted")
        except DragD3DError as e:
            text = str(e)
            check(text.startswith("Grid: ") and "--max-upload" in text and "the limit is 1.0 MiB" in text
                  and "request body too large: 3." in text, f"over the limit: {text}")
            log(f"report: {text}")
        check(grid.data.shape_keys is None, "the grid got a key")
    finally:
        remote.terminate()
        remote.wait()
        prefs.server_url = prefs.token_file = ""


def ngon_grid():
    """A grid whose top row of quads is dissolved into one n-gon with collinear corners: Blender's
    triangulation of it has zero-area triangles. (object, the n-gon's index)"""
    import bmesh
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=5, y_subdivisions=5, size=2)
    obj = bpy.context.active_object
    obj.name = "dissolved"
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    top = max(v.co.y for v in bm.verts)
    ys = sorted({round(v.co.y, 5) for v in bm.verts})
    edges = [e for e in bm.edges if all(abs(v.co.x) < 0.99 for v in e.verts)
             and abs(e.verts[0].co.x - e.verts[1].co.x) < 1e-6 and min(v.co.y for v in e.verts) >= ys[-2] - 1e-4]
    check(edges and top > 0, "no edges to dissolve")
    bmesh.ops.dissolve_edges(bm, edges=edges, use_verts=False)
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.object.mode_set(mode="OBJECT")
    ngon = max(range(len(obj.data.polygons)), key=lambda i: len(obj.data.polygons[i].vertices))
    return obj, ngon


def case_messages():
    enable_addon()
    import re
    from dragd3d_blender import api
    from dragd3d_blender.client import DragD3DError
    obj, ngon = ngon_grid()
    obj.data.calc_loop_triangles()
    zero = [t.index for t in obj.data.loop_triangles if t.area < 1e-12]
    check(zero and all(obj.data.loop_triangles[t].polygon_index == ngon for t in zero), "no zero-area triangle in the n-gon")
    basis = basis_coords(obj)
    try:
        api.edit_object(obj, handles=[(0, (0.0, 0.0, 0.5))], iterations=10)
        raise AssertionError("a zero-area triangle was accepted")
    except DragD3DError as e:
        text = str(e)
        m = re.search(r"face (\d+) \(triangle (\d+) of its triangulation\)", text)
        check(text.startswith("dissolved: ") and m is not None and "Degenerate Dissolve" in text, f"zero area: {text}")
        check(int(m.group(1)) == ngon and int(m.group(2)) in zero and int(m.group(2)) != ngon,
              f"face {m.group(1)} / triangle {m.group(2)}: the n-gon is face {ngon}, its zero-area triangles {zero}")
        log(f"report: {text}")
    no_key_and_mesh(obj, basis)
    # A target that is not a point: said before anything is sent.
    try:
        api.edit_object(obj, handles=[(0, (float("nan"), 0.0, 0.5))], iterations=10)
        raise AssertionError("a NaN target was accepted")
    except DragD3DError as e:
        check("dissolved: the target of the handle at vertex 0 is not a finite point (nan, 0, 0.5)" in str(e), f"NaN: {e}")
        log(f"report: {e}")
    no_key_and_mesh(obj, basis)


def write_obj(path, positions, obj):
    from dragd3d_blender import mesh_data
    with open(path, "wb") as f:
        f.write(mesh_data.obj_bytes(positions, mesh_data.triangles(obj.data)))


def case_result():
    enable_addon()
    from dragd3d_blender import api, mesh_data, session
    # The flipped faces of a result: those `dragd3d metrics` counts, shown on Blender's faces.
    a, tip, target, _, _ = arap_trunk()
    handles = [(tip, target)]
    r = api.edit_object(a, handles=handles, region_group="trunk", method="arap")
    check(r.status == "done", f"ARAP: {r.status} {r.error}")
    folder = os.path.join(OUT, "flipped")
    spec = os.path.join(folder, "edit.json")
    api.export_spec(a, spec, handles=handles, region_group="trunk")
    write_obj(os.path.join(folder, "result.obj"), key_coords(a), a)
    p = subprocess.run([BINARY, "metrics", os.path.join(folder, "edit.obj"), os.path.join(folder, "result.obj"),
                        "--spec", spec, "--json", "--no-self-intersections"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    check(p.returncode == 0, f"dragd3d metrics: {p.stderr.decode(errors='replace')}")
    metrics = json.loads(p.stdout)["flipped_faces"]
    s = r.session
    check(metrics["count"] > 0, "this drag flips no face: the check below checks nothing")
    check(s.flipped_triangles == metrics["count"], f"the add-on counts {s.flipped_triangles}, dragd3d metrics {metrics['count']}")
    a.data.calc_loop_triangles()
    polygons = sorted({a.data.loop_triangles[t].polygon_index for t in metrics["faces"]})
    check(s.flipped_polygons == polygons, f"faces {s.flipped_polygons}, metrics' triangles are in {polygons}")
    attr = a.data.attributes.get(mesh_data.FLIPPED_ATTRIBUTE)
    check(attr is not None and attr.domain == "CORNER", "no flipped-faces colour attribute")
    red = sorted({p.index for p in a.data.polygons if all(tuple(attr.data[l].color)[1] < 0.5 for l in p.loop_indices)})
    check(red == polygons, f"red faces {red}, flipped {polygons}")
    check([p.index for p in a.data.polygons if p.select] == polygons, "the flipped faces are not the selection")
    check(f"{metrics['count']} flipped triangle" in session.report_log[-1][1], f"the report: {session.report_log[-1]}")
    log(f"flipped: {session.report_log[-1][1]}")

    # Far from the targets: Rotation mode with most of the region rigid.
    obj = make_object("elephant", "elephant.off")
    tip, region, empty, d = trunk_setup(obj)
    base = basis_coords(obj)
    p0 = Vector(base[3 * tip:3 * tip + 3])
    rigid = obj.vertex_groups.new(name="rigid")
    rigid.add([i for i in region if (Vector(base[3 * i:3 * i + 3]) - p0).length > 0.05 * d], 1.0, "REPLACE")
    r = api.edit_object(obj, handles=[(tip, tuple(p0 + Vector((0.0, 0.15 * d, 0.1 * d))))], region_group="DragD3D region",
                        rigid_group="rigid", mode="rotation", iterations=100)
    check(r.status == "done", f"far: {r.status} {r.error}")
    level, text = session.report_log[-1]
    pct = r.summary["max_handle_error_pct"]
    check(pct > session.FAR_FROM_TARGETS_PCT, f"the handle error is {pct:.2f}%: not far")
    check(level == "WARNING" and "far from the targets" in text and "Rigid group" in text and "after 100 iterations" in text,
          f"far: {level} {text}")
    log(f"far: {level}: {text}")


def case_orphan():
    """Blender is killed during a job; run_blender_test.py then checks the server and its folder."""
    enable_addon()
    from dragd3d_blender import session
    obj = elephant_with_handle()[0]
    bpy.ops.dragd3d.run(live=True)
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.frames_applied >= 1, 60), f"orphan: the job did not get going ({s.status} {s.error})")
    check(os.path.isdir(s.server.root), f"the server's folder {s.server.root} is missing")
    with open(os.path.join(OUT, "server.json"), "w") as f:
        json.dump({"pid": s.server.process.pid, "root": s.server.root}, f)
    log(f"job {s.job_id} running on the server (pid {s.server.process.pid}, root {s.server.root}): killing Blender")
    os.kill(os.getpid(), signal.SIGKILL)


def case_dense():
    """Suzanne at subdivision level 5 (~1M triangles), a region around an ear and one handle, run
    with the Run button: seconds from the click to the first iteration, and the longest time any
    one call on the main thread (the click, then each timer tick) held Blender's main loop, until
    the result is in the shape key. BENCHMARKS.md "Blender add-on latency"."""
    import numpy as np
    enable_addon()
    from dragd3d_blender import session
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    obj.modifiers.new("subdivision", "SUBSURF").levels = 5
    bpy.ops.object.modifier_apply(modifier="subdivision")
    mesh = obj.data
    mesh.calc_loop_triangles()
    n, faces, tris = len(mesh.vertices), len(mesh.polygons), len(mesh.loop_triangles)
    check(tris >= 1_000_000, f"{tris} triangles")
    co = np.empty(3 * n, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    d = float(np.linalg.norm(co.max(0) - co.min(0)))
    tip = int(np.argmax(co[:, 0]))  # the tip of an ear
    group = obj.vertex_groups.new(name="ear")
    group.add(np.nonzero(np.linalg.norm(co - co[tip], axis=1) < 0.25 * d)[0].tolist(), 1.0, "REPLACE")
    empty = bpy.data.objects.new("Suzanne.handle", None)
    bpy.context.scene.collection.objects.link(empty)
    empty.location = obj.matrix_world @ Vector(co[tip].tolist()) + Vector((0.0, 0.05 * d, 0.05 * d))
    h = obj.dragd3d.handles.add()
    h.vertex, h.empty = tip, empty
    st = obj.dragd3d
    st.region_group, st.iterations, st.prior = "ear", 30, "none"
    bpy.context.view_layer.update()
    # In a window, making the handle pushed an undo step holding the mesh (Add Handles is an undo
    # step): the run's own undo step then writes only what it changed.
    bpy.ops.ed.undo_push(message="DragD3D bench: the handle")
    t0 = time.monotonic()
    gaps = [timed(bpy.ops.dragd3d.run)]
    s = session.sessions[obj.name]
    check(drive(s, lambda: s.iterations_done >= 1, 120, gaps), f"dense: no first iteration ({s.status} {s.error})")
    first = time.monotonic() - t0
    check(drive(s, lambda: s.finished, 600, gaps) and s.status == "done", f"dense: {s.status} {s.error}")
    total = time.monotonic() - t0
    gaps[-1] -= s.undo_push_s  # the last tick pushes the undo step: Blender's cost, reported apart
    gaps_ms = sorted(g * 1000.0 for g in gaps)
    result = {"mesh": "Suzanne, Subdivision Surface level 5 applied", "vertices": n, "faces": faces, "triangles": tris,
              "roi_vertices": len(s.roi), "iterations": s.iterations_done, "upload_bytes": len(s._data),
              "click_to_first_iteration_s": round(first, 2), "click_to_result_s": round(total, 2),
              "main_thread_calls": len(gaps), "longest_main_thread_ms": round(gaps_ms[-1], 1),
              "undo_push_ms": round(s.undo_push_s * 1000.0, 1),
              "p99_main_thread_ms": round(gaps_ms[int(0.99 * (len(gaps_ms) - 1))], 1),
              "frames_applied": s.frames_applied}
    with open(os.path.join(OUT, "dense.json"), "w") as f:
        json.dump(result, f)
    log("dense:", json.dumps(result))
    check(first <= 10.0, f"the first iteration came {first:.1f} s after the click (> 10 s)")
    check(gaps_ms[-1] <= 100.0, f"a call held the main thread {gaps_ms[-1]:.0f} ms (> 100 ms)")


CASES = {"edit": case_edit, "live": case_live, "errors": case_errors, "bench": case_bench, "network": case_network,
         "scripting": case_scripting, "upload": case_upload, "messages": case_messages, "result": case_result, "orphan": case_orphan,
         "dense": case_dense}

try:
    CASES[ARGS["--case"]]()
finally:
    try:
        from dragd3d_blender import session as _s
        _s.stop_local_server()
    except ImportError:
        pass
print(f"BLENDER TEST PASSED: {ARGS['--case']}", flush=True)
