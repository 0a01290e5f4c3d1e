"""One writer per folder: an advisory lock (``fcntl.flock``) on ``<folder>/.wamhand.lock``.

Run, sweep (new, resumed, refined) and replay take it on the folder they write before they write
anything, and release it on any exit (the kernel drops a ``flock`` when its process dies, even by
``kill -9``). The file holds the holder's PID and command line:

- a second writer is refused with one line naming that PID (:class:`FolderLocked`, a ``ValueError``:
  the CLI's exit 2);
- a lock file whose process is gone (killed: nothing released it) is taken over, and the takeover is
  said (:attr:`FolderLock.took_over`).

A process may take the same folder's lock again (the CLI first, then the library it calls): the second
take is a no-op. Where ``flock`` is missing (not POSIX), the lock is skipped.
"""

from __future__ import annotations

import atexit
import os
import sys
from pathlib import Path

LOCK_NAME = ".wamhand.lock"

_held: dict[str, FolderLock] = {}


class FolderLocked(ValueError):
    """Another live process holds the folder's lock."""


def _describe(text: str) -> tuple[int | None, str]:
    first, _, rest = text.partition("\n")
    try:
        pid = int(first.strip())
    except ValueError:
        pid = None
    return pid, rest.strip()


class FolderLock:
    """The lock of one folder, held from :meth:`acquire` to :meth:`release` (or the process's end)."""

    def __init__(self, folder: str | os.PathLike, what: str = "folder"):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.what = what
        self.fd: int | None = None
        #: The PID of a dead holder whose lock was taken over (None: the lock was free).
        self.took_over: int | None = None

    def acquire(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
                os.close(fd)
                pid, cmd = _describe(text)
                who = f"process {pid}" if pid is not None else "another process"
                raise FolderLocked(f"{self.what}: {self.folder} is being written by {who}"
                                   f"{f' ({cmd})' if cmd else ''}; wait for it to end, or stop it"
                                   f"{f' (kill {pid})' if pid is not None else ''}, then try again") from None  # fmt: skip
            try:  # the file we locked may have been removed by its releasing holder meanwhile: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        old_pid, _ = _describe(os.pread(fd, 4096, 0).decode("utf-8", "replace"))
        if old_pid is not None and old_pid != os.getpid():
            self.took_over = old_pid
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n{' '.join(['wamhand', *sys.argv[1:]])[:300]}\n".encode(), 0)
        self.fd = fd
        atexit.register(self.release)
        return self

    def release(self) -> None:
        """Remove the lock file and drop the lock (what a later writer then finds free, not stale)."""
        if self.fd is None:
            return
        try:
            os.ftruncate(self.fd, 0)
            os.unlink(self.path)
        except OSError:
            pass
        try:
            os.close(self.fd)  # drops the flock
        except OSError:
            pass
        self.fd = None
        _held.pop(str(self.folder.resolve()), None)


def lock_folder(folder: str | os.PathLike, what: str = "folder", say=None) -> FolderLock:
    """Take ``folder``'s lock for this process (again: a no-op) or raise :class:`FolderLocked` naming the
    holder's PID; ``say(line)`` gets the one line of a stale lock taken over."""
    key = str(Path(folder).resolve())
    if key in _held and _held[key].fd is not None:
        return _held[key]
    lock = FolderLock(folder, what).acquire()
    _held[key] = lock
    if lock.took_over is not None and say is not None:
        say(f"{what}: took over the lock of {folder} from process {lock.took_over}, which is no longer running "
            f"(it was killed before it released it)")  # fmt: skip
    return lock


def holds(folder: str | os.PathLike) -> bool:
    """Whether this process holds ``folder``'s lock."""
    lock = _held.get(str(Path(folder).resolve()))
    return lock is not None and lock.fd is not None


def release_folder(folder: str | os.PathLike) -> None:
    """Release this process's lock of ``folder`` (if it holds one), e.g. before the folder is removed."""
    lock = _held.get(str(Path(folder).resolve()))
    if lock is not None:
        lock.release()


def release_all() -> None:
    """Release every lock this process holds (the end of a command)."""
    for lock in list(_held.values()):
        lock.release()


__all__ = ["LOCK_NAME", "FolderLock", "FolderLocked", "holds", "lock_folder", "release_all", "release_folder"]
