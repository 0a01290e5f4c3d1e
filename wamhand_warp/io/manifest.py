"""Provenance manifest (``manifest.json``) of a run: versions, platform, git revision, seed, timing,
and the run's ``status`` (``running`` before the first step, then ``completed`` / ``interrupted`` /
``failed``). Written atomically (temp file + ``os.replace``): a reader never sees half a manifest."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

#: Distributions whose versions are recorded (None when not installed).
PACKAGES = ("wamhand-warp", "warp-lang", "newton", "mujoco", "mujoco-warp", "numpy", "rerun-sdk", "typer")
MANIFEST_NAME = "manifest.json"


_PROVENANCE: dict = {}  # what a process finds once (versions, git state): a run's last manifest reuses its first's


def package_versions(names=PACKAGES) -> dict[str, str | None]:
    key = ("packages", tuple(names))
    if key not in _PROVENANCE:
        _PROVENANCE[key] = _package_versions(names)
    return dict(_PROVENANCE[key])


def _package_versions(names) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        res = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def git_info(path: str | Path | None = None) -> dict[str, Any] | None:
    """``{"revision": <40 hex>, "dirty": bool}`` of the git work tree holding ``path`` (default: this
    package's source), or None when it is not in a repository (or git is missing). Asked once per
    process and folder: a run's manifests name the state of the code it started with."""
    cwd = Path(path) if path is not None else Path(__file__).resolve().parent
    if cwd.is_file():
        cwd = cwd.parent
    if not cwd.exists():
        return None
    key = ("git", str(cwd))
    if key not in _PROVENANCE:  # the tree of this process's code: asked once (two git calls, ~70 ms)
        _PROVENANCE[key] = _git_info(cwd)
    found = _PROVENANCE[key]
    return None if found is None else dict(found)


def _git_info(cwd: Path) -> dict[str, Any] | None:
    rev = _git(["rev-parse", "HEAD"], cwd)
    if not rev:
        return None
    status = _git(["status", "--porcelain", "--untracked-files=no"], cwd)
    return {"revision": rev, "dirty": bool(status) if status is not None else None}


def _jsonable(x: Any) -> Any:
    """Best-effort conversion of NumPy scalars / arrays, paths and tuples for json.dump."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def build_manifest(*, cfg_hash: str, seed: int, device: str, wall_time_s: float, extra: dict | None = None, repo_path=None,
                   status: str = "completed") -> dict:  # fmt: skip
    """The manifest as a dict (see :func:`write_manifest`)."""
    man: dict[str, Any] = {
        "status": str(status),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "cfg_hash": str(cfg_hash),
        "seed": int(seed),
        "device": str(device),
        "wall_time_s": float(wall_time_s),
        "python": sys.version.split()[0],
        "python_implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "packages": package_versions(),
    }
    git = git_info(repo_path)
    if git is not None:
        man["git"] = git
    if extra:
        man["extra"] = _jsonable(extra)
    return man


def write_manifest(
    out_dir: str | Path,
    *,
    cfg_hash: str,
    seed: int,
    device: str,
    wall_time_s: float,
    extra: dict | None = None,
    repo_path: str | Path | None = None,
    status: str = "completed",
) -> Path:
    """Write ``<out_dir>/manifest.json`` and return its path.

    Keys: ``status`` (``running`` | ``completed`` | ``interrupted`` | ``failed``), ``created_utc`` (ISO 8601, UTC), ``cfg_hash``, ``seed``, ``device``, ``wall_time_s``,
    ``python``, ``python_implementation``, ``platform``, ``machine``, ``cpu_count``, ``packages``
    ({distribution: version or None}), ``git`` ({``revision``, ``dirty``}; absent outside a git work
    tree; ``repo_path`` defaults to this package's source) and ``extra`` (when given).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    man = build_manifest(cfg_hash=cfg_hash, seed=seed, device=device, wall_time_s=wall_time_s, extra=extra,
                         repo_path=repo_path, status=status)  # fmt: skip
    from wamhand_warp.config import write_text_atomic

    return write_text_atomic(out_dir / MANIFEST_NAME, json.dumps(man, indent=2, sort_keys=False) + "\n")
