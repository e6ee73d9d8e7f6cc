"""Builds the vkflow Python package with the project's CMake build (pip's entry point).

    pip install --no-build-isolation ./python          # from the repository root

The extension vkflow._vkflow is the CMake target vkflow_python (python/CMakeLists.txt), built
in python/build/cmake (VKFLOW_CMAKE_BUILD_DIR overrides) from the whole source tree, with tests
and benchmarks off. Extra CMake arguments come from $CMAKE_ARGS (e.g. a compiler launcher).
Nothing is downloaded: the build needs the packages of scripts/setup.sh.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def project_version():
    text = (REPO / "CMakeLists.txt").read_text()
    return re.search(r"project\(vkflow VERSION ([0-9.]+)", text).group(1)


class CMakeExtension(Extension):
    def __init__(self, name, target):
        super().__init__(name, sources=[])
        self.target = target


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = Path(os.environ.get("VKFLOW_CMAKE_BUILD_DIR", HERE / "build" / "cmake"))
        configure = ["cmake", "-S", str(REPO), "-B", str(build_dir.resolve())]
        if shutil.which("ninja"):
            configure += ["-G", "Ninja"]
        configure += [
            "-DCMAKE_BUILD_TYPE=Release",
            "-DVKFLOW_BUILD_TESTS=OFF",
            "-DVKFLOW_BUILD_BENCHMARKS=OFF",
            "-DVKFLOW_BUILD_PYTHON=ON",
            f"-DPython_EXECUTABLE={sys.executable}",
        ]
        configure += shlex.split(os.environ.get("CMAKE_ARGS", ""))
        subprocess.run(configure, check=True)
        jobs = os.environ.get("CMAKE_BUILD_PARALLEL_LEVEL", str(os.cpu_count() or 1))
        build = ["cmake", "--build", str(build_dir.resolve()), "--target", ext.target]
        subprocess.run(build + ["--parallel", jobs], check=True)
        name = Path(self.get_ext_filename(ext.name)).name
        built = build_dir.resolve() / "python" / "vkflow" / name
        destination = Path(self.get_ext_fullpath(ext.name))
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(built, destination)


setup(
    version=project_version(),
    packages=["vkflow"],
    ext_modules=[CMakeExtension("vkflow._vkflow", target="vkflow_python")],
    cmdclass={"build_ext": CMakeBuild},
    zip_safe=False,
)
