"""MuJoCo's own log kept with the run it belongs to.

MuJoCo reports a world that blows up ("Nan, Inf or huge value in QACC at DOF 1. The simulation is
unstable."), a full contact or constraint buffer and the like through its log: by default a line on
stderr, between the progress lines, and a line appended to ``MUJOCO_LOG.TXT`` in the working folder,
whatever that is. A run or a sweep instead keeps these lines in ``mujoco_log.txt`` in its own folder
(:func:`keep_in`), and the CLI names the file and counts its lines at the end (:func:`summary_line`);
a diverged world is flagged in the results either way (the engines check every world's state).

MuJoCo's log configuration (``mjLogConfig``) is one per process: a sweep's chunk routes the log of the
process it runs in (a ``--jobs`` or Ray worker: :func:`route`), where the sweep's folder is on that
machine; on a Ray node elsewhere MuJoCo's defaults stay.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

LOG_NAME = "mujoco_log.txt"
_PATH_MAX = 1023  # mjLogConfig.logfile is a char[1024]
_DEFAULT = (True, True, "MUJOCO_LOG.TXT")  # MuJoCo's own: console, file, MUJOCO_LOG.TXT in the working folder
_STAMP = re.compile(r"^(WARNING|ERROR|INFO|DEBUG)\s+\w{3} \w{3}\s+\d+ [\d:]+ \d{4}:\s*")


def keep_in(folder: str | os.PathLike) -> Path:
    """From now on, MuJoCo's log of this process goes to ``folder/mujoco_log.txt`` (not to the console,
    not to the working folder); returns that path. :func:`restore` undoes it."""
    path = Path(folder).resolve() / LOG_NAME
    route(path)
    return path


def route(path: str | os.PathLike) -> bool:
    """Point this process's MuJoCo log at ``path``, console off; False (nothing changed) where its folder
    is not on this machine or the path is too long for MuJoCo."""
    target = str(path)
    if len(target.encode()) > _PATH_MAX or not os.path.isdir(os.path.dirname(target) or "."):
        return False
    _set(False, True, target)
    return True


def restore() -> None:
    """MuJoCo's default log again: the console and ``MUJOCO_LOG.TXT`` in the working folder."""
    if "mujoco" in sys.modules:  # else nothing here has routed it
        _set(*_DEFAULT)


def _set(console: bool, to_file: bool, logfile: str) -> None:
    import mujoco

    cfg = mujoco.MjLogConfig.get()
    if (bool(cfg.logto_console), bool(cfg.logto_file), cfg.logfile) == (console, to_file, logfile):
        return
    cfg.logto_console, cfg.logto_file, cfg.logfile = console, to_file, logfile
    cfg.set()


def read(folder: str | os.PathLike) -> list[str]:
    """The lines MuJoCo logged into ``folder`` (its timestamps kept; blank lines left out), [] when none."""
    try:
        text = (Path(folder) / LOG_NAME).read_text(errors="replace")
    except OSError:
        return []
    return [ln for ln in text.splitlines() if ln.strip()]


def summary_line(folder: str | os.PathLike) -> str | None:
    """One line for the end of a command: how many lines MuJoCo logged, the first one, and where they
    all are; None when it logged nothing."""
    lines = read(folder)
    if not lines:
        return None
    first = _STAMP.sub("", lines[0]).strip()
    what = "one line" if len(lines) == 1 else f"{len(lines)} lines, the first"
    return f"MuJoCo logged {what}: {first!r} (all in {Path(folder) / LOG_NAME})"
