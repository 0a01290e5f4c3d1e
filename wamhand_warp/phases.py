"""The phase a command is in, what an interrupt must finish, and the test hooks of both.

Every command names its phases as it enters them (:func:`enter`: ``config``, ``device check``,
``folder``, ``build``, ``IK``, ``loop``, ``outputs``, ``chunks``, ``chunk write``, ``replay set-up``,
``checks``); an interrupt's one line names the phase it came in. :func:`install` is the first line of
the ``wamhand`` command: SIGINT and SIGTERM raise ``KeyboardInterrupt`` from then on, before the config
is read (an inherited *ignored* SIGINT, as ``cmd &`` in a script or nohup gives, is overridden too: a
SIGINT sent to wamhand always stops it, in run, sweep, replay and validate alike). A folder that a
command made registers what an interrupt must do to it (:func:`on_interrupt`: write its manifest
"interrupted", or remove it while it is empty); :func:`finish_interrupted` runs those, newest first.

Test hooks (environment variables, read at each call; unset in normal use; they act only in the
process that called :func:`install`, the command's own, never in its worker processes):

- ``WAMHAND_TEST_SIGNAL_AT=<phase>[:SIGINT|SIGTERM]``: the process sends itself the signal (default
  SIGTERM) as it first enters ``<phase>``, so an interrupt lands at that phase boundary deterministically.
- ``WAMHAND_TEST_FAULT_AT=<phase>:ENOSPC|EIO``: the first file write of ``<phase>`` fails with that
  errno; ``write<N>:ENOSPC`` fails the N-th write of the process (1-based), whatever its phase.
- ``WAMHAND_TEST_WRITES_LOG=<file>``: every write checked is appended there (``N<TAB>phase<TAB>path``),
  so a test can count the writes of a command and then fail each in turn.
"""

from __future__ import annotations

import errno
import os
import signal
from collections.abc import Callable

SIGNAL_ENV = "WAMHAND_TEST_SIGNAL_AT"
FAULT_ENV = "WAMHAND_TEST_FAULT_AT"
WRITES_LOG_ENV = "WAMHAND_TEST_WRITES_LOG"
FAULTS = {"ENOSPC": errno.ENOSPC, "EIO": errno.EIO}

_state: dict = {"phase": "start", "signal": None, "writes": 0, "faulted": set(), "signalled": set()}
_finishers: list[tuple[int, Callable[[str], str | None]]] = []
_next_token = [0]


def current() -> str:
    """The phase the command is in."""
    return _state["phase"]


def caught_signal() -> int | None:
    """The first signal the handler of :func:`install` caught (None when none)."""
    return _state["signal"]


def signal_name(signum: int | None = None) -> str:
    signum = signum if signum is not None else _state["signal"]
    return signal.Signals(signum).name if signum else "signal"


def _raise(signum, frame):
    note_signal(signum)
    raise KeyboardInterrupt


def note_signal(signum: int) -> None:
    """Record ``signum`` as the command's first signal (a handler of a command's own, e.g. the loop's
    stop flag, calls it) unless one was recorded already."""
    if _state["signal"] is None:
        _state["signal"], _state["signal_phase"] = signum, _state["phase"]


def signal_phase() -> str:
    """The phase the first signal came in (the current phase when none came)."""
    return _state.get("signal_phase") or _state["phase"]


def install() -> None:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` (the first one is recorded); the first line of the
    command, so that no phase runs with a default or ignored handler."""
    _state["pid"] = os.getpid()  # the test hooks act in this process only, not in its workers
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _raise)


def raise_interrupt(signum, frame) -> None:
    """The handler of :func:`install`, for a command that puts it back after its own."""
    _raise(signum, frame)


def enter(phase: str) -> None:
    """Enter ``phase`` (and deliver the test signal of ``WAMHAND_TEST_SIGNAL_AT`` when it names it)."""
    _state["phase"] = phase
    spec = os.environ.get(SIGNAL_ENV)
    if spec and _state.get("pid") == os.getpid():
        at, _, name = spec.partition(":")
        if at == phase and phase not in _state["signalled"]:  # once: a phase entered again is not signalled again
            _state["signalled"].add(phase)
            os.kill(os.getpid(), getattr(signal, name or "SIGTERM"))


def before_write(path) -> None:
    """Called by every writer before it writes ``path``: counts the write and raises the test fault of
    ``WAMHAND_TEST_FAULT_AT`` when it names this write (an ``OSError`` like the real one)."""
    if _state.get("pid") != os.getpid():  # a worker process (figures, chunks): no hook
        return
    _state["writes"] += 1
    n, phase = _state["writes"], _state["phase"]
    log = os.environ.get(WRITES_LOG_ENV)
    if log:
        with open(log, "a", encoding="utf-8") as fh:
            fh.write(f"{n}\t{phase}\t{path}\n")
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    at, _, name = spec.rpartition(":")
    if name not in FAULTS:
        return
    hit = at == f"write{n}" or (at == phase and phase not in _state["faulted"])
    if hit:
        _state["faulted"].add(phase)
        code = FAULTS[name]
        raise OSError(code, os.strerror(code), str(path))


def on_interrupt(fn: Callable[[str], str | None]) -> int:
    """Register ``fn(phase) -> note``, run by :func:`finish_interrupted`; returns a token for :func:`done`."""
    _next_token[0] += 1
    _finishers.append((_next_token[0], fn))
    return _next_token[0]


def done(token: int) -> None:
    """Forget the finisher of ``token`` (its folder is finished or gone)."""
    _finishers[:] = [(t, f) for t, f in _finishers if t != token]


def finish_interrupted() -> list[str]:
    """Run every registered finisher, newest first (each once), with further signals deferred; returns
    their notes (what each left: "manifest.json says interrupted", "nothing written")."""
    phase = current()
    notes = []
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while _finishers:
            _, fn = _finishers.pop()
            try:
                note = fn(phase)
            except Exception as exc:  # noqa: BLE001 - a full disk while finishing: say it, finish the rest
                note = f"could not finish ({type(exc).__name__}: {exc})"
            if note:
                notes.append(note)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return notes


def reset() -> None:
    """Forget the phase, the signal, the write count and the finishers (tests running commands in-process)."""
    _state.update(phase="start", signal=None, signal_phase=None, writes=0, faulted=set(), signalled=set())
    _finishers.clear()


__all__ = ["FAULTS", "before_write", "caught_signal", "current", "done", "enter", "finish_interrupted", "install",
           "note_signal", "on_interrupt", "raise_interrupt", "reset", "signal_name", "signal_phase"]
