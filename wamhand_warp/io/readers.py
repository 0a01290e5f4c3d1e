"""Readers that survive damage: every file a command reads back is checked first, and a damaged one is
refused in one line naming the file, what is wrong with it, and the fix.

- :func:`read_json_object`: UTF-8, valid JSON, an object, the keys a reader needs with their types.
- :func:`read_parquet_rows` / :func:`check_parquet`: the footer (a truncated file has none), the
  schema (the columns a reader needs), then the data pages.
- :func:`check_h5`: HDF5 opens (h5py's own checks of the superblock and the object headers).
- :func:`verify_rrd`: rerun's own verification (``rerun rrd verify``: the RRD footer and every
  message decodes); without the ``rerun`` executable, the file's magic bytes only.

Each raises :class:`DamagedFile` (a ``ValueError``: the CLI's one line and exit 2).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any


class DamagedFile(ValueError):
    """A file a reader needs is damaged (truncated, binary, of the wrong shape)."""


def _say(path, problem: str, fix: str) -> DamagedFile:
    return DamagedFile(f"{path}: {problem}; {fix}")


def _short(exc: BaseException, n: int = 120) -> str:
    return " ".join(str(exc).split())[:n]


def _type_name(t) -> str:
    if isinstance(t, tuple):
        return " or ".join(_type_name(x) for x in t)
    return {dict: "an object", list: "a list", str: "a string", bool: "true/false", int: "an integer",
            float: "a number"}.get(t, getattr(t, "__name__", str(t)))  # fmt: skip


def _json_type(v) -> str:
    if v is None:
        return "null"
    return {dict: "an object", list: "a list", str: "a string", bool: "true/false", int: "an integer",
            float: "a number"}.get(type(v), type(v).__name__)  # fmt: skip


def read_json_object(path: str | os.PathLike, fix: str, required: Mapping[str, Any] | None = None) -> dict:
    """The JSON object in ``path``; ``required``: ``{key: type or tuple of types}`` the reader needs
    (numbers: ``(int, float)``; bool is never an int here)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _say(path, f"cannot be read ({exc.strerror or exc})", fix) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _say(path, f"is not JSON text (a binary byte 0x{data[exc.start]:02x} at offset {exc.start})", fix) from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        what = "is empty" if not text.strip() else f"is not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
        raise _say(path, what, fix) from None
    if not isinstance(obj, dict):
        raise _say(path, f"expected a JSON object, got {_json_type(obj)}", fix)
    for key, want in (required or {}).items():
        if key not in obj:
            raise _say(path, f"has no key {key!r} (not a file this wamhand wrote, or cut short)", fix)
        v = obj[key]
        kinds = want if isinstance(want, tuple) else (want,)
        if (isinstance(v, bool) and bool not in kinds) or not isinstance(v, kinds):
            raise _say(path, f"{key!r}: expected {_type_name(want)}, got {_json_type(v)}", fix)
    return obj


def check_parquet(path: str | os.PathLike, fix: str, columns: tuple[str, ...] = ()):
    """The Arrow schema of the Parquet file ``path`` (its footer read and checked), with ``columns``."""
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except OSError as exc:
        if getattr(exc, "errno", None) is not None:
            raise _say(path, f"cannot be read ({exc.strerror or exc})", fix) from None
        raise _say(path, f"is not a whole Parquet file ({_short(exc)})", fix) from None
    except Exception as exc:  # noqa: BLE001 - pyarrow raises ArrowInvalid and kin for a damaged footer
        raise _say(path, f"is not a whole Parquet file ({type(exc).__name__}: {_short(exc)})", fix) from None
    missing = [c for c in columns if c not in schema.names]
    if missing:
        raise _say(path, f"has no column(s) {', '.join(missing)} (not a sweep table)", fix)
    return schema


def read_parquet_table(path: str | os.PathLike, fix: str, columns: tuple[str, ...] = ("id",)):
    """The table of ``path``, footer, schema and every data page checked."""
    import pyarrow.parquet as pq

    check_parquet(path, fix, columns)
    try:
        return pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - a damaged data page: ArrowInvalid, OSError, ...
        raise _say(path, f"has damaged data ({type(exc).__name__}: {_short(exc)})", fix) from None


def read_parquet_rows(path: str | os.PathLike, fix: str, columns: tuple[str, ...] = ("id",)) -> list[dict]:
    """The rows of ``path`` (see :func:`read_parquet_table`)."""
    return read_parquet_table(path, fix, columns).to_pylist()


def check_h5(path: str | os.PathLike, fix: str) -> None:
    """``path`` opens as HDF5 (h5py's checks)."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as fh:
            list(fh.keys())
    except Exception as exc:  # noqa: BLE001 - OSError "file signature not found", "truncated file", ...
        raise _say(path, f"is not a whole HDF5 file ({_short(exc)})", fix) from None


#: The first bytes of every rerun .rrd file (the version digit follows).
RRD_MAGIC = b"RRF"


def verify_rrd(path: str | os.PathLike, fix: str, timeout_s: float = 120.0) -> str:
    """``rerun rrd verify`` on ``path`` (rerun's own checks: the footer and every message); returns how it
    was checked. Without the ``rerun`` executable: the magic bytes only (and says so)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise _say(path, f"cannot be read ({exc.strerror or exc})", fix) from None
    if magic[:3] != RRD_MAGIC:
        raise _say(path, "is not a rerun recording (.rrd: no RRF header)", fix)
    exe = shutil.which("rerun")
    if exe is None:
        return "header only (the rerun executable is not on PATH)"
    try:
        res = subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=timeout_s,
                             stdin=subprocess.DEVNULL)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"header only (rerun rrd verify did not run: {_short(exc, 60)})"
    if res.returncode != 0:
        said = [ln.strip() for ln in (res.stderr + res.stdout).splitlines() if str(path) in ln or "rror" in ln]
        reason = said[0].replace(f'"{path}": ', "").replace(f"{path}: ", "") if said else f"exit {res.returncode}"
        raise _say(path, f"is damaged: rerun rrd verify says {reason!r}", fix)
    return "rerun rrd verify"


__all__ = ["DamagedFile", "check_h5", "check_parquet", "read_json_object", "read_parquet_rows", "read_parquet_table",
           "verify_rrd"]
