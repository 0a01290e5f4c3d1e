"""Loader of the native stepping library ``mjbatch`` (``native/mjbatch.c``) and its ctypes mirror.

Light on purpose (ctypes and mujoco only, no Warp): the configuration asks :func:`native_available`
which CPU engine "auto" stands for. Where the library comes from, first found wins:

1. the package extension ``wamhand_warp/engines/_mjbatch*.so`` that ``pip install`` builds (setup.py)
   against the headers of the pinned mujoco wheel;
2. in a source tree without that build (``PYTHONPATH`` checkouts, worktrees): compiled at first use
   with the system C compiler and cached under ``$WAMHAND_CACHE`` (default ``~/.cache/wamhand_warp``),
   keyed by the source and mujoco version.

Either is loaded after mujoco's own ``libmujoco`` (``RTLD_GLOBAL``: the library's dependency resolves
to the one the mujoco package ships, wherever the library sits), then checked: ABI number, the mujoco
header version it was compiled with against ``mujoco.mj_version()``, and ``sizeof`` and every field
offset of the io struct against the ctypes mirror :class:`IO`. Any failure is a
:class:`NativeBuildError` whose reason is kept; ``WAMHAND_NATIVE=off`` disables the library.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

#: Version of the C interface (wh_abi)
ABI = 6
#: wh_step's error codes (negative returns)
STEP_ERRORS = {-1: "no io bound", -2: "the thread pool did not finish the step within the timeout",
               -3: "an earlier step timed out (the engine is unusable)"}  # fmt: skip


class NativeBuildError(RuntimeError):
    """The native stepping library is not available: no built extension and it could not be compiled
    (no C compiler), it does not match the installed mujoco, or ``WAMHAND_NATIVE=off``."""


def _cache_dir() -> Path:
    return Path(os.environ.get("WAMHAND_CACHE", Path.home() / ".cache" / "wamhand_warp"))


_LIB = None
_LIB_ERROR: NativeBuildError | None = None
#: Where the loaded library came from: "extension" (built at install) or "compiled" (first-use build)
LIB_SOURCE: str | None = None


def _mujoco_lib_files(mj_dir: Path) -> list[Path]:
    return sorted(mj_dir.glob("libmujoco.so*")) or sorted(mj_dir.glob("libmujoco*.dylib")) or sorted(mj_dir.glob("mujoco*.dll"))


def extension_path() -> Path | None:
    """The package extension built at install time (``_mjbatch`` + this interpreter's suffix), if any."""
    from importlib.machinery import EXTENSION_SUFFIXES

    here = Path(__file__).resolve().parent
    for suffix in EXTENSION_SUFFIXES:
        cand = here / f"_mjbatch{suffix}"
        if cand.is_file():
            return cand
    return None


def _compile_in_cache(mj_dir: Path, libs: list[Path]) -> Path:
    import mujoco

    src = resources.files("wamhand_warp").joinpath("engines/native/mjbatch.c").read_bytes()
    if not (mj_dir / "include" / "mujoco" / "mujoco.h").exists():
        raise NativeBuildError(f"mujoco {mujoco.__version__}: no headers in {mj_dir}")
    key = hashlib.sha256(src + mujoco.__version__.encode() + str(libs[0]).encode()).hexdigest()[:16]
    out = _cache_dir() / f"mjbatch-{key}.so"
    if out.exists():
        return out
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise NativeBuildError("no built extension and no C compiler (cc, gcc or clang) on PATH")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        c_file = Path(tmp) / "mjbatch.c"
        c_file.write_bytes(src)
        tmp_out = Path(tmp) / out.name
        cmd = [cc, "-O2", "-std=c11", "-shared", "-fPIC", f"-I{mj_dir / 'include'}", str(c_file),
               str(libs[0]), f"-Wl,-rpath,{mj_dir}", "-lpthread", "-lm", "-o", str(tmp_out)]  # fmt: skip
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise NativeBuildError(f"compiling mjbatch.c failed: {exc}") from None
        if res.returncode != 0:
            raise NativeBuildError(f"compiling mjbatch.c failed: {res.stderr.strip().splitlines()[-1:]}")
        # atomic: parallel sweep workers may compile at the same time
        fd, tmp_final = tempfile.mkstemp(dir=out.parent, suffix=".so")
        os.close(fd)
        shutil.copyfile(tmp_out, tmp_final)
        os.replace(tmp_final, out)
    return out


def check_io_layout(lib: ctypes.CDLL) -> None:
    """Compare every field offset, the field count and ``sizeof(wh_io)`` the library reports with
    :class:`IO`; NativeBuildError naming the first field that differs."""
    names = [name for name, _ in IO._fields_]
    want = [getattr(IO, name).offset for name in names]
    buf = (ctypes.c_longlong * 64)()
    lib.wh_io_layout.restype = ctypes.c_int
    lib.wh_io_layout.argtypes = [ctypes.c_void_p, ctypes.c_int]
    n = lib.wh_io_layout(buf, 64)
    size, got = int(buf[0]), [int(x) for x in buf[1:n]]
    for name, g, w in zip(names, got, want):
        if g != w:
            raise NativeBuildError(f"mjbatch io struct layout differs from its ctypes mirror at {name}: "
                                   f"offset {g} in C, {w} in ctypes")  # fmt: skip
    if len(got) != len(want) or size != ctypes.sizeof(IO):
        raise NativeBuildError(f"mjbatch io struct layout differs from its ctypes mirror: {len(got)} fields, "
                               f"sizeof {size} in C; {len(want)} fields, sizeof {ctypes.sizeof(IO)} in ctypes")  # fmt: skip


def native_library() -> ctypes.CDLL:
    """The ``mjbatch`` library: the built extension, else compiled once per source + mujoco version.

    Raises:
        NativeBuildError: none available (the reason is remembered: later calls raise it at once).
    """
    global _LIB, _LIB_ERROR, LIB_SOURCE
    if _LIB is not None:
        return _LIB
    if _LIB_ERROR is not None:
        raise _LIB_ERROR
    try:
        _LIB, LIB_SOURCE = _load_library()
    except NativeBuildError as exc:
        _LIB_ERROR = exc
        raise
    return _LIB


def _load_library():
    if os.environ.get("WAMHAND_NATIVE", "").strip().lower() in ("0", "off", "no", "false"):
        raise NativeBuildError("disabled by WAMHAND_NATIVE=off")
    import mujoco

    mj_dir = Path(mujoco.__file__).parent
    libs = _mujoco_lib_files(mj_dir)
    if not libs:
        raise NativeBuildError(f"mujoco {mujoco.__version__}: no libmujoco in {mj_dir}")
    # mujoco's own libmujoco first, globally: the extension's dependency then resolves to it wherever
    # the extension sits (site-packages, an in-place build, a cache)
    try:
        ctypes.CDLL(str(libs[0]), mode=getattr(os, "RTLD_GLOBAL", 0) | getattr(os, "RTLD_NOW", 0))
    except OSError as exc:
        raise NativeBuildError(f"cannot load {libs[0]}: {exc}") from None
    ext = extension_path()
    path, source = (ext, "extension") if ext is not None else (_compile_in_cache(mj_dir, libs), "compiled")
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeBuildError(f"cannot load {path}: {exc}") from None
    try:
        lib.wh_abi.restype = ctypes.c_int
        abi = lib.wh_abi()
        if abi != ABI:
            raise NativeBuildError(f"{path.name}: mjbatch ABI {abi}, expected {ABI} (reinstall the package)")
        lib.wh_mujoco_header_version.restype = ctypes.c_int
        header = lib.wh_mujoco_header_version()
    except AttributeError as exc:
        raise NativeBuildError(f"{path.name}: not an mjbatch library of ABI {ABI}: {exc}") from None
    if header != mujoco.mj_version():
        raise NativeBuildError(f"{path.name} was built against mujoco headers {header}, the installed mujoco "
                               f"is {mujoco.mj_version()} ({mujoco.__version__}): reinstall wamhand-warp")  # fmt: skip
    check_io_layout(lib)
    lib.wh_create.restype = ctypes.c_void_p
    lib.wh_create.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_int)]
    lib.wh_thread_count.restype = ctypes.c_int
    lib.wh_thread_count.argtypes = [ctypes.c_void_p]
    lib.wh_set_timeout.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.wh_set_io.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.wh_set_models.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.wh_set_scratch.restype = ctypes.c_int
    lib.wh_set_scratch.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.wh_step.restype = ctypes.c_int
    lib.wh_step.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.wh_refresh.argtypes = [ctypes.c_void_p]
    lib.wh_destroy.argtypes = [ctypes.c_void_p]
    lib.wh_export_bodies.argtypes = [ctypes.c_void_p]
    lib.wh_gather.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    lib.wh_test_fault.argtypes = [ctypes.c_int]
    return lib, source


def native_unavailable_reason() -> str | None:
    """Why :func:`native_library` fails (None when it loads)."""
    try:
        native_library()
        return None
    except NativeBuildError as exc:
        return str(exc)


def native_available() -> bool:
    """Whether :func:`native_library` loads (without raising)."""
    try:
        native_library()
        return True
    except NativeBuildError:
        return False


_P = ctypes.c_void_p


class IO(ctypes.Structure):
    """Mirror of ``wh_io`` in mjbatch.c (same field order)."""

    _fields_ = [
        ("arm_qpos", ctypes.c_int * 7), ("arm_dof", ctypes.c_int * 7),
        ("hand_qpos", ctypes.c_int * 8), ("hand_dof", ctypes.c_int * 8),
        ("obj_qpos", ctypes.c_int), ("obj_dof", ctypes.c_int),
        ("palm_body", ctypes.c_int), ("obj_body", ctypes.c_int),
        ("pad_body", ctypes.c_int * 4),
        ("body_count", ctypes.c_int), ("bodies", _P), ("geom_role", _P), ("max_contacts", ctypes.c_int),
        ("tau", _P), ("push", _P),
        ("time", _P), ("arm_q", _P), ("arm_qd", _P), ("hand_q", _P), ("hand_qd", _P),
        ("contact_count", _P), ("contact_pad", _P), ("contact_point", _P), ("contact_normal", _P),
        ("contact_force_n", _P), ("contact_force_t", _P), ("pad_pose", _P), ("wrist_wrench", _P),
        ("sensor_pose", _P), ("palm_pose", _P), ("object_pose", _P), ("object_twist", _P), ("env_force", _P),
        ("body_pose", _P), ("status", _P),
    ]  # fmt: skip


__all__ = ["ABI", "IO", "NativeBuildError", "check_io_layout", "extension_path", "native_available", "native_library",
           "native_unavailable_reason"]
