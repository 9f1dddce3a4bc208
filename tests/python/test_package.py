"""The package: __version__ == `dragd3d --version`, the LibTorch check, docstrings, type stubs."""
import ast
import inspect
import os
import pathlib
import subprocess
import sys

import dragd3d
import dragd3d.torch
from conftest import cli

PACKAGE = pathlib.Path(dragd3d.__file__).parent


def test_version_is_the_clis():
    _, out = cli("--version")
    assert out.split("\n")[0] == f"dragd3d {dragd3d.__version__}"
    assert "(commit " in dragd3d.__version__
    r = subprocess.run([sys.executable, "-c", "import dragd3d; print(dragd3d.__version__)"], capture_output=True, text=True)
    assert r.stdout.strip() == dragd3d.__version__


def test_a_different_torch_fails_the_import_in_one_line(tmp_path):
    fake = tmp_path / "torch"
    fake.mkdir()
    (fake / "__init__.py").write_text('__version__ = "2.1.0+cu121"\n')
    r = subprocess.run([sys.executable, "-c", "import dragd3d"], capture_output=True, text=True,
                       env={"PYTHONPATH": f"{tmp_path}:{PACKAGE.parent}", "PATH": "/usr/bin:/bin"})
    assert r.returncode != 0
    last = r.stderr.strip().split("\n")[-1]
    assert last.startswith("ImportError: dragd3d was built against LibTorch 1.13"), r.stderr
    assert "2.1.0+cu121" in last and "LibTorch 2.1.0" in last


def public(module):
    return [getattr(module, n) for n in module.__all__ if n != "__version__"]


def test_every_function_and_class_has_a_docstring():
    for obj in public(dragd3d) + public(dragd3d.torch):
        assert inspect.getdoc(obj), obj
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            for name, member in inspect.getmembers(obj):  # methods and properties, inherited ones too
                if not name.startswith("_"):
                    assert inspect.getdoc(member), f"{obj.__name__}.{name}"
    for name in ("read_mesh", "write_mesh", "metrics", "arap"):
        assert "(n, 3)" in inspect.getdoc(getattr(dragd3d, name)) or "path" in inspect.getdoc(getattr(dragd3d, name))
    assert "(m, 3, 3)" in inspect.getdoc(dragd3d.torch.PoissonSolver.solve)


def test_type_stubs_ship_and_cover_the_api():
    assert (PACKAGE / "py.typed").exists()
    for stub, module in (("__init__.pyi", dragd3d), ("torch.pyi", dragd3d.torch)):
        tree = ast.parse((PACKAGE / stub).read_text())
        names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        missing = [n for n in module.__all__ if n != "__version__" and n not in names]
        assert not missing, (stub, missing)


def spin_count_after(imports, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY", "DRAGD3D_THREADS",
                                                             "DRAGD3D_ADAPTIVE_THREADS")}
    r = subprocess.run([sys.executable, "-c", f"{imports}; import os; print(os.environ.get('GOMP_SPINCOUNT'))"],
                       capture_output=True, text=True, env={**base, **env}, check=True)
    return r.stdout.strip()


def test_the_clis_openmp_wait_policy_at_a_fixed_thread_count():
    spin = dragd3d._dragd3d._openmp_spin_count
    assert spin == "1000"
    assert spin_count_after("import dragd3d", DRAGD3D_THREADS="2") == spin
    assert spin_count_after("import dragd3d", DRAGD3D_ADAPTIVE_THREADS="0") == spin
    assert spin_count_after("import dragd3d") == "None"  # adaptive threads keep libgomp's default
    assert spin_count_after("import dragd3d", DRAGD3D_THREADS="2", GOMP_SPINCOUNT="7") == "7"
    assert spin_count_after("import numpy, dragd3d", DRAGD3D_THREADS="2") == "None"  # libgomp already loaded
