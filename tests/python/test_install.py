"""The package as `cmake --install` and `pip install --no-build-isolation .` put it: the installed
examples run from where they are installed, and pip builds and installs the module into a fresh
virtual environment against the torch it imports (issue 39, row 9 and pyproject.toml)."""
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from conftest import MESHES, SOURCE_DIR, need

BUILD_DIR = pathlib.Path(os.environ.get("DRAGD3D_BUILD_DIR", SOURCE_DIR / "build"))


def test_installed_examples_run_where_they_are_installed(tmp_path):
    need(MESHES / "elephant.off")
    prefix = tmp_path / "prefix"
    for component in ("runtime", "python"):
        subprocess.run(["cmake", "--install", str(BUILD_DIR), "--prefix", str(prefix), "--component", component],
                       check=True, capture_output=True)
    site = next(prefix.glob("lib/python3*/dist-packages"))
    examples = prefix / "share" / "dragd3d" / "examples"
    script = ("import sys, dragd3d\n"
              "for name in ('elephant_trunk', 'armadillo_arm', 'femur_stretch'):\n"
              "    e = dragd3d.Edit.from_spec(f'{sys.argv[1]}/{name}.json', iterations=2)\n"
              "    e.run()\n"
              "print('ok')\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", script, str(examples)], capture_output=True, text=True,
                       env={**env, "PYTHONPATH": str(site)}, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_pip_install_into_a_venv(tmp_path):
    if subprocess.run([sys.executable, "-c", "import ensurepip, setuptools, wheel"], capture_output=True).returncode:
        pytest.skip("needs python3-venv, python3-setuptools and python3-wheel (scripts/setup.sh installs them)")
    if not shutil.which("cmake"):
        pytest.skip("needs cmake")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PIP_REQUIRE_VIRTUALENV")}
    r = subprocess.run([str(python), "-m", "pip", "install", "--no-build-isolation", "--no-index", str(SOURCE_DIR)],
                       capture_output=True, text=True, env=env, timeout=1800)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    check = ("import pathlib, sys, torch, dragd3d, dragd3d.torch, numpy as np\n"
             "assert pathlib.Path(dragd3d.__file__).is_relative_to(sys.prefix), dragd3d.__file__\n"
             "s = dragd3d.torch.PoissonSolver(np.eye(3), np.array([[0, 1, 2]]))\n"
             "print(dragd3d.__version__, torch.__version__)\n")
    r = subprocess.run([str(python), "-c", check], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import dragd3d
    assert r.stdout.split(" (commit")[0] == dragd3d.__version__.split(" (commit")[0], r.stdout
