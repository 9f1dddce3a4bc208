"""The dragd3d server's HTTP API (docs/serve.md) with the standard library only, and the local
``dragd3d serve`` the add-on starts when no server URL is configured.

Nothing here touches ``bpy``: the job's worker threads use it too.
"""

import base64
import http.client
import json
import os
import re
import secrets
import select
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.parse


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

    def request(self, method, path, body=None, content_type=None, timeout=30.0):
        """(status, headers, bytes); a status >= 400 raises DragD3DError with the server's message."""
        conn = self._connection(timeout)
        try:
            conn.request(method, path, body=body, headers=self._headers(content_type))
            res = conn.getresponse()
            data = res.read()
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

    def json(self, method, path, obj=None, timeout=30.0):
        body = None if obj is None else json.dumps(obj).encode("utf-8")
        _, _, data = self.request(method, path, body, "application/json" if body is not None else None, timeout)
        return json.loads(data.decode("utf-8")) if data else {}

    def upload(self, name, data):
        """Stores a mesh file under the server's root; returns the answer's {"path", "vertex_count", ...}."""
        path = "/api/meshes?name=" + urllib.parse.quote(name, safe="")
        _, _, answer = self.request("POST", path, data, "application/octet-stream", timeout=120.0)
        return json.loads(answer.decode("utf-8"))

    def start_job(self, spec, method="edit", overrides=None, resume=None, name="Blender"):
        """`name` prefixes the server's messages about the spec ("elephant: iterations = 0 ...")."""
        body = {"spec": spec, "method": method, "name": name}
        if overrides:
            body["overrides"] = overrides
        if resume:
            body["resume"] = resume
        return self.json("POST", "/api/jobs", body, timeout=120.0)

    def status(self, job_id):
        return self.json("GET", f"/api/jobs/{job_id}")

    def post_targets(self, job_id, targets):
        return self.json("POST", f"/api/jobs/{job_id}/targets", {"targets": [list(t) for t in targets]})

    def cancel(self, job_id):
        return self.json("POST", f"/api/jobs/{job_id}/cancel", {})

    def vertices(self, job_id):
        """The whole mesh's current or final positions: little-endian float32 bytes, #V×3."""
        return self.request("GET", f"/api/jobs/{job_id}/vertices?format=f32", timeout=120.0)[2]

    def events(self, job_id, stop):
        """Yields (event, data) from the job's event stream until "done", the stream ends, or
        ``stop`` (a threading.Event) is set. Frame positions come decoded as bytes."""
        # The server pings every second: a silence of 15 s is a server that is gone.
        conn = self._connection(timeout=15.0)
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
    """``dragd3d serve`` on a free loopback port over a private temporary root, with a random token
    (other users of this machine can reach loopback ports too)."""

    def __init__(self, binary):
        self.binary = binary
        self.root = tempfile.mkdtemp(prefix="dragd3d-blender-")
        self.token = secrets.token_hex(16)
        token_file = os.path.join(self.root, ".token")
        fd = os.open(token_file, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(self.token + "\n")
        self.log_path = os.path.join(self.root, ".serve.log")
        self._log = open(self.log_path, "wb")
        try:
            self.process = subprocess.Popen(
                [binary, "serve", "--root", self.root, "--host", "127.0.0.1", "--port", "0",
                 "--token-file", token_file],
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log)
        except OSError as e:
            self._log.close()
            shutil.rmtree(self.root, ignore_errors=True)
            raise DragD3DError(f"cannot start {binary}: {one_line(e)}")
        self.port = self._read_port(timeout=20.0)
        self.url = f"http://127.0.0.1:{self.port}"
        # Keep reading its stdout so that the pipe never fills and blocks the server.
        threading.Thread(target=self._drain, daemon=True).start()

    def _read_port(self, timeout):
        end = time.monotonic() + timeout
        buf = b""
        while time.monotonic() < end:
            if self.process.poll() is not None:
                raise DragD3DError(f"dragd3d serve exited at start: {self.last_error_line() or 'no message'}")
            ready, _, _ = select.select([self.process.stdout], [], [], 0.05)
            if ready:
                chunk = os.read(self.process.stdout.fileno(), 4096)
                buf += chunk
                m = re.search(rb"http://127\.0\.0\.1:(\d+)/", buf)
                if m:
                    return int(m.group(1))
        self.stop()
        raise DragD3DError(f"dragd3d serve did not print its address within {timeout:.0f} s")

    def _drain(self):
        try:
            while self.process.stdout.read(4096):
                pass
        except (OSError, ValueError):
            pass

    def last_error_line(self):
        try:
            with open(self.log_path, "rb") as f:
                lines = [l for l in f.read().decode("utf-8", "replace").splitlines() if l.strip()]
            return lines[-1] if lines else ""
        except OSError:
            return ""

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
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        try:
            self._log.close()
        except OSError:
            pass
        shutil.rmtree(self.root, ignore_errors=True)
