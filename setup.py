"""The build of `pip install .` (pyproject.toml): CMake configures the project in build-pip/
against the torch that this Python imports (torch.utils.cmake_prefix_path, where that torch
ships its CMake files; Debian's python3-torch has none and uses libtorch-dev's), builds only the
module's target and the libraries it links (through ccache when installed), and the package folder
CMake made (build-pip/python/dragd3d/) becomes the installed package.

    DRAGD3D_CMAKE_ARGS="-DCMAKE_BUILD_TYPE=RelWithDebInfo"   extra arguments for the configure step
"""
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = pathlib.Path(__file__).resolve().parent
BUILD = ROOT / "build-pip"  # beside build/, so ccache (CCACHE_BASEDIR = the source) reuses its objects


def version():
    return re.search(r"project\(dragd3d VERSION ([0-9.]+)", (ROOT / "CMakeLists.txt").read_text()).group(1)


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        import torch.utils

        args = ["cmake", "-S", str(ROOT), "-B", str(BUILD), "-DCMAKE_BUILD_TYPE=Release",
                f"-DPython3_EXECUTABLE={sys.executable}", "-DDRAGD3D_BUILD_TESTS=OFF", "-DDRAGD3D_BUILD_BENCH=OFF"]
        if shutil.which("ninja") and not (BUILD / "CMakeCache.txt").exists():
            args += ["-G", "Ninja"]
        if os.path.isdir(torch.utils.cmake_prefix_path):
            args.append(f"-DCMAKE_PREFIX_PATH={torch.utils.cmake_prefix_path}")
        args += shlex.split(os.environ.get("DRAGD3D_CMAKE_ARGS", ""))
        subprocess.run(args, check=True)
        subprocess.run(["cmake", "--build", str(BUILD), "--target", "dragd3d_python"], check=True)
        package = pathlib.Path(self.get_ext_fullpath(ext.name)).parent
        package.mkdir(parents=True, exist_ok=True)
        for f in (BUILD / "python" / "dragd3d").iterdir():
            if f.is_file():
                shutil.copy2(f, package / f.name)


BUILD.mkdir(exist_ok=True)
setup(
    version=version(),
    packages=["dragd3d"],
    package_dir={"dragd3d": "python/dragd3d"},
    package_data={"dragd3d": ["*.pyi", "py.typed"]},
    ext_modules=[Extension("dragd3d._dragd3d", sources=[])],
    cmdclass={"build_ext": CMakeBuild},
    options={"build": {"build_base": str(BUILD / "setuptools")}, "egg_info": {"egg_base": str(BUILD)}},
)
