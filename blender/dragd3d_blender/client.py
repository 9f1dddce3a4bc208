"""The dragd3d server's HTTP API (docs/serve.md) with the standard library only, and the local
``dragd3d serve`` the add-on starts when no server URL is configured.

Nothing here touches ``bpy``: the job's worker threads use it too.
"""

import base64
import collections
import http.client
import json
import os
import re
import select
import shutil
import subprocess
import threading
import time
import urllib.parse


# Every request's timeout, and the event stream's silence limit (the server pings every second):
# a server that says nothing for this long is reported as gone. The timeout is per socket
# operation, so a large upload that keeps moving never hits it.
TIMEOUT = 15.0


class DragD3DError(Exception):
    """A one-line message for the user: the server's own ``{"error"}`` where it sent one
    (``status``: the HTTP status then)."""

    def __init__(self, message, status=None):
        super().__init__(message)
        self.status = status


def one_line(text):
    text = str(text).strip()
    return text.splitlines()[0] if text else "unknown error"


class Connection:
    """One server: its URL and token. Each call opens its own HTTP connection, so threads may share
    a Connection."""

    def __init__(self, url, token=""):
        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise DragD3DError(f"server URL {url!r}: expected http://HOST:PORT")
        self.url = url.rstrip("/")
        self.https = parts.scheme == "https"
        self.host = parts.hostname
        self.port = parts.port or (443 if self.https else 80)
        self.token = token.strip()

    def _connection(self, timeout):
        cls = http.client.HTTPSConnection if self.https else http.client.HTTPConnection
        return cls(self.host, self.port, timeout=timeout)

    def _headers(self, content_type=None):
        # The server refuses state changes without it (pages of other origins cannot send it).
        h = {"X-DragD3D": "1"}
        if self.token:
            h["Authorization"] = "Bearer " + self.token
        if content_type:
            h["Content-Type"] = content_type
        return h

    def request(self, method, path, body=None, content_type=None, timeout=TIMEOUT):
        """(status, headers, bytes); a status >= 400 raises DragD3DError with the server's message."""
        conn = self._connection(timeout)
        try:
            conn.request(method, path, body=body, headers=self._headers(content_type))
            res = conn.getresponse()
            data = res.read()
        except TimeoutError:
            raise DragD3DError(f"the dragd3d server at {self.url} did not answer within {timeout:.0f} s "
                               f"(frozen or unreachable)")
        except (OSError, http.client.HTTPException) as e:
            raise DragD3DError(f"cannot reach the dragd3d server at {self.url}: {one_line(e) or type(e).__name__}")
        finally:
            conn.close()
        if res.status >= 400:
            try:
                message = json.loads(data.decode("utf-8", "replace"))["error"]
            except (ValueError, KeyError, TypeError):
                message = f"HTTP {res.status} from {self.url}{path.split('?')[0]}"
            raise DragD3DError(one_line(message), res.status)
        return res.status, res, data

    def json(self, method, path, obj=None, timeout=TIMEOUT):
        body = None if obj is None else json.dumps(obj).encode("utf-8")
        _, _, data = self.request(method, path, body, "application/json" if body is not None else None, timeout)
        return json.loads(data.decode("utf-8")) if data else {}

    def upload(self, name, data):
        """Stores a mesh file (binary PLY: `name` ends in .ply) under the server's root; returns the
        answer's {"path", "vertex_count", ...}."""
        path = "/api/meshes?name=" + urllib.parse.quote(name, safe="")
        _, _, answer = self.request("POST", path, data, "model/ply")
        return json.loads(answer.decode("utf-8"))

    def start_job(self, spec, method="edit", overrides=None, resume=None, name="Blender"):
        """`name` prefixes the server's messages about the spec ("elephant: iterations = 0 ...")."""
        body = {"spec": spec, "method": method, "name": name}
        if overrides:
            body["overrides"] = overrides
        if resume:
            body["resume"] = resume
        return self.json("POST", "/api/jobs", body)

    def status(self, job_id):
        return self.json("GET", f"/api/jobs/{job_id}")

    def post_targets(self, job_id, targets):
        return self.json("POST", f"/api/jobs/{job_id}/targets", {"targets": [list(t) for t in targets]})

    def cancel(self, job_id):
        return self.json("POST", f"/api/jobs/{job_id}/cancel", {})

    def vertices(self, job_id):
        """The whole mesh's current or final positions: little-endian float32 bytes, #V×3."""
        return self.request("GET", f"/api/jobs/{job_id}/vertices?format=f32")[2]

    def metrics(self, job_id):
        """The result's metrics (docs/metrics.md) without the self-intersection test: the handle
        error and the flipped faces (indices of the triangles sent), as `dragd3d metrics` counts them."""
        return self.json("GET", f"/api/jobs/{job_id}/metrics?self_intersections=0")

    def events(self, job_id, stop):
        """Yields (event, data) from the job's event stream until "done", the stream ends, or
        ``stop`` (a threading.Event) is set. Frame positions come decoded as bytes."""
        # The server pings every second: a silence of 15 s is a server that is gone.
        conn = self._connection(timeout=TIMEOUT)
        try:
            conn.request("GET", f"/api/jobs/{job_id}/events", headers=self._headers())
            res = conn.getresponse()
            if res.status >= 400:
                try:
                    message = json.loads(res.read().decode("utf-8", "replace"))["error"]
                except (ValueError, KeyError, TypeError):
                    message = f"HTTP {res.status}"
                raise DragD3DError(one_line(message))
            event, data = None, []
            while not stop.is_set():
                line = res.readline()  # the stream is chunked: read through the response, not its socket
                if not line:
                    return
                line = line.decode("utf-8", "replace").rstrip("\r\n")
                if line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].strip())
                elif line == "":
                    if event:
                        payload = json.loads("\n".join(data)) if data else {}
                        if event == "frame" and "positions" in payload:
                            payload["positions"] = base64.b64decode(payload["positions"])
                        yield event, payload
                        if event == "done":
                            return
                    event, data = None, []
        except TimeoutError:
            raise DragD3DError(f"the dragd3d server at {self.url} sent nothing for {TIMEOUT:.0f} s during the run "
                               f"(frozen or unreachable)")
        except (OSError, http.client.HTTPException) as e:
            raise DragD3DError(f"lost the connection to the dragd3d server at {self.url}: {one_line(e) or type(e).__name__}")
        finally:
            conn.close()


def find_binary(configured=""):
    """The dragd3d executable: the preference when set, else ``dragd3d`` on PATH."""
    if configured:
        path = os.path.abspath(os.path.expanduser(configured))
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            raise DragD3DError(f"dragd3d binary {configured!r} (add-on preferences): not an executable file")
        return path
    found = shutil.which("dragd3d")
    if not found:
        raise DragD3DError("no dragd3d binary: set its path in the add-on's preferences or put dragd3d on PATH")
    return found


class LocalServer:
    """``dragd3d serve`` on a free loopback port over a private temporary root of its own
    (``--temp-root``: it removes the folder when it stops), with a random token (other users of
    this machine can reach loopback ports too). Its stdin is a pipe that only Blender holds
    (``--stop-on-stdin-eof``): when Blender exits, however it exits, the server stops and takes
    its folder with it."""

    def __init__(self, binary):
        self.binary = binary
        self._stderr = collections.deque(maxlen=50)
        # At a lower priority where `nice` exists: the job's threads then never slow Blender's
        # main loop (shape keys are written there) on a machine short of cores.
        nice = shutil.which("nice")
        try:
            self.process = subprocess.Popen(
                ([nice, "-n", "10"] if nice else []) +
                [binary, "serve", "--temp-root", "--host", "127.0.0.1", "--port", "0", "--generate-token",
                 "--stop-on-stdin-eof"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        except OSError as e:
            raise DragD3DError(f"cannot start {binary}: {one_line(e)}")
        threading.Thread(target=self._drain, args=(self.process.stderr, self._stderr), daemon=True).start()
        self.port, self.token, self.root = self._read_start(timeout=20.0)
        self.url = f"http://127.0.0.1:{self.port}"
        # Keep reading its stdout so that the pipe never fills and blocks the server.
        threading.Thread(target=self._drain, args=(self.process.stdout, None), daemon=True).start()

    def _read_start(self, timeout):
        """(port, token, root) from the lines the server prints at start."""
        end = time.monotonic() + timeout
        buf = b""
        while time.monotonic() < end:
            if self.process.poll() is not None:
                time.sleep(0.05)  # its last stderr line
                raise DragD3DError(f"dragd3d serve exited at start: {self.last_error_line() or 'no message'}")
            ready, _, _ = select.select([self.process.stdout], [], [], 0.05)
            if ready:
                chunk = os.read(self.process.stdout.fileno(), 4096)
                buf += chunk
                port = re.search(rb"http://127\.0\.0\.1:(\d+)/ \(files under (.*)\);", buf)
                token = re.search(rb"\ntoken: (\S+)\n", buf)
                if port and token:
                    return int(port.group(1)), token.group(1).decode(), os.fsdecode(port.group(2))
        self.stop()
        raise DragD3DError(f"dragd3d serve did not print its address within {timeout:.0f} s")

    @staticmethod
    def _drain(pipe, lines):
        try:
            for line in pipe:
                if lines is not None and line.strip():
                    lines.append(line.decode("utf-8", "replace").rstrip())
        except (OSError, ValueError):
            pass

    def last_error_line(self):
        return self._stderr[-1] if self._stderr else ""

    def alive(self):
        return self.process.poll() is None

    def death(self):
        """A one-line description of how the server ended, or None while it runs."""
        code = self.process.poll()
        if code is None:
            return None
        how = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
        return f"the dragd3d server (pid {self.process.pid}) exited during the run ({how})"

    def connection(self):
        return Connection(self.url, self.token)

    def stop(self):
        """Stops the server (it removes its folder); a server that does not stop in 5 s is killed
        and its folder removed here."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
                if getattr(self, "root", None):  # unset when it never printed its address
                    shutil.rmtree(self.root, ignore_errors=True)
        try:
            self.process.stdin.close()
        except OSError:
            pass
