"""A small on-disk cache of start-up products (the set-up IK, the compiled MuJoCo scene).

Owns where they live (``$WAMHAND_CACHE/startup``, default ``~/.cache/wamhand_warp/startup``), how an
entry is keyed and written: the key is a SHA-256 over the caller's parts (the config that shapes the
product, e.g. the MJCF text and the scene config's repr), the package and library versions, and the
source of the modules that compute it, so an edit to any of them (or a new mujoco / newton) makes a
new entry. An entry is a folder written to a temporary name and renamed into place (a reader never
sees half an entry; two processes racing write the same bytes). Values are pickled, which keeps
float64 arrays exact: a cached product equals the computed one bit for bit (tested).

``WAMHAND_STARTUP_CACHE=0`` turns the cache off (every product is computed).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

#: Bump to invalidate every entry (a change of the entry format).
FORMAT = 1
_VERSIONS = ("mujoco", "newton", "warp-lang", "numpy")


def cache_root() -> Path:
    return Path(os.environ.get("WAMHAND_CACHE", Path.home() / ".cache" / "wamhand_warp")) / "startup"


def enabled() -> bool:
    return os.environ.get("WAMHAND_STARTUP_CACHE", "1").strip().lower() not in ("0", "false", "no", "off")


#: Where a library's version is read without scanning the installed distributions (slow: ~50 ms
#: each) when the module is already imported.
_MODULE_VERSION = {"mujoco": "mujoco", "warp-lang": "warp", "numpy": "numpy"}


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[str, ...]:
    from importlib import metadata

    out = [f"python={sys.version_info[:3]}"]
    for name in _VERSIONS:
        mod = sys.modules.get(_MODULE_VERSION.get(name, ""))
        version = getattr(mod, "__version__", None) if mod is not None else None
        if version is None:
            try:
                version = metadata.version(name)
            except metadata.PackageNotFoundError:
                version = "-"
        out.append(f"{name}={version}")
    return tuple(out)


def source_digest(modules: Iterable[str]) -> str:
    """SHA-256 of the source files of ``modules`` (dotted names), in the order given."""
    import importlib.util

    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = getattr(spec, "origin", None) if spec is not None else None
        h.update(name.encode())
        if origin and os.path.isfile(origin):
            h.update(Path(origin).read_bytes())
    return h.hexdigest()


def key(kind: str, parts: Iterable[str], modules: Iterable[str]) -> str:
    """The entry key of a product of ``kind`` from the text ``parts`` and the source of ``modules``."""
    from wamhand_warp.version import __version__

    h = hashlib.sha256()
    for item in (f"format={FORMAT}", kind, f"wamhand_warp={__version__}", *_versions(), source_digest(modules), *parts):
        h.update(item.encode())
        h.update(b"\0")
    return f"{kind}-{h.hexdigest()[:32]}"


def entry(name: str) -> Path:
    return cache_root() / name


def load(name: str) -> Path | None:
    """The folder of a complete entry, or None."""
    folder = entry(name)
    return folder if (folder / "done").is_file() else None


def store(name: str, write: Callable[[Path], None]) -> Path | None:
    """Create entry ``name`` with ``write(folder)`` (files into an empty folder), atomically; None
    (nothing cached, no error) when the cache folder cannot be written."""
    root = cache_root()
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    except OSError:
        return None
    try:
        write(tmp)
        (tmp / "done").write_text("ok\n")
        try:
            os.replace(tmp, entry(name))
        except OSError:  # another process made it first (a non-empty folder cannot be replaced)
            shutil.rmtree(tmp, ignore_errors=True)
        return load(name)
    except Exception:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def cached_value(kind: str, parts: Iterable[str], modules: Iterable[str], compute: Callable[[], Any]) -> Any:
    """``compute()``, or its pickled result from an earlier call with the same key."""
    if not enabled():
        return compute()
    name = key(kind, list(parts), list(modules))
    folder = load(name)
    if folder is not None:
        try:
            return pickle.loads((folder / "value.pkl").read_bytes())
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            pass  # unreadable: compute again (the entry stays; a new key replaces it after an edit)
    value = compute()
    store(name, lambda d: (d / "value.pkl").write_bytes(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)))
    return value


__all__ = ["cache_root", "cached_value", "enabled", "entry", "key", "load", "source_digest", "store"]
