"""A run folder that is consistent at every instant: its name, its lifecycle, its signals and faults.

- :func:`new_run_dir`: a default folder name (``runs/<timestamp>``) made with an exclusive ``mkdir``,
  so two runs started in the same second get two folders (the second gets ``-2``, and so on).
- :class:`RunFolder`: ``config.toml`` and ``manifest.json`` (``status: "running"``) are written before
  the first step; :meth:`RunFolder.finish` rewrites the manifest with ``completed`` / ``interrupted`` /
  ``failed``; :meth:`RunFolder.discard` removes what it wrote when the run never started (a bad input
  found by the build). Every file is written atomically (temp file + ``os.replace``).
- :class:`DeferSignals`: while the outputs are written, SIGINT / SIGTERM are recorded, not raised, so
  the files being written are finished; the caller then exits 130.
- :func:`os_error_line`: an ``OSError`` (disk full, name too long, read-only, permission) as one line.
"""

from __future__ import annotations

import errno
import math
import os
import signal
from datetime import datetime
from pathlib import Path

STATUSES = ("running", "completed", "interrupted", "failed")

from wamhand_warp.config import write_text_atomic  # noqa: E402


def json_safe(x):
    """A copy with non-finite floats (a diverged world's NaN slip) as None: summary.json is strict JSON."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def new_run_dir(parent: str | os.PathLike = "runs", prefix: str = "", *, now: datetime | None = None) -> Path:
    """Create and return ``parent/<prefix><YYYYmmdd-HHMMSS>`` (``-2``, ``-3``, ... when taken).

    The folder is made with an exclusive ``mkdir``: two processes never get the same one."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    stem = prefix + (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    for i in range(1, 10_000):
        path = parent / (stem if i == 1 else f"{stem}-{i}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(errno.EEXIST, "no free run folder name", str(parent / stem))


def os_error_line(exc: BaseException, what: str = "", folder: str | os.PathLike | None = None) -> str:
    """One line for a fault while writing: what failed, the file, the reason in words (an ``OSError``'s
    errno; for another error, its type and message, and "the disk is full" when ``folder``'s file
    system has less than 1 MiB free)."""
    reasons = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
               errno.ENAMETOOLONG: "the file name is too long", errno.EROFS: "the file system is read-only",
               errno.EACCES: "permission denied", errno.EPERM: "operation not permitted",
               errno.ENOENT: "no such file or folder"}  # fmt: skip
    head = f"{what}: " if what else ""
    if isinstance(exc, OSError) and exc.errno is not None:
        reason = reasons.get(exc.errno, exc.strerror or str(exc))
        name = f" {str(exc.filename)!r}" if exc.filename is not None else ""
        verb = "cannot write" if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES) else "failed on"
        return f"{head}{verb}{name}: {reason}"
    text = " ".join(str(exc).split())[:160]
    if folder is not None:
        import shutil

        try:
            if shutil.disk_usage(folder).free < 1024**2:
                return f"{head}cannot write into {str(folder)!r}: the disk is full ({type(exc).__name__}: {text})"
        except OSError:
            pass
    return f"{head}{type(exc).__name__}: {text}"


class RunFolder:
    """The lifecycle of one run folder: :meth:`start` -> :meth:`finish` (or :meth:`discard`)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.written: list[Path] = []
        self._manifest_args: dict = {}
        self.error: OSError | None = None

    def start(self, cfg, *, extra: dict | None = None) -> None:
        """Write ``config.toml`` and a manifest saying ``running`` (both atomically)."""
        from wamhand_warp.config import config_hash, dumps_config_file

        from wamhand_warp import phases

        self.path.mkdir(parents=True, exist_ok=True)
        self._token = phases.on_interrupt(self._interrupted)  # an interrupt from here on: "interrupted"
        self.written.append(write_text_atomic(self.path / "config.toml", dumps_config_file(cfg)))
        self._manifest_args = {"cfg_hash": config_hash(cfg), "seed": cfg.sim.seed, "device": cfg.sim.device}
        self._extra = dict(extra or {})
        self.written.append(self._write_manifest("running", 0.0, {}))

    def _interrupted(self, phase: str) -> str:
        """What an interrupt that the command did not handle itself does: before the manifest exists,
        remove what was written (nothing looks like a run); after, the manifest says "interrupted"."""
        if not self._manifest_args or not (self.path / "manifest.json").is_file():
            self.discard()
            return f"nothing kept in {self.path}"
        if self.finish("interrupted", extra={"interrupted_while": phase}) is None:
            return f"{self.path}: manifest.json could not be rewritten (it says \"running\")"
        return f"{self.path}/manifest.json says \"interrupted\""

    def _write_manifest(self, status: str, wall_time_s: float, extra: dict) -> Path:
        from wamhand_warp.io.manifest import write_manifest

        return write_manifest(self.path, wall_time_s=wall_time_s, status=status, extra={**self._extra, **extra},
                              **self._manifest_args)  # fmt: skip

    def finish(self, status: str, *, wall_time_s: float = 0.0, extra: dict | None = None) -> Path | None:
        """Rewrite the manifest with the final ``status``; None when even that cannot be written (a
        full disk: the manifest then still says ``running``, the one line says why)."""
        if status not in STATUSES:
            raise ValueError(f"status: expected one of {', '.join(STATUSES)}, got {status!r}")
        self._forget()
        try:
            return self._write_manifest(status, wall_time_s, dict(extra or {}))
        except OSError as exc:
            self.error = exc  # what the caller's one line names
            return None

    def _forget(self) -> None:
        token = getattr(self, "_token", None)
        if token is not None:
            from wamhand_warp import phases

            phases.done(token)
            self._token = None

    def discard(self) -> None:
        """Remove what :meth:`start` wrote (and the folder when it is then empty): nothing written; also
        MuJoCo's log of a build that failed (the error line says what went wrong)."""
        from wamhand_warp.engines.mujoco_log import LOG_NAME

        self._forget()
        for p in [*self.written, self.path / LOG_NAME]:
            try:
                p.unlink()
            except OSError:
                pass
        for tmp in self.path.glob(".*.tmp"):
            try:
                tmp.unlink()
            except OSError:
                pass
        from wamhand_warp.io.folder_lock import release_folder

        release_folder(self.path)
        try:
            self.path.rmdir()
        except OSError:
            pass


class SignalCatcher:
    """Installs :meth:`_handler` for SIGINT and SIGTERM inside a ``with`` block and puts the previous
    handlers back after it; ``self.signal`` is the first signal caught (calling the object says
    whether one came). Subclasses say what a signal does."""

    def __init__(self, first: int | None = None):
        self.signal = first
        self._old: dict = {}

    def __call__(self) -> bool:
        return self.signal is not None

    def _handler(self, signum, frame):  # pragma: no cover - overridden
        raise NotImplementedError

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


class DeferSignals(SignalCatcher):
    """SIGINT / SIGTERM recorded (``self.signal``, ``self.count``), not raised, inside the ``with`` block."""

    def __init__(self, first: int | None = None):
        super().__init__(first)
        self.count = 0

    def _handler(self, signum, frame):
        from wamhand_warp import phases

        phases.note_signal(signum)
        self.count += 1
        if self.signal is None:
            self.signal = signum


__all__ = ["DeferSignals", "RunFolder", "SignalCatcher", "STATUSES", "new_run_dir", "os_error_line"]
