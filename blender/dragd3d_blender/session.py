"""One edit job of one object, driven from Blender's main thread by a timer.

Threads do the waiting (starting the server, the upload, the event stream, posting targets,
cancelling, fetching the final vertices and metrics); the timer (``tick``) is the only code that
touches ``bpy``: it posts moved empties as new targets and copies the newest streamed frame into the
DragD3D shape key. Nothing on the main thread waits on the network.
"""

import atexit
import base64
import re
import threading
import time
from array import array

import bpy
import numpy as np

from . import client, mesh_data
from .client import DragD3DError

# The object name -> its Session; the panel and the status bar read it.
sessions = {}
# Every report the add-on made (level, message), newest last: what scripts and tests can read.
report_log = []

# The local server, started on first use and shared by every session.
_local = {"server": None}
_local_lock = threading.Lock()
# (server URL, mesh digest) -> the path the upload got, so a mesh is uploaded once per server.
_uploads = {}

LIVE_ITERATIONS = 10_000_000  # Live runs until Stop
# A result whose final handle error is above this (% of the bounding-box diagonal) is reported as
# far from its targets.
FAR_FROM_TARGETS_PCT = 2.0
# What to do, added to a message that says what went wrong: (what the message says, the advice).
ADVICE = (
    ("has zero area", "triangulate that face in Blender (Face > Triangulate Faces, Beauty) so that no triangle joins "
                      "three corners on a line, or dissolve it (Mesh > Clean Up > Degenerate Dissolve), then Run"),
    ("cannot reach the dragd3d server", "check that it runs and the Server URL in the add-on's preferences"),
    ("(frozen or unreachable)", "check that it runs and the Server URL in the add-on's preferences"),
)


def preferences():
    addon = bpy.context.preferences.addons.get(__package__)
    return addon.preferences if addon else None


def server_choice():
    """Main thread: which server the preferences name, as ("remote", Connection) or ("local",
    binary path). The checks that need no waiting happen here, so they are reports at once."""
    prefs = preferences()
    url = prefs.server_url.strip() if prefs else ""
    if url:
        # Blender 4.2+: a remote server is online access, which the user may have turned off.
        host = url.split("//", 1)[-1].split("/", 1)[0].rsplit(":", 1)[0].strip("[]")
        if not getattr(bpy.app, "online_access", True) and host not in ("127.0.0.1", "localhost", "::1"):
            raise DragD3DError(f"server URL {url}: Blender's online access is off (Preferences > System)")
        token = prefs.token.strip()
        if not token and prefs.token_file:
            try:
                with open(bpy.path.abspath(prefs.token_file)) as f:
                    token = f.readline().strip()
            except OSError as e:
                raise DragD3DError(f"token file {prefs.token_file!r}: {client.one_line(e)}")
        return "remote", client.Connection(url, token)
    return "local", client.find_binary(prefs.binary if prefs else "")


def open_connection(choice):
    """Any thread: (Connection, LocalServer or None) for a server_choice(); starts the local server
    when none runs (waiting for its address)."""
    kind, what = choice
    if kind == "remote":
        return what, None
    with _local_lock:
        server = _local["server"]
        if server is None or not server.alive() or server.binary != what:
            if server is not None:
                server.stop()
            server = client.LocalServer(what)
            _local["server"] = server
        return server.connection(), server


def stop_local_server():
    server = _local["server"]
    _local["server"] = None
    if server is not None:
        server.stop()
    _uploads.clear()


atexit.register(stop_local_server)  # never leave a server behind when Blender quits


def report(level, message):
    """A report from a timer: the Info editor's log (and the console), and for an error a popup at
    the window and the status bar for a while — a report made by an operator that a timer calls
    gets no banner of its own. Also kept in report_log."""
    report_log.append((level, message))
    try:
        bpy.ops.dragd3d.report(level=level, message=message)
    except Exception:  # an ERROR report comes back as an exception; background Blender prints it
        print(f"DragD3D {level.lower()}: {message}")
    if level == "ERROR":
        last_error["message"], last_error["time"] = message, time.monotonic()
        _popup(message)


# The newest error from a job, which the status bar shows for ERROR_SHOWN_S seconds.
last_error = {"message": "", "time": 0.0}
ERROR_SHOWN_S = 30.0


def _popup(message):
    wm = bpy.context.window_manager
    if bpy.app.background or wm is None or not wm.windows:
        return

    def draw(menu, context):
        menu.layout.label(text=message)

    window = wm.windows[0]
    try:
        with bpy.context.temp_override(window=window, screen=window.screen):
            wm.popup_menu(draw, title="DragD3D", icon="ERROR")
    except Exception:  # no window to show it in: the log and the status bar have it
        pass


class Session:
    """A job on the server for `obj`: started by start(), advanced by tick()."""

    def __init__(self, obj, handles, region_group=None, rigid_group=None, method="edit", live=False,
                 empties=None, **settings):
        self.obj_name = obj.name
        self.method = method
        self.live = live
        self.handles = list(handles)
        self.empties = list(empties or [])  # names, one per handle, or empty: fixed targets
        self.region_group, self.rigid_group = region_group, rigid_group
        self.settings = settings
        self.status = "starting"
        self.error = ""
        self.job_id = None
        self.iteration = 0
        self.iterations = settings.get("iterations", 0)
        self.handle_error_pct = None
        self.summary = None
        self.frames_applied = 0
        self.undo_push_s = 0.0      # what the result's undo step took (Blender's undo_push)
        self.flipped_triangles = 0  # the result's flipped faces as dragd3d metrics counts them (triangles)
        self.flipped_polygons = []  # the Blender faces they are in
        self.frame_times = []       # (time applied, iteration) of each frame put into the shape key
        self.target_times = []      # (time posted, iteration returned) of each target change
        self.frame_arrivals = []    # (time received, iteration) of each streamed frame
        self.applied_iteration = -1
        self.finished = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._frame = None          # (iteration, bytes) newest unapplied
        self._final = None          # bytes of the whole mesh, when done
        self._pending_targets = None
        self._targets_cv = threading.Condition(self._lock)
        self._posted = None
        self._failure = None
        self._prior_key = None      # the DragD3D key's positions before this run, or None: no key
        self._cancel_requested = False
        self._steps = None          # main-thread steps in progress (_prepare, _finish): start(), tick()
        self._progressed = False    # a progress event arrived (its iteration counts from 0)
        self._metrics = None        # the result's metrics (GET /api/jobs/ID/metrics), when done

    # -- start (main thread) --------------------------------------------------------------------
    def start(self):
        obj = bpy.data.objects[self.obj_name]
        if obj.type != "MESH":
            raise DragD3DError(f"{obj.name} is not a mesh")
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        self._steps = self._prepare()
        self._advance()  # a small mesh is ready at once, so the common mistakes are reports at once

    # Reading a dense mesh out of Blender, and putting the result back, take longer than a
    # main-loop tick may: they are generators that yield between steps (each under 100 ms on a
    # 1M-face mesh), run by start() and tick() until done.
    STEP_SLICE_S = 0.02  # start another step only within this much of the tick's start

    def _advance(self):
        """Main thread: runs steps for up to STEP_SLICE_S; True when they are done."""
        t0 = time.monotonic()
        while self._steps is not None:
            try:
                next(self._steps)
            except StopIteration:
                self._steps = None
                return True
            if time.monotonic() - t0 > self.STEP_SLICE_S:
                return False
        return True

    def _prepare(self):
        obj = bpy.data.objects[self.obj_name]
        mesh = obj.data
        self.n = len(mesh.vertices)
        self.basis = mesh_data.base_positions(mesh)
        spec_settings = dict(self.settings)
        if self.live and self.method == "edit":
            spec_settings["iterations"] = LIVE_ITERATIONS
        self.iterations = spec_settings.get("iterations", self.iterations)
        # The spec is checked here first (an empty group, a handle outside the region) so that the
        # common mistakes never reach the server.
        mesh_data.check_handles(obj, self.handles)
        groups = {}
        for what, name in (("region", self.region_group), ("rigid", self.rigid_group)):
            if name:
                groups[what] = yield from mesh_data.iter_group_vertices(obj, name, what)
        spec = mesh_data.build_spec(obj, "", self.handles, self.region_group, self.rigid_group, groups=groups,
                                    **spec_settings)
        yield
        mesh.calc_loop_triangles()
        yield
        tris = mesh_data.triangles(mesh)
        if not len(tris):
            raise DragD3DError(f"{obj.name} has no faces")
        yield
        self.spec = spec
        choice = server_choice()
        yield
        self._tris = tris
        self._stem = "".join(c if c.isalnum() or c in "_-" else "_" for c in obj.name)[:60] or "mesh"
        self._posted = [tuple(t) for _, t in self.handles]
        keys = mesh.shape_keys
        old = keys.key_blocks.get(mesh_data.SHAPE_KEY) if keys else None
        if old is not None:
            self._prior_key = array("f", [0.0]) * (3 * self.n)
            old.data.foreach_get("co", self._prior_key)
        yield
        mesh_data.ensure_shape_key(obj)  # now, not at the first frame (a failed run removes it)
        self.current = np.frombuffer(self.basis, dtype=np.float32).reshape(-1, 3).copy()
        # Starting the server, uploading the mesh and starting the job all wait on the network:
        # a thread does them, and tick() reports how it went.
        self.conn, self.server = None, None
        threading.Thread(target=self._launch, args=(choice,), daemon=True, name="dragd3d launch").start()

    def _launch(self, choice):
        try:
            self._data = mesh_data.ply_bytes(self.basis, self._tris)
            self.conn, self.server = open_connection(choice)
            answer = self._start_job()
            roi = np.frombuffer(base64.b64decode(answer["roi_vertices"]), dtype="<u4").astype(np.int64)
            with self._lock:
                self.job_id = answer["id"]
                self.iterations = answer.get("iterations", self.iterations)
                self.roi = roi
                self.roi_is_everything = len(roi) == self.n and bool(np.array_equal(roi, np.arange(self.n)))
                if self.status == "starting":
                    self.status = answer.get("status", "running")
            if self._cancel_requested:  # Stop pressed while it was starting
                self._cancel_in_background()
            threading.Thread(target=self._post_loop, daemon=True, name=f"dragd3d targets {self.job_id}").start()
            self._watch()
        except DragD3DError as e:
            self._fail(self._why(str(e)))
        except Exception as e:  # anything unexpected is still one line for the user
            self._fail(self._why(f"{type(e).__name__}: {client.one_line(e)}"))

    def _start_job(self):
        spec = self.spec
        key = (self.conn.url, mesh_data.mesh_digest(self._data))
        end = time.monotonic() + 10.0
        while True:
            cached = key in _uploads
            if not cached:
                up = self.conn.upload(self._stem + ".ply", self._data)
                if up.get("vertex_count") != self.n:
                    raise DragD3DError(f"{self.obj_name}: the server read {up.get('vertex_count')} vertices, Blender has {self.n}")
                _uploads[key] = up["path"]
            spec["mesh"] = _uploads[key]
            try:
                return self.conn.start_job(spec, method=self.method, name=self.obj_name)
            except DragD3DError as e:
                if cached and "not found" in str(e):
                    # A server restarted on an emptied root no longer holds the upload: send it again.
                    del _uploads[key]
                elif e.status == 409 and time.monotonic() < end and not self._cancel_requested:
                    time.sleep(0.05)  # the previous run on this mesh is still stopping
                else:
                    raise

    # -- worker threads -------------------------------------------------------------------------
    def _watch(self):
        try:
            for event, data in self.conn.events(self.job_id, self._stop):
                if event == "progress":
                    with self._lock:
                        self.iteration = data.get("iteration", self.iteration)
                        self._progressed = True
                        self.handle_error_pct = data.get("max_handle_error_pct", self.handle_error_pct)
                elif event == "frame" and "positions" in data:
                    with self._lock:
                        self.frame_arrivals.append((time.monotonic(), data["iteration"]))
                        self._frame = (data["iteration"], data["positions"])
                elif event == "done":
                    if data.get("status") == "failed":
                        raise DragD3DError(data.get("error") or "the job failed")
                    final = self.conn.vertices(self.job_id)
                    try:
                        metrics = self.conn.metrics(self.job_id)
                    except DragD3DError:
                        metrics = None  # the result stands; only its flipped faces go unshown
                    with self._lock:
                        self._metrics = metrics
                        self._final = final
                        self.summary = data.get("summary")
                        self.status = data.get("status", "done")
                    return
            if not self._stop.is_set():
                raise DragD3DError("the dragd3d server closed the event stream before the job ended")
        except DragD3DError as e:
            self._fail(self._why(str(e)))
        except Exception as e:  # anything unexpected is still one line for the user
            self._fail(self._why(f"{type(e).__name__}: {client.one_line(e)}"))

    def _why(self, message):
        if self.server is not None:
            for _ in range(20):  # a dying server closes the stream just before its exit code is known
                death = self.server.death()
                if death:
                    last = self.server.last_error_line()
                    return f"{death}: {last}" if last else death
                time.sleep(0.01)
        return message

    def _fail(self, message):
        with self._lock:
            if self._failure is None and not self._stop.is_set():
                self._failure = message
            self._targets_cv.notify_all()

    def _post_loop(self):
        while True:
            with self._lock:
                while self._pending_targets is None and not self._stop.is_set() and self._failure is None:
                    self._targets_cv.wait(0.5)
                if self._stop.is_set() or self._failure is not None:
                    return
                targets, self._pending_targets = self._pending_targets, None
            try:
                t0 = time.monotonic()
                it = self.conn.post_targets(self.job_id, targets)["iteration"]
                with self._lock:
                    self.target_times.append((t0, it))
            except DragD3DError as e:
                if "has finished" in str(e):
                    return
                self._fail(self._why(str(e)))
                return

    # -- main thread ----------------------------------------------------------------------------
    def post_targets(self, targets):
        with self._lock:
            self._pending_targets = [tuple(t) for t in targets]
            self._targets_cv.notify_all()

    def _apply(self, obj, positions, whole):
        frame = np.frombuffer(positions, dtype="<f4").astype(np.float32).reshape(-1, 3)
        if whole or self.roi_is_everything:
            self.current = frame
        else:
            self.current[self.roi] = frame
        key = mesh_data.ensure_shape_key(obj)
        key.data.foreach_set("co", self.current.ravel())
        obj.data.update()
        self.frames_applied += 1
        self.frame_times.append((time.monotonic(), self.applied_iteration))

    def _restore(self, obj):
        """The mesh as before the run: the DragD3D key's earlier positions, or no key at all."""
        if self._prior_key is not None:
            keys = obj.data.shape_keys
            key = keys.key_blocks.get(mesh_data.SHAPE_KEY) if keys else None
            if key is None:
                key = mesh_data.ensure_shape_key(obj)
            key.data.foreach_set("co", self._prior_key)
        else:
            mesh_data.remove_shape_key(obj)
        obj.data.update()

    def tick(self):
        """Advances the session; returns the seconds until the next call, or None when it ended."""
        if self.finished:
            return None
        obj = bpy.data.objects.get(self.obj_name)
        if obj is None:
            self.stop()
            return self._end("stopped", "")
        if self._steps is not None:  # reading the mesh out of Blender, or putting the result in
            if self._cancel_requested and self.job_id is None:
                self._restore(obj)
                return self._end("stopped", "")
            try:
                self._advance()
            except DragD3DError as e:
                self._restore(obj)
                return self._end("failed", self._in_blender_terms(obj, str(e)))
            _redraw()
            return None if self.finished else 0.001
        if self.job_id is None:  # still starting (the launch thread)
            with self._lock:
                failure = self._failure
            if failure:
                self._restore(obj)
                return self._end("failed", self._in_blender_terms(obj, failure))
            _redraw()
            return 0.02
        # Moved empties: new targets.
        if self.method == "edit" and self.empties:
            targets = []
            for name, (v, t) in zip(self.empties, self.handles):
                empty = bpy.data.objects.get(name)
                targets.append(mesh_data.local_target(obj, empty) if empty else tuple(t))
            if self._posted is None or any(max(abs(a - b) for a, b in zip(p, q)) > 1e-9 for p, q in zip(targets, self._posted)):
                self._posted = targets
                self.post_targets(targets)
        with self._lock:
            frame, self._frame = self._frame, None
            final, failure = self._final, self._failure
        if failure:
            self.stop()
            self._restore(obj)
            return self._end("failed", self._in_blender_terms(obj, failure))
        if final is not None and obj.mode != "EDIT":
            self._steps = self._finish(final)
            return self.tick()
        if obj.mode == "EDIT":
            # Shape key data is rewritten from the edit mesh on leaving Edit Mode: hold the frames.
            if frame is not None:
                with self._lock:
                    self._frame = self._frame or frame
            _redraw()
            return 0.05
        if frame is not None and frame[0] > self.applied_iteration:
            self.applied_iteration = frame[0]
            self._apply(obj, frame[1], whole=False)
        if self.status in ("starting", "loading"):
            self.status = "running"
        _redraw()
        return 0.01

    def _end(self, status, error):
        self.finished = True
        self.status = status
        self.error = error
        self._stop.set()
        if error:
            report("ERROR", error)
        elif status in ("done", "stopped"):
            # The result is one undo step, so that undoing Apply comes back to it.
            obj = bpy.data.objects.get(self.obj_name)
            if obj is not None and obj.mode == "OBJECT":
                t0 = time.monotonic()
                try:
                    bpy.ops.ed.undo_push(message="DragD3D edit")
                except RuntimeError:
                    pass
                # Blender's own cost (it writes the changed shape key into its undo memory): on a
                # dense mesh the one call here longer than a tick should be (BENCHMARKS.md).
                self.undo_push_s = time.monotonic() - t0
            level, message = self._result_report(status)
            report(level, message)
        _redraw()
        return None

    @property
    def iterations_done(self):
        """Iterations run so far, counted from 1 (the server's progress counts from 0)."""
        return self.iteration + 1 if self._progressed else 0

    def _result_report(self, status):
        """(level, message) of a finished run: the iterations, the handle error (a WARNING with
        what to change when it is far from the targets) and the flipped faces."""
        metrics = self._metrics or {}
        pct = (metrics.get("handle_error") or {}).get("max_pct", self.handle_error_pct)
        its = f" after {self.iterations_done} iterations" if self.method == "edit" else ""
        message = f"DragD3D: {self.obj_name} {status}{its}"
        level = "INFO"
        if pct is not None:
            message += f", handle error {pct:.2f}% of the diagonal"
            if pct > FAR_FROM_TARGETS_PCT:
                level = "WARNING"
                message += (f": far from the targets (over {FAR_FROM_TARGETS_PCT:g}%); set Mode to Default, shrink or "
                            f"clear the Rigid group, or add iterations")
        if self.flipped_triangles:
            faces = ", ".join(str(p) for p in self.flipped_polygons[:10])
            more = f" and {len(self.flipped_polygons) - 10} more" if len(self.flipped_polygons) > 10 else ""
            message += (f"; {_count(self.flipped_triangles, 'flipped triangle')} (as dragd3d metrics counts them) in "
                        f"{'face' if len(self.flipped_polygons) == 1 else 'faces'} {faces}{more}: selected, and red in "
                        f"the colour attribute \"{mesh_data.FLIPPED_ATTRIBUTE}\"")
        return level, message

    def _finish(self, final):
        """Steps: the final vertices into the key, the flipped faces shown, the undo step and the
        report."""
        obj = bpy.data.objects[self.obj_name]
        self._apply(obj, final, whole=True)
        yield
        self.flipped_triangles, self.flipped_polygons = 0, []
        flipped = ((self._metrics or {}).get("flipped_faces") or {}).get("faces")
        if flipped:
            tri_polygons = mesh_data.triangle_polygons(obj.data)
            self.flipped_triangles = len(flipped)
            self.flipped_polygons = sorted({int(tri_polygons[t]) for t in flipped if 0 <= t < len(tri_polygons)})
            yield
        yield from mesh_data.show_flipped(obj, self.flipped_polygons)  # none: an earlier run's colours go
        self._end(self.status, "")

    def _in_blender_terms(self, obj, message):
        """A failure as the user reads it in Blender: the object's name first, a face of the
        triangulation the server names given as Blender's face (polygon) index, and what to do."""
        message = re.sub(r"^(gradient_operator|cotangent_laplacian): ", "", message)  # the library's function
        m = re.search(r"(?<!region )\bface (\d+)\b", message)
        if m and obj is not None:
            tri = int(m.group(1))
            tri_polygons = mesh_data.triangle_polygons(obj.data)
            if tri < len(tri_polygons):
                message = (f"{message[:m.start()]}face {tri_polygons[tri]} (triangle {tri} of its triangulation)"
                           f"{message[m.end():]}")
        for says, advice in ADVICE:
            if says in message:
                message += f": {advice}"
                break
        return message if message.startswith(self.obj_name + ":") else f"{self.obj_name}: {message}"

    def stop(self):
        """Asks the server to cancel the job, on a thread: returns at once. The job then ends as
        "stopped" (its last pose stays in the shape key), or the stream's timeout reports a server
        that does not answer, the mesh as it was."""
        self._cancel_requested = True
        if self.job_id and not self.finished:
            self._cancel_in_background()

    def _cancel_in_background(self):
        def cancel():
            try:
                self.conn.cancel(self.job_id)
            except DragD3DError:
                pass  # a server that is gone: the event stream reports it
        threading.Thread(target=cancel, daemon=True, name=f"dragd3d cancel {self.job_id}").start()

    def wait(self, timeout=None):
        """Runs tick() until the session ends (scripts only: this blocks), at most `timeout`
        seconds: then the job is stopped, the mesh left as it was, and the session failed."""
        end = None if timeout is None else time.monotonic() + timeout
        while not self.finished:
            if end is not None and time.monotonic() > end:
                self.stop()
                obj = bpy.data.objects.get(self.obj_name)
                if obj is not None:
                    self._restore(obj)
                self._end("failed", f"{self.obj_name}: the edit did not finish within timeout={timeout:g} s "
                                    f"(at iteration {self.iterations_done}); it was stopped and the mesh left as it "
                                    f"was: give a longer timeout or fewer iterations")
                break
            delay = self.tick()
            if delay is None:
                break
            time.sleep(delay)
        return self


def _count(n, noun):
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _redraw():
    wm = bpy.context.window_manager
    if wm is None:
        return
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type in ("VIEW_3D", "STATUSBAR"):
                area.tag_redraw()


def _timer(s):
    # One timer per session, holding the session itself: a new Run on the same object replaces
    # the session, and the old timer then ends with the old session.
    def run():
        if sessions.get(s.obj_name) is not s:
            return None
        try:
            return s.tick()
        except Exception as e:  # a timer must never raise: the user sees a report, not a traceback
            s.stop()
            return s._end("failed", f"DragD3D: {type(e).__name__}: {client.one_line(e)}")
    return run


def start(obj, handles, empties=None, live=False, method="edit", region_group=None, rigid_group=None,
          timer=True, **settings):
    """Starts a session for `obj` (replacing a running one), with a timer driving it when `timer`."""
    old = sessions.get(obj.name)
    if old is not None and not old.finished:
        old.stop()
        old._end("stopped", "")
    s = Session(obj, handles, region_group, rigid_group, method=method, live=live, empties=empties, **settings)
    s.start()
    sessions[obj.name] = s
    if timer:
        bpy.app.timers.register(_timer(s), first_interval=0.01)
    return s
