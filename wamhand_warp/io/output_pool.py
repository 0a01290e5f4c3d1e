"""Output workers started before the simulation, so that a run's figures and recording cost little after it.

Owns :class:`OutputPool`, the parent side of the workers of :mod:`wamhand_warp.io.figure_worker`:

- :meth:`OutputPool.start` spawns them (``multiprocessing`` ``spawn`` context: a fresh interpreter,
  never ``fork`` while the native engine's thread pool lives). A worker imports Matplotlib (the first
  one also Rerun and compiles the scene's MuJoCo model) and builds the figures ahead, while the
  parent simulates (the native engine at one world keeps one core busy; the workers use another;
  with no more cores than workers they warm up one after the other, so the simulation keeps its core).
- :meth:`OutputPool.begin_stream` / :meth:`OutputPool.stream`: world 0 of each block the run records
  goes to the workers as it is made (a sending thread: the simulation never waits on a worker); the
  worker that warmed Rerun writes the recording from them during the run, and no worker needs the
  record sent once it is over. A worker whose stream is incomplete (it died, a block was lost) is
  sent the whole record instead.
- :meth:`OutputPool.write` hands out the tasks (the recording first, to the worker that warmed Rerun;
  then each worker its share of the figures, :func:`shares`, longest first, and once done one of
  another's) and waits for them. A task that fails is reported once every task already begun has
  finished: an ``OSError`` is rebuilt from its errno, strerror and file name; anything else is a
  ``RuntimeError`` naming the task.
- :meth:`OutputPool.close` tells the workers to exit (and kills one that does not); a worker also
  exits when the parent dies (its pipe closes), so a killed run leaves no process behind.
- :class:`IdleProbe` / :func:`warm_up_ahead`: whether a core is free for the warm-up at all (on a
  busy machine it would take its time from the simulation: the outputs are then drawn after it).
"""

from __future__ import annotations

import atexit
import os
import time

import numpy as np

#: Relative cost of the rest of a recording streamed during the run (CPU seconds of a warm worker,
#: measured on the default run: its tactile heat maps and the file's copy); a task's figures module
#: gives its figures' (``FIGURE_COST``; 0.5 where it says none): how the work is split ahead.
RECORDING_COST = 0.15


def shares(count: int, recording: bool, names, cost=None) -> list[list[str]]:
    """The figures each of ``count`` workers draws (and builds ahead): longest first (``cost``: name ->
    CPU seconds) to the least loaded worker, the recording counted on worker 0. A worker out of work
    takes one from another."""
    cost = {} if cost is None else cost
    load = [RECORDING_COST if (recording and i == 0) else 0.0 for i in range(count)]
    out: list[list[str]] = [[] for _ in range(count)]
    for name in sorted(names, key=lambda n: -cost.get(n, 0.5)):
        i = min(range(count), key=lambda k: (load[k], k))
        out[i].append(name)
        load[i] += cost.get(name, 0.5)
    return out


def _stamp(what: str) -> None:
    if os.environ.get("WAMHAND_TIMING") == "1":  # the phases of a run, for benchmarks/startup_cost.py
        import sys

        sys.stderr.write(f"timing: {time.perf_counter():8.3f} s (perf_counter) {what}\n")


def _cpu_times() -> tuple[float, float, int] | None:
    """(busy, idle) jiffies of all CPUs and their count, from /proc/stat (None where there is none).
    Steal time (a VM's CPU taken by the host) counts as busy."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            lines = f.read().splitlines()
    except OSError:
        return None
    v = [float(x) for x in lines[0].split()[1:9]]  # user nice system idle iowait irq softirq steal
    cpus = sum(1 for ln in lines if ln.startswith("cpu") and ln[3:4].isdigit())
    return v[0] + v[1] + v[2] + v[5] + v[6] + v[7], v[3] + v[4], cpus


class IdleProbe:
    """How many CPU cores were idle between its creation and :meth:`idle_cores` (Linux; None elsewhere):
    ``wamhand run`` measures it over its start-up, to see whether a core is free for the output
    workers to warm up on beside the simulation, or whether other work would lose that time (a
    shared machine)."""

    def __init__(self):
        self._t0 = _cpu_times()

    def idle_cores(self) -> float | None:
        t1 = _cpu_times()
        if self._t0 is None or t1 is None:
            return None
        busy, idle = t1[0] - self._t0[0], t1[1] - self._t0[1]
        return None if busy + idle <= 0 else t1[2] * idle / (busy + idle)


#: Idle cores (over the start-up) from which the output workers warm up beside the simulation.
IDLE_FOR_AHEAD = 0.6
#: Shortest simulated time [s] whose loop hides the workers' warm-up (~5 CPU seconds; the loop runs
#: at 1.5-3 x real time on one core): a shorter run draws its outputs after the loop, in this process.
AHEAD_MIN_DURATION_S = 8.0


def warm_up_ahead(probe: IdleProbe | None, duration_s: float = float("inf")) -> bool:
    """Whether to start the output workers before the simulation: ``WAMHAND_OUTPUTS_AHEAD=1`` / ``0``
    say so; otherwise for a run of at least :data:`AHEAD_MIN_DURATION_S` simulated seconds where a
    core was idle over the start-up (``probe``; yes where it cannot tell). Where none was, the warm-up
    would take its time from the simulation (or from other jobs), and a short loop would not hide it:
    the outputs are then drawn after the loop, in the main process."""
    env = os.environ.get("WAMHAND_OUTPUTS_AHEAD", "")
    if env in ("0", "1"):
        return env == "1"
    if duration_s < AHEAD_MIN_DURATION_S:
        return False
    idle = probe.idle_cores() if probe is not None else None
    _stamp(f"idle cores over the start-up: {idle if idle is None else round(idle, 2)}")
    return idle is None or idle >= IDLE_FOR_AHEAD


def default_worker_count() -> int:
    """Two workers where there are two cores or more (the outputs are drawn on all of them once the
    simulation is over), else one."""
    return 2 if (os.cpu_count() or 1) >= 2 else 1


def use_output_workers() -> bool:
    """Whether this process may draw its outputs in spawned workers: not with ``WAMHAND_FIGURES_INLINE=1``
    (everything drawn in this process), nor in a daemonic process (a pool worker may not start one)."""
    import multiprocessing

    return os.environ.get("WAMHAND_FIGURES_INLINE", "0") != "1" and not multiprocessing.current_process().daemon


def world0(record: dict, keys) -> dict:
    """The entries ``keys`` of ``record`` (those present), time series cut to world 0 (axis 1): what the
    figures and the recording of world 0 read, and all a worker process is sent."""
    import numpy as np

    n = np.shape(record.get("time", ()))[0] if "time" in record else 0
    out = {}
    for k in keys:
        if k not in record:
            continue
        v = record[k]
        if isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[0] == n and k != "body_names":
            v = v[:, :1]
        out[k] = v
    return out


class _Worker:
    def __init__(self, proc, conn, rerun: bool):
        self.proc, self.conn, self.rerun = proc, conn, rerun
        self.ready = False  # warmed up (said "ready")
        self.alive = True
        self.busy: tuple | None = None  # the task it is doing
        self.sent: set[str] = set()  # the data it was sent
        self.streamed_rows = 0  # rows of the run it was sent while the run simulated
        self.stream_ok = False  # it has every block streamed so far (and a header)
        self.stream_recording = False  # it writes the recording from the stream

    def send(self, msg) -> None:
        self.conn.send(msg)

    def feed(self, key: str, data: dict) -> None:
        if key not in self.sent:
            self.conn.send(("data", data))
            self.sent.add(key)


def _what(task: tuple | None) -> str:
    return "recording" if task and task[0] in ("recording", "recording_end") else "figures"


class OutputPool:
    """Spawned output workers: ``start()`` before the simulation, ``write(...)`` after it, ``close()``."""

    def __init__(self, workers: int | None = None, *, figures: str, rerun: bool = True, mjcf_text: str | None = None,
                 ahead: bool = True):  # fmt: skip
        """``figures``: the task's figures module (its dotted name: the task descriptor's ``figures``);
        ``rerun``: the first worker warms Rerun (and compiles ``mjcf_text``) for the recording;
        ``ahead``: the pool is started before the run (the workers build the figures ahead; without it,
        for a pool started when the outputs are due, they only import)."""
        from wamhand_warp.io.figure_worker import figures_module

        mod = figures_module(figures)
        self.figures = figures
        self.figure_order = tuple(getattr(mod, "FIGURE_ORDER", mod.FIGURE_FILES))
        self.figure_cost = dict(getattr(mod, "FIGURE_COST", {}))
        self.ahead = bool(ahead)
        self.count = max(1, int(workers or default_worker_count()))
        self.rerun = bool(rerun)
        self.mjcf_text = mjcf_text
        self._workers: list[_Worker] = []
        self._outbox = None  # blocks of the run for the sending thread (begin_stream)
        self._sender = None

    def start(self) -> OutputPool:
        """Spawn the workers (they warm up at once); the first one warms Rerun when ``rerun``."""
        import multiprocessing

        from wamhand_warp.io.figure_worker import serve

        ctx = multiprocessing.get_context("spawn")
        self.shares = shares(self.count, self.rerun, self.figure_order, self.figure_cost)
        # with no more cores than workers (and the simulation on one), they warm up one after the other
        chain = self.ahead and self.count > 1 and (os.cpu_count() or 1) <= self.count
        after = None
        for i in range(self.count):
            parent, child = ctx.Pipe(duplex=True)
            warm_rerun = self.rerun and i == 0
            then = None
            if chain and i + 1 < self.count:
                nxt, then = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=serve, args=(child, self.mjcf_text if warm_rerun else None, warm_rerun, after, then,
                                                        self.shares[i] if self.ahead else None, self.figures),
                               daemon=True, name=f"wamhand-outputs-{i}")  # fmt: skip
            proc.start()
            for end in (child, after, then):
                if end is not None:
                    end.close()
            after = nxt if then is not None else None
            self._workers.append(_Worker(proc, parent, warm_rerun))
        atexit.register(self.close)  # before multiprocessing's own exit hook, which would wait on them
        return self

    @property
    def started(self) -> bool:
        return bool(self._workers)

    def begin_stream(self, figure_keys, recording_keys=None, body_names=None, events: bool = True) -> None:
        """Send the run's rows to the workers as it makes them (:meth:`stream`): every worker gets
        world 0 of ``figure_keys`` (so its figures need nothing more once the run is over), the one
        that warmed Rerun also ``recording_keys`` (None: no recording) and writes the recording as they
        come (``body_names`` name the bodies of ``body_q``; ``events``: the run will have phases). A
        thread sends them: the simulation never waits on a worker."""
        import queue
        import threading

        if not self._workers or self._sender is not None:
            return
        self._outbox = queue.SimpleQueue()
        rec_worker = next((w for w in self._workers if w.rerun), None) if recording_keys is not None else None
        plan = []
        for w in self._workers:
            keys = tuple(figure_keys) + tuple(k for k in (recording_keys or ()) if w is rec_worker and k not in figure_keys)
            header = {"recording": w is rec_worker, "body_names": body_names, "events": bool(events),
                      "figure_keys": tuple(figure_keys), "figures_module": self.figures}
            plan.append((w, keys, header))
            w.stream_recording = w is rec_worker
        self._sender = threading.Thread(target=self._send_stream, args=(plan,), daemon=True, name="wamhand-outputs-sender")
        self._sender.start()

    def stream(self, block: dict) -> None:
        """Queue one block of the run (a recorder's sink; the block is not modified afterwards)."""
        if self._outbox is not None:
            self._outbox.put(block)

    def _send_stream(self, plan) -> None:
        for w, _keys, header in plan:
            try:
                w.send(("stream", header))
                w.stream_ok = True
            except (OSError, ValueError):
                w.stream_ok = False
        while True:
            block = self._outbox.get()
            if block is None:
                return
            n = int(np.shape(block["time"])[0]) if "time" in block else 0
            for w, keys, _header in plan:
                if not (w.alive and w.stream_ok):
                    continue
                try:
                    w.send(("block", world0(block, keys)))
                    w.streamed_rows += n
                except (OSError, ValueError):  # it died: what it was sent is incomplete
                    w.stream_ok = False

    def end_stream(self, timeout: float | None = None) -> None:
        """Wait until every queued block is sent (or ``timeout`` seconds); no block is sent after it."""
        if self._sender is None:
            return
        self._outbox.put(None)
        self._sender.join(timeout)
        if self._sender.is_alive():  # a worker that takes nothing: its stream is not complete
            for w in self._workers:
                w.stream_ok = False
        self._sender = None

    def write(self, out, phases: dict, figures_record: dict, figure_names=None,
              recording: dict | None = None, stop=None, meanwhile=None) -> list[str]:  # fmt: skip
        """Draw ``figure_names`` from ``figures_record`` and (``recording``: ``{"record", "mjcf_text"}``)
        write the recording, into ``out``; returns the paths written. ``stop()`` True when the recording
        would be handed out skips it (a figure begun or not is always drawn). ``meanwhile()`` (optional)
        is called once the workers that are ready have their first task (this process's own share)."""
        from multiprocessing.connection import wait

        if not self._workers:
            raise RuntimeError("OutputPool.write: the pool was not started")
        self.end_stream()
        rows = int(np.shape(figures_record["time"])[0]) if "time" in figures_record else -1
        for w in self._workers:  # a worker streamed every row draws from what it has
            if w.stream_ok and w.streamed_rows == rows:
                w.sent.add("full")
            else:
                w.stream_recording = False
        figure_names = self.figure_order if figure_names is None else figure_names
        meta = {"out": str(out), "phases": dict(phases), "figures_module": self.figures}
        full = {**meta, "figures": figures_record}
        wanted = set(figure_names)
        queues = [[n for n in share if n in wanted] for share in self.shares]
        queues[0] += [n for n in figure_names if not any(n in q for q in queues)]
        rec_job = recording
        if rec_job is not None and not any(w.rerun for w in self._workers if w.alive):
            for w in self._workers:  # no live worker warmed Rerun: the first live one writes it all the same
                if w.alive:
                    w.rerun = True
                    break
        written: list[str] = []
        error: BaseException | None = None
        for w in self._workers:  # the first message: a worker still waiting for its turn to warm up starts now
            if w.alive:
                try:
                    w.feed("meta", meta)
                except (OSError, ValueError):
                    self._dead(w)

        def hand_out(w: _Worker) -> None:
            nonlocal rec_job
            task = task_queue = None
            try:
                if rec_job is not None and w.rerun:
                    job, rec_job = rec_job, None
                    if stop is None or not stop():
                        task = ("recording",)
                        w.feed("meta", meta)
                        w.busy = task
                        if w.stream_recording:  # it has written every row: it only finishes the file
                            task = w.busy = ("recording_end",)
                            w.send(("recording_end", {"rows": rows}))
                        else:
                            w.send(("recording", job))
                        return
                i = self._workers.index(w)
                own = queues[i] if queues[i] else max(queues, key=len)  # its share, else the longest other
                if own:
                    task = ("figure", own.pop(0))
                    task_queue = own
                    w.feed("full", full)
                    w.sent.add("meta")
                    w.busy = task
                    w.send(task)
            except (OSError, ValueError):  # its pipe is closed: it died idle; the task was not begun
                self._dead(w)
                if task is not None and task[0] == "figure":
                    task_queue.insert(0, task[1])
                elif task is not None:
                    rec_job = job

        while True:
            if error is None:
                for w in self._workers:
                    if w.alive and w.ready and w.busy is None:
                        hand_out(w)
            if meanwhile is not None:  # this process's share, while the workers draw
                try:
                    meanwhile()
                except BaseException as exc:  # reported once the tasks begun are finished
                    error = exc
                meanwhile = None
            live = [w for w in self._workers if w.alive]
            if not any(w.busy for w in live) and (error is not None or not (any(queues) or rec_job is not None)):
                break
            if not live:
                error = RuntimeError(f"{'figures' if any(queues) else 'recording'}: the output workers died")
                break
            if rec_job is not None and not any(w.rerun for w in live):
                rec_job = None
                error = error or RuntimeError("recording: its output worker died")
                continue
            handles = {w.conn: w for w in live}
            handles.update({w.proc.sentinel: w for w in live})
            for h in wait(list(handles)):
                w = handles[h]
                msg = self._receive(w)
                if msg is None or msg[0] == "ready":
                    continue
                task, w.busy = w.busy, None
                _stamp(f"worker {self._workers.index(w)} did {task}")
                if msg[0] == "ok":
                    if msg[2] is not None:
                        written.append(msg[2])
                elif msg[0] == "oserror":
                    error = error or OSError(msg[2], msg[3] or os.strerror(msg[2] or 0), msg[4])
                elif msg[0] == "died":
                    error = error or RuntimeError(f"{_what(task)}: drawing failed (exit code {msg[1]})")
                else:
                    error = error or RuntimeError(f"{_what(msg[1])}: {msg[2]}")
        if error is not None:
            raise error
        return written

    def _dead(self, w: _Worker) -> None:
        w.proc.join(1.0)
        w.alive = False

    def _receive(self, w: _Worker):
        """The next message of ``w`` (marking ``ready``), ``("died", exit code)`` when it died while
        busy, None when there is none (or it died idle)."""
        if not w.alive:
            return None
        try:
            msg = w.conn.recv() if w.conn.poll() else None
        except (EOFError, OSError):
            msg = None
        if msg is None:
            if w.proc.is_alive():  # a wake-up without a message
                return None
            self._dead(w)
            return ("died", w.proc.exitcode) if w.busy is not None else None
        if msg[0] == "ready":
            w.ready = True
            _stamp(f"worker {self._workers.index(w)} ready")
        return msg

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Block until every live worker has warmed up (or ``timeout`` seconds); True when they all have."""
        from multiprocessing.connection import wait

        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            waiting = [w for w in self._workers if w.alive and not w.ready]
            if not waiting:
                return True
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return False
            handles = {w.conn: w for w in waiting}
            handles.update({w.proc.sentinel: w for w in waiting})
            for h in wait(list(handles), timeout=left):
                msg = self._receive(handles[h])
                if msg is not None and msg[0] != "ready":  # nothing was handed out yet
                    raise RuntimeError(f"output worker: unexpected message {msg[0]!r}")

    def close(self, timeout: float = 5.0) -> None:
        """Tell every worker to exit and wait ``timeout`` seconds for the ones that are idle; a worker
        still warming up (it has written nothing) is killed at once, as is one still there after that
        (they ignore SIGTERM, so SIGKILL)."""
        self.end_stream(timeout)
        for w in self._workers:
            try:
                w.send(None)
            except (OSError, ValueError):
                pass
        deadline = time.monotonic() + timeout
        for w in self._workers:
            if w.ready:
                w.proc.join(max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(1.0)
            try:
                w.conn.close()
            except OSError:
                pass
        self._workers = []
        atexit.unregister(self.close)

    def __enter__(self) -> OutputPool:
        return self if self.started else self.start()

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


__all__ = ["AHEAD_MIN_DURATION_S", "use_output_workers", "IDLE_FOR_AHEAD", "RECORDING_COST", "IdleProbe", "OutputPool", "default_worker_count", "shares",
           "warm_up_ahead", "world0"]  # fmt: skip
