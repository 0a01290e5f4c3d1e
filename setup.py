"""Build of the native stepping library as the package extension ``wamhand_warp.engines._mjbatch``.

Everything else about the package is in pyproject.toml. The extension is ``engines/native/mjbatch.c``,
a plain C library (no Python API; loaded with ctypes by ``wamhand_warp/engines/mjbatch.py``), compiled
against the headers of the mujoco wheel that ``[build-system].requires`` pins to the same version as
the runtime dependency, and linked to that wheel's ``libmujoco``: rpath ``$ORIGIN/../../mujoco`` (the
mujoco package beside this one in site-packages); the loader also loads mujoco's library first, so an
in-place (editable) build finds it too.

The extension is optional: without a C compiler (or on a platform the C code does not support, such as
MSVC without pthreads) the install goes on without it and the package runs the C-free fallback engine
``mujoco_rollout`` (``mujoco.rollout``), saying so in one warning line when a run starts.
"""

import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildMjbatch(build_ext):
    """build_ext for a ctypes library: mujoco's include dir and library found at build time, no PyInit."""

    def get_export_symbols(self, ext):  # not a Python module: nothing named PyInit_ to export
        return []

    def build_extension(self, ext):
        try:
            import mujoco
        except ImportError as exc:  # pragma: no cover - [build-system].requires installs it
            self.warn(f"mjbatch not built (mujoco not importable at build time: {exc}); the C-free fallback runs")
            return
        mj_dir = Path(mujoco.__file__).resolve().parent
        libs = sorted(mj_dir.glob("libmujoco.so*")) or sorted(mj_dir.glob("libmujoco*.dylib"))
        if not libs or not (mj_dir / "include" / "mujoco" / "mujoco.h").is_file():
            self.warn(f"mjbatch not built (no libmujoco / headers in {mj_dir}); the C-free fallback runs")
            return
        ext.include_dirs.append(str(mj_dir / "include"))
        ext.extra_link_args.append(str(libs[0]))
        if sys.platform == "darwin":
            ext.extra_link_args.append("-Wl,-rpath,@loader_path/../../mujoco")
        else:
            ext.extra_link_args.append("-Wl,-rpath,$ORIGIN/../../mujoco")
        super().build_extension(ext)


setup(
    ext_modules=[
        Extension(
            "wamhand_warp.engines._mjbatch",
            sources=["wamhand_warp/engines/native/mjbatch.c"],
            extra_compile_args=["-O2", "-std=c11"],
            libraries=["m"] if sys.platform != "win32" else [],
            extra_link_args=["-pthread"] if sys.platform != "win32" else [],
            optional=True,
        )
    ],
    cmdclass={"build_ext": BuildMjbatch},
)
