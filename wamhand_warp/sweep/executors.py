"""Where the chunks of a sweep run: in this process, in a local process pool, or as Ray tasks.

An executor has one method, ``map(fn, items)``: ``items`` are ``(chunk_index, chunk)`` pairs, ``fn(chunk)``
returns the chunk's metrics, and ``map`` yields ``(chunk_index, metrics)`` as chunks finish (in any
order). ``items`` is drawn lazily: the pool and Ray hold at most :func:`in_flight` chunks handed out
and not finished, so the driver makes a chunk's variants only when a worker is about to need them. The driver (:func:`wamhand_warp.sweep.runner.run_sweep`) writes each chunk file as it arrives, so every
executor writes the same files, resumes the same way, and needs no shared file system: workers
return rows, only the driver writes.

A chunk that raises becomes :class:`ChunkFailed`, naming the chunk and its variant ids; the chunks
that finished before stay on disk. An interrupted driver (``KeyboardInterrupt``: Ctrl-C, or SIGTERM
turned into one by the CLI) stops every executor at once: the process pool's workers are killed, Ray's
tasks cancelled, and ``map`` raises the ``KeyboardInterrupt``; a chunk cut short is never yielded (its
runner raises :class:`~wamhand_warp.runtime.rollout.RolloutInterrupted` instead of returning). A worker that dies (killed, out of memory) is retried: Ray's
``max_retries`` for a task whose worker died; the process pool is rebuilt and the unfinished chunks
are resubmitted, up to ``max_retries`` times.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

Chunk = list[dict[str, Any]]
Item = tuple[int, Chunk]


def in_flight(workers: int) -> int:
    """Chunks a pool or Ray executor holds at once (handed out, not finished): two per worker, so a
    worker finds its next chunk queued while the driver writes the last one; the others are not made
    yet (a sweep of 10^6 variants holds a few chunks' dicts, not all of them)."""
    return 2 * max(1, int(workers))


class ChunkFailed(RuntimeError):
    """A chunk raised or its worker died for good; the message names the chunk and its variant ids."""

    def __init__(self, index: int, chunk: Chunk, reason: str):
        ids = [int(v["id"]) for v in chunk]
        span = f"variant {ids[0]}" if len(ids) == 1 else f"variants {ids[0]}-{ids[-1]}"
        super().__init__(f"chunk {index} ({span}) failed: {reason}")
        self.index = index
        self.variant_ids = ids


class SerialExecutor:
    """Every chunk in this process, in order (``--jobs 1``)."""

    name = "serial"

    def map(self, fn: Callable[[Chunk], Sequence], items: Iterable[Item]) -> Iterator[tuple[int, Sequence]]:
        for k, chunk in items:
            try:
                metrics = fn(chunk)
            except (KeyboardInterrupt, SystemExit, MemoryError):
                raise
            except Exception as exc:
                raise ChunkFailed(k, chunk, f"{type(exc).__name__}: {exc}") from exc
            yield k, metrics


def _call(fn, chunk):
    return fn(chunk)


def _share_cores(workers: int) -> None:
    """Pool initializer: physics threads per worker = usable cores / workers (unless WAMHAND_THREADS).

    The worker ignores SIGINT and SIGTERM: a Ctrl-C (sent to the whole process group) or a SIGTERM is
    the driver's to handle; it then kills the workers, and their cut chunks are never returned."""
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)

    if "WAMHAND_THREADS" not in os.environ:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        os.environ["WAMHAND_THREADS"] = str(max(1, cores // max(1, workers)))


class ProcessExecutor:
    """``jobs`` worker processes of a stdlib pool (spawned: no state shared with the driver)."""

    name = "processes"

    def __init__(self, jobs: int, *, max_retries: int = 2):
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ValueError(f"jobs: expected an integer >= 1, got {jobs!r}")
        self.jobs = jobs
        self.max_retries = max_retries

    def map(self, fn, items):
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        source = iter(items)  # drawn lazily: at most ``window`` chunks made and not yet finished
        window = in_flight(self.jobs)
        pending: dict[int, Chunk] = {}  # index -> chunk, handed out, not finished yet
        attempts: dict[int, int] = {}
        exhausted = False

        def draw() -> list[int]:
            nonlocal exhausted
            new = []
            while not exhausted and len(pending) < window:
                try:
                    k, chunk = next(source)
                except StopIteration:
                    exhausted = True
                    break
                pending[k], attempts[k] = chunk, 0
                new.append(k)
            return new

        ctx = mp.get_context("spawn")
        draw()
        while pending:
            workers = min(self.jobs, len(pending))
            # each worker's mujoco_c engine gets its share of the cores (the workers' Warp kernels then
            # overlap the others' physics instead of oversubscribing the cores)
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_share_cores,
                                       initargs=(workers,))  # fmt: skip
            broken = False
            clean = False
            futures: dict[Any, int] = {}

            def submit(keys) -> None:
                for k in keys:
                    futures[pool.submit(_call, fn, pending[k])] = k
                    attempts[k] += 1

            try:
                submit(sorted(pending))
                while futures:
                    done, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for fut in done:
                        k = futures.pop(fut)
                        try:
                            metrics = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        except Exception as exc:
                            raise ChunkFailed(k, pending[k], f"{type(exc).__name__}: {exc}") from None
                        del pending[k], attempts[k]
                        yield k, metrics
                    if broken:
                        break
                    submit(draw())
                clean = True
            finally:
                if not clean and not broken:  # a chunk raised, or the driver was interrupted: stop the others now
                    for proc in list(getattr(pool, "_processes", {}).values()):
                        proc.kill()  # SIGKILL: the workers ignore SIGTERM (see _share_cores)
                pool.shutdown(wait=clean or broken, cancel_futures=True)
            if broken:
                over = [k for k in sorted(pending) if attempts[k] > self.max_retries]
                if over:
                    k = over[0]
                    raise ChunkFailed(k, pending[k], f"a worker process died (killed or crashed) "
                                                     f"{attempts[k]} times while it ran")  # fmt: skip


def _call_ray(fn, chunk):
    """A chunk in a Ray worker: one physics thread per task (a task holds one CPU) unless
    WAMHAND_THREADS says otherwise."""
    import os

    os.environ.setdefault("WAMHAND_THREADS", "1")
    return fn(chunk)


def _split_host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of ``HOST:PORT`` / ``ray://HOST:PORT`` (IPv6 in brackets), None if not that form."""
    import re

    m = re.fullmatch(r"(?:ray://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.\-_]*[A-Za-z0-9])?):([0-9]{1,5})", address)
    if m is None or not 0 < int(m.group(2)) < 65536:
        return None
    return m.group(1).strip("[]"), int(m.group(2))


RAY_ADDRESS_FORMS = "local, auto, HOST:PORT (a cluster's GCS, e.g. after `ray start --head`) or ray://HOST:10001 (Ray client)"


class RayExecutor:
    """Chunks as Ray tasks, one CPU each (one GPU each when the chunk runs on CUDA and the cluster has
    GPUs); a task whose worker died is retried up to ``max_retries`` times (Ray's task retry).

    ``address``: ``"local"`` / None (start a Ray instance on this machine with ``num_cpus`` CPUs,
    default all: one worker per CPU), ``"auto"`` (the cluster this machine belongs to, e.g. after
    ``ray start --head``), ``"HOST:PORT"`` (the head's GCS address, from ``ray start --head``) or
    ``"ray://HOST:10001"`` (Ray client; needs ``ray[client]``, which ``.[ray]`` installs).
    A malformed address raises ValueError here; :meth:`connect` (called by ``wamhand sweep`` before
    its folder is made) raises ValueError, one line, when the cluster cannot be reached.
    """

    name = "ray"

    def __init__(self, address: str | None = "auto", *, num_cpus: int | None = None, max_retries: int = 3,
                 use_gpus: bool = False, runtime_env: dict | None = None, connect_timeout_s: float = 5.0):  # fmt: skip
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError('ray: not installed; pip install "wamhand-warp[ray]"') from None
        if address not in (None, "", "local", "auto") and (not isinstance(address, str) or _split_host_port(address) is None):
            raise ValueError(f"ray: expected {RAY_ADDRESS_FORMS}, got {address!r}")
        if isinstance(address, str) and address.startswith("ray://"):
            try:
                import grpc  # noqa: F401  (the Ray client's transport)
            except ImportError:
                raise ValueError('ray: a ray:// address needs the Ray client; pip install "wamhand-warp[ray]" '
                                 '(ray[client])') from None  # fmt: skip
        self.address = None if address in (None, "", "local") else address
        self.num_cpus = num_cpus
        self.max_retries = max_retries
        self.use_gpus = use_gpus
        self.runtime_env = runtime_env
        self.connect_timeout_s = connect_timeout_s
        self._started = False

    def connect(self):
        """Start or join the Ray instance now (idempotent); ValueError (one line) when that fails."""
        return self._init()

    def _probe(self) -> None:
        """A TCP connection to HOST:PORT within the timeout (ray.init itself may wait minutes)."""
        import socket

        host, port = _split_host_port(self.address)
        try:
            socket.create_connection((host, port), timeout=self.connect_timeout_s).close()
        except OSError as exc:
            raise ValueError(f"ray: cannot reach {self.address}: {exc.strerror or exc}") from None

    def _init(self):
        import logging

        import ray

        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"ignore_reinit_error": True, "log_to_driver": False,
                                      "logging_level": logging.WARNING}  # fmt: skip
            if self.address is not None:
                if self.address != "auto":
                    self._probe()
                kwargs["address"] = self.address
            else:  # a new instance on this machine, even where a cluster runs (address="local")
                kwargs["address"] = "local"
                kwargs["include_dashboard"] = False
                if self.num_cpus is not None:
                    kwargs["num_cpus"] = self.num_cpus
            if self.runtime_env:
                kwargs["runtime_env"] = self.runtime_env
            import signal

            handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
            try:
                ray.init(**kwargs)
            except (ConnectionError, TimeoutError, RuntimeError, ValueError) as exc:
                if self.address == "auto":
                    raise ValueError("ray: --ray auto found no running Ray cluster on this machine "
                                     "(start one with `ray start --head`, or use --ray local)") from None  # fmt: skip
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                where = self.address or "a local instance"
                raise ValueError(f"ray: cannot connect to {where}: {first}") from None
            finally:  # ray.init installs its own SIGTERM handler (sys.exit): the driver's stays in charge
                for s, h in handlers.items():
                    if h is not None:
                        signal.signal(s, h)
            self._started = True
        return ray

    def map(self, fn, items):
        ray = self._init()
        gpus = 1 if self.use_gpus and ray.cluster_resources().get("GPU", 0) > 0 else 0
        task = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=self.max_retries)(_call_ray)
        fn_ref = ray.put(fn)
        source = iter(items)  # drawn lazily: at most ``window`` chunks handed out and not finished
        window = in_flight(int(ray.cluster_resources().get("CPU", 1)))
        chunks: dict[int, Chunk] = {}
        refs: dict[Any, int] = {}

        def draw() -> None:
            while len(chunks) < window:
                try:
                    k, chunk = next(source)
                except StopIteration:
                    return
                chunks[k] = chunk
                refs[task.remote(fn_ref, chunk)] = k

        try:
            draw()
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                k = refs.pop(ready[0])
                try:
                    metrics = ray.get(ready[0])
                except ray.exceptions.TaskCancelledError:
                    raise KeyboardInterrupt from None
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                    if isinstance(cause, KeyboardInterrupt):  # the task was interrupted: not a result
                        raise KeyboardInterrupt from None
                    raise ChunkFailed(k, chunks[k], f"{type(cause).__name__}: {cause}") from None
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as exc:
                    raise ChunkFailed(k, chunks[k], f"its Ray worker died {self.max_retries + 1} times: "
                                                    f"{type(exc).__name__}") from None  # fmt: skip
                del chunks[k]
                yield k, metrics
                draw()
        finally:
            for ref in refs:
                ray.cancel(ref, force=True)

    def shutdown(self):
        if self._started:
            import ray

            ray.shutdown()
            self._started = False


def make_executor(jobs: int = 1, ray_address: str | None = None, *, use_gpus: bool = False):
    """``--ray ADDRESS`` -> :class:`RayExecutor`; ``--jobs N > 1`` -> :class:`ProcessExecutor`; else serial."""
    if ray_address is not None:
        return RayExecutor(ray_address, num_cpus=jobs if ray_address in ("", "local") and jobs > 1 else None,
                           use_gpus=use_gpus)  # fmt: skip
    if jobs > 1:
        return ProcessExecutor(jobs)
    return SerialExecutor()


__all__ = ["ChunkFailed", "ProcessExecutor", "RayExecutor", "SerialExecutor", "make_executor"]
