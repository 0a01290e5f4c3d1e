"""The processes that draw a run's figures and write its recording while the main process does the rest.

Owns the code that runs in those children and the atomic writes they share with the main process:

- :func:`serve`: the entry point of an output worker (:class:`wamhand_warp.io.output_pool.OutputPool`
  starts them, ``spawn``-ed: a fresh interpreter, safe while the native thread pool of the MuJoCo C
  engine lives, unlike ``fork``). It imports nothing heavy at import time (no Warp); once started it
  imports Matplotlib (and Rerun, for the worker that writes the recording) and draws a throw-away
  figure, while the parent is still simulating, then does the tasks the parent sends it, one at a time,
  and answers each with one message. It ignores SIGINT / SIGTERM (the parent decides what an
  interruption finishes) and reports a failed write as a message (an ``OSError``'s errno, strerror and
  file name), never a traceback. It exits when the parent says so or is gone (its pipe closes).
- :func:`write_figure_atomic` / :func:`write_figures_atomic`: a figure drawn into a hidden temp file
  beside its destination, then moved there (``os.replace``): a figure is there whole or not at all.
- :func:`replace_into`, :func:`recording_via_temp`: the same for any file, and for the Rerun recording
  (written in the system's temp folder first: Rerun reports a full disk only as log lines).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: Exit code of a figures child for an ``OSError`` is this + its errno (kept for callers that check it).
CHILD_OSERROR = 100


def replace_into(path: Path, write) -> Path:
    """``write(tmp)`` a hidden temp file beside ``path`` (same suffix), then ``os.replace`` it there."""
    from wamhand_warp.phases import before_write

    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        before_write(path)
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def recording_via_temp(dest: Path, write) -> None:
    """Rerun streams its file from a writer thread that reports a full disk only as log lines and a
    RuntimeError: write it in the system's temp folder, then copy it to ``dest`` (a plain copy, whose
    ``OSError`` names the fault)."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wamhand-rrd-") as tmp:
        path = Path(tmp) / dest.name
        write(path)
        copy_recording(path, dest)


def copy_recording(src: Path, dest: Path) -> None:
    """Copy a recording written in the temp folder to ``dest`` (the run folder's hidden temp file); an
    ``OSError`` names the run folder's recording, not a temp file."""
    import shutil

    try:
        shutil.copyfile(src, dest)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(dest.with_name(dest.name.replace(".tmp", "")[1:]))) from None


def write_recording_atomic(record: dict, out: Path, mjcf_text: str | None, phases: dict, figures: str | None = None) -> Path:
    """``out/recording.rrd`` of world 0 of ``record``, written atomically; its plots are the
    ``RECORDING_PLOTS`` of the task's module ``figures`` (none without one)."""
    from wamhand_warp.io.recording import write_recording

    plots = getattr(figures_module(figures), "RECORDING_PLOTS", None) if figures else None
    return replace_into(Path(out) / "recording.rrd", lambda tmp: recording_via_temp(
        tmp, lambda path: write_recording(record, path, mjcf_text, world=0, phases=phases, plots=plots)))  # fmt: skip


def figures_module(name: str):
    """The task's figures module (``FIGURE_FILES``, ``FIGURE_KEYS``, ``FIGURE_ORDER``, ``FIGURE_COST``,
    ``draw_figure``, ``prebuild_figures``), by its dotted name (the task descriptor's ``figures``)."""
    import importlib

    if not name:
        raise ValueError("figures: expected the dotted name of a task's figures module, got none")
    return importlib.import_module(name)


def write_figure_atomic(record: dict, out: Path, phases: dict, name: str, figures: str) -> Path | None:
    """The figure ``name`` of world 0 (drawn by the module ``figures``) into a hidden temp file of
    ``out/figures``, then moved there; None (nothing written) when its data are missing."""
    draw_figure = figures_module(figures).draw_figure
    dest = Path(out) / "figures" / name
    dest.parent.mkdir(parents=True, exist_ok=True)
    drawn = []

    def write(tmp: Path) -> None:
        drawn.append(draw_figure(record, name, tmp, world=0, phases=phases))
        if drawn[0] is None:  # no data: nothing to move (os.replace of a missing file would fail)
            raise _NoFigure

    try:
        return replace_into(dest, write)
    except _NoFigure:
        return None


class _NoFigure(Exception):
    pass


def write_figures_atomic(record: dict, out: Path, phases: dict, figures: str) -> list[Path]:
    """Every figure of the module ``figures`` of world 0 of ``record``, each written atomically into ``out/figures``."""
    names = figures_module(figures).FIGURE_FILES
    return [p for p in (write_figure_atomic(record, out, phases, name, figures) for name in names) if p is not None]


# --------------------------------------------------------------------------------------------- the child


def _warm(mjcf_text: str | None, rerun: bool, prebuild=None, figures: str | None = None) -> None:
    """Imports and first-use costs paid before the first task (while the parent simulates): Matplotlib
    with a throw-away figure (fonts, text layout), the run's empty figures built ahead
    (the ``prebuild_figures`` of the task's module ``figures``), and for the recording Rerun, the modules it
    loads on first use, and the scene's MuJoCo model (compiled once, kept for the recording).
    ``prebuild``: the figures to build ahead; None (a pool started once the run is over: nothing to
    overlap) only the imports."""
    import io

    import numpy as np

    from wamhand_warp.io import figures

    if prebuild is None:
        import matplotlib.pyplot  # noqa: F401

        if rerun:
            import rerun  # noqa: F401
        return
    fig, axes = figures._new_figure(2, "warm-up")
    figures._plot(axes[0], np.arange(3.0), np.arange(3.0), label="x")
    axes[0].legend(loc="upper right", fontsize=7)
    figures._draw_phases(axes, {"a": 1.0}, axes[0])
    fig.savefig(io.BytesIO(), dpi=figures.DPI, format="png", pil_kwargs={"compress_level": figures.PNG_COMPRESS_LEVEL})
    import matplotlib.pyplot as plt

    plt.close(fig)
    if figures:
        figures_module(figures).prebuild_figures(prebuild)
    if rerun:
        import rerun as rr
        import rerun.blueprint as rrb

        from wamhand_warp.io import recording, rerun_scene

        rrb.Blueprint(rrb.Horizontal(rrb.TimeSeriesView(origin="a", name="a"), rrb.TextDocumentView(origin="b", name="b")))
        rr.Scalars.columns(scalars=np.zeros(2))
        recording._heat_colors(np.zeros((2, 2)), 1.0)
        if mjcf_text:
            rerun_scene.model_from_mjcf_cached(mjcf_text)


class _Stream:
    """What a worker is sent of the run while it simulates (``("stream", header)`` then ``("block",
    rows)`` messages): the blocks of world 0, kept for the figures, and (the header's ``recording``)
    logged into a :class:`~wamhand_warp.io.recording.RecordingWriter` in the system's temp folder as
    they come, so that only the tactile heat maps and the file's copy are left once the run is over."""

    def __init__(self, header: dict, mjcf_text: str | None):
        self.blocks: list[dict] = []
        self.figure_keys = header.get("figure_keys")
        self.rows = 0
        self.writer = None
        self.error: str | None = None
        self._tmp = None
        if header.get("recording"):
            import tempfile

            from wamhand_warp.io.recording import RecordingWriter

            self._tmp = tempfile.TemporaryDirectory(prefix="wamhand-rrd-")
            figures = header.get("figures_module")
            plots = getattr(figures_module(figures), "RECORDING_PLOTS", None) if figures else None
            self.writer = RecordingWriter(Path(self._tmp.name) / "recording.rrd", mjcf_text, 0, plots=plots,
                                          body_names=header.get("body_names"), events=bool(header.get("events", True)))  # fmt: skip

    def add(self, block: dict) -> None:
        self.blocks.append(block)
        self.rows += int(np.shape(block["time"])[0])
        if self.writer is not None and self.error is None:
            try:
                self.writer.append(block)
            except Exception as exc:  # noqa: BLE001 - reported when the recording is asked for
                self.error = f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
                self.writer.close()

    def figures(self) -> dict:
        """The streamed rows the figures read (the header's ``figure_keys``), as one record."""
        from wamhand_warp.io.recording import concat_blocks

        if not self.blocks:
            return {"time": np.zeros(0)}
        keys = self.figure_keys
        return concat_blocks([{k: b[k] for k in b if keys is None or k in keys} for b in self.blocks])

    def finish_recording(self, out: Path, rows: int, phases: dict) -> Path:
        if self.writer is None:
            raise RuntimeError("recording: this worker was not streamed the recording")
        if self.error is not None:
            raise RuntimeError(f"recording: {self.error}")
        if self.rows != rows:
            raise RuntimeError(f"recording: {self.rows} rows streamed, the run recorded {rows}")
        path = self.writer.finish(phases)
        try:
            return replace_into(Path(out) / "recording.rrd", lambda tmp: copy_recording(path, tmp))
        finally:
            self.discard()

    def discard(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


def _do(task: tuple, data: dict, stream: _Stream | None = None) -> object:
    kind = task[0]
    if kind == "figure":
        if "figures" not in data and stream is not None:  # the run's rows came while it simulated
            data["figures"] = stream.figures()
        p = write_figure_atomic(data["figures"], Path(data["out"]), data["phases"], task[1], data["figures_module"])
        return None if p is None else str(p)
    if kind == "recording":
        if stream is not None:  # the parent sends the whole record: what was streamed is not used
            stream.discard()
        job = task[1]
        return str(write_recording_atomic(job["record"], Path(data["out"]), job.get("mjcf_text"), data["phases"],
                                          data.get("figures_module")))
    if kind == "recording_end":
        if stream is None:
            raise RuntimeError("recording: nothing was streamed to this worker")
        return str(stream.finish_recording(Path(data["out"]), int(task[1]["rows"]), data["phases"]))
    raise ValueError(f"output worker: unknown task {kind!r}")


_GONE = object()  # the parent's end of the pipe closed
_STREAMED = ("stream", "block")  # messages of the run while it simulates (they do not end a wait for a turn)


def _reader(conn, inbox, urgent) -> None:
    """The worker's reading thread: every message into ``inbox`` as it comes (the parent's sends never
    wait on a worker that is busy warming up); ``urgent`` is set by any message but the stream's."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            inbox.put(_GONE)
            urgent.set()
            return
        inbox.put(msg)
        if msg is None or msg[0] not in _STREAMED:
            urgent.set()
        if msg is None:
            return


def serve(conn, mjcf_text: str | None = None, rerun: bool = False, after=None, then=None, prebuild=None,
          figures: str | None = None) -> None:  # fmt: skip
    """Entry point of an output worker: warm up, say ``("ready",)``, then answer every task.

    ``after`` (a connection, optional): the warm-up waits for a message on it (the previous worker's
    "warmed up", or its death), or for the parent's first message other than the stream's, whichever
    comes first, so that on a small machine one worker at a time warms up beside the simulation.
    ``then`` (optional): the connection this worker says "warmed up" on. ``prebuild``: the figures it
    builds ahead (:func:`_warm`; None: it only imports), ``figures`` the task's figures module. A thread reads the pipe from the start.

    Messages from the parent: ``("stream", {"recording", "body_names", "events"})`` and ``("block",
    {...})`` while the run simulates (:class:`_Stream`); ``("data", {...})`` (merged into the worker's
    data: ``out``, ``phases``, ``figures_module``, ``figures`` = the record the figures read; without ``figures`` the
    streamed blocks are), ``("figure", name)``, ``("recording", {"record", "mjcf_text"})``,
    ``("recording_end", {"rows"})`` (finish the streamed recording), ``None`` (exit). Answers: ``("ok",
    task, path or None)``, ``("oserror", task, errno, strerror, filename)``, ``("error", task, "Type:
    message")``."""
    import queue
    import signal
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    urgent = threading.Event()
    threading.Thread(target=_reader, args=(conn, inbox, urgent), daemon=True, name="wamhand-outputs-reader").start()
    if after is not None:
        while not urgent.is_set():
            try:
                if after.poll(0.05):
                    break
            except (EOFError, OSError):  # the previous worker died: its turn is over
                break
    try:
        _warm(mjcf_text, rerun, prebuild, figures)
    except Exception:  # noqa: BLE001 - a warm-up is an optimization: the task itself reports a real fault
        pass
    warm_cpu = time.process_time()  # CPU seconds of the start and the warm-up (WAMHAND_TIMING=1)
    if then is not None:
        try:
            then.send("warm")
        except OSError:
            pass
    data: dict = {}
    stream: _Stream | None = None
    try:
        conn.send(("ready",))
        while True:
            msg = inbox.get()
            if msg is _GONE:  # the parent is gone
                return
            if msg is None:  # done: exit without the interpreter's teardown (Rerun's, Matplotlib's)
                if stream is not None:
                    stream.discard()
                if os.environ.get("WAMHAND_TIMING") == "1":
                    import sys

                    sys.stderr.write(f"timing: output worker cpu {time.process_time():.2f} s (start + warm-up {warm_cpu:.2f} s)\n")
                    sys.stderr.flush()
                os._exit(0)
            if msg[0] == "stream":
                stream = _Stream(msg[1], mjcf_text if rerun else None)
                continue
            if msg[0] == "block":
                if stream is not None:
                    stream.add(msg[1])
                continue
            if msg[0] == "data":
                data.update(msg[1])
                continue
            task = (msg[0],) if msg[0] in ("recording", "recording_end") else tuple(msg)
            try:
                conn.send(("ok", task, _do(msg, data, stream)))
            except OSError as exc:
                conn.send(("oserror", task, exc.errno, exc.strerror, None if exc.filename is None else str(exc.filename)))
            except Exception as exc:  # noqa: BLE001 - one line for the parent
                conn.send(("error", task, f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"))
    except (BrokenPipeError, EOFError, OSError):  # the parent is gone while answering
        return


__all__ = ["CHILD_OSERROR", "copy_recording", "recording_via_temp", "replace_into", "serve", "write_figure_atomic",
           "write_figures_atomic", "write_recording_atomic"]  # fmt: skip
