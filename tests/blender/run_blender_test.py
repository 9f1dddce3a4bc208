#!/usr/bin/env python3
"""Runs one case of addon_test.py in Debian's Blender, headless, and fails when Blender does, when
the case does not say it passed, or when any Python traceback appears in Blender's output (the
add-on must report errors, never raise them).

    run_blender_test.py --blender B --zip ZIP --binary DRAGD3D --data MESHES --out DIR CASE
    run_blender_test.py ... --window --script ui_test.py ui     (a window under Xvfb)

Exit 77 (CTest's skip) without Blender. Blender's user folders point into DIR, so installing the
add-on never touches the user's own Blender setup.
"""

import argparse
import os
import shutil
import signal
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--blender", default="blender")
    ap.add_argument("--zip", required=True)
    ap.add_argument("--binary", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--timeout", type=float, default=600)
    ap.add_argument("--script", default=os.path.join(HERE, "addon_test.py"))
    ap.add_argument("--window", action="store_true",
                    help="Blender with a window under Xvfb (xvfb-run), running SCRIPT on its event loop")
    ap.add_argument("case")
    a = ap.parse_args()
    blender = shutil.which(a.blender)
    if not blender:
        print(f"skipped: no Blender ({a.blender}); scripts/setup.sh installs Debian's blender")
        return 77
    if not os.path.isdir(a.data):
        print(f"skipped: CGAL meshes not found at {a.data} (scripts/setup.sh extracts them)")
        return 77
    out = os.path.join(a.out, a.case)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    env = dict(os.environ)
    env["BLENDER_USER_SCRIPTS"] = os.path.join(out, "user_scripts")
    env["BLENDER_USER_CONFIG"] = os.path.join(out, "user_config")
    cmd = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", a.script, "--",
           "--zip", a.zip, "--binary", a.binary, "--data", a.data, "--out", out, "--case", a.case]
    if a.window:
        xvfb = shutil.which("xvfb-run")
        if not xvfb:
            print("skipped: no xvfb-run (Debian's xvfb); scripts/setup.sh installs it")
            return 77
        # A small window: Xvfb draws with the CPU, on the cores the job runs on.
        cmd = [xvfb, "-a", "-s", "-screen 0 960x640x24", blender, "--factory-startup", "-p", "0", "0", "960", "640",
               "--enable-event-simulate", "--python", a.script, "--", "--zip", a.zip, "--binary", a.binary,
               "--data", a.data, "--screenshot", os.path.join(out, "ui.png"), "--limit", str(max(30, a.timeout - 30))]
    # Its own process group, ended whatever happens: xvfb-run's Blender and Xvfb outlive xvfb-run
    # when only xvfb-run is killed (a timed-out run would leave them spinning on the cores).
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        try:
            stdout, _ = p.communicate(timeout=a.timeout)
        except subprocess.TimeoutExpired:
            kill_group(p)
            stdout, _ = p.communicate()
            sys.stdout.write(stdout.decode("utf-8", "replace"))
            print(f"FAIL: Blender ran past {a.timeout:.0f} s")
            return 1
        text = stdout.decode("utf-8", "replace")
        sys.stdout.write(text)
        if a.case == "orphan":  # before kill_group: the server is in Blender's process group
            return check_orphan(p, out, text)
    finally:
        kill_group(p)
    if p.returncode != 0:
        print(f"FAIL: Blender exited with {p.returncode}")
        return 1
    if "Traceback" in text:
        print("FAIL: a Python traceback in Blender's output")
        return 1
    if f"BLENDER TEST PASSED: {a.case}" not in text:
        print("FAIL: the case did not finish")
        return 1
    return 0


def gone(pid):
    """The process has exited (a zombie waiting for its new parent to reap it counts)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def check_orphan(p, out, text):
    """The orphan case: Blender died by SIGKILL during a job; the local server it started must stop
    within 10 s and leave no folder behind."""
    import json
    import time
    if p.returncode != -signal.SIGKILL or "killing Blender" not in text:
        print(f"FAIL: Blender was not killed during the job (exit {p.returncode})")
        return 1
    with open(os.path.join(out, "server.json")) as f:
        server = json.load(f)
    end = time.monotonic() + 10.0
    while time.monotonic() < end and not (gone(server["pid"]) and not os.path.exists(server["root"])):
        time.sleep(0.1)
    if not gone(server["pid"]):
        print(f"FAIL: the server (pid {server['pid']}) still runs 10 s after Blender was killed")
        os.kill(server["pid"], signal.SIGKILL)
        return 1
    if os.path.exists(server["root"]):
        print(f"FAIL: the server's folder {server['root']} is still there")
        return 1
    print(f"the server (pid {server['pid']}) stopped with Blender and removed {server['root']}")
    print("BLENDER TEST PASSED: orphan")
    return 0


def kill_group(p):
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


if __name__ == "__main__":
    sys.exit(main())
