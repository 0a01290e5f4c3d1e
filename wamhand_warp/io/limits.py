"""Limits before work: memory estimates from a run's shapes, and checks of output folders and input files.

Everything here runs before anything is allocated or simulated, and raises :class:`LimitError` (a
``ValueError``, so the CLI turns it into one line and exit code 2) naming the field, its value, the
memory it would need and the memory there is.

The estimate of a run is a sum of the arrays it holds, from the shapes the recorder records
(``record``: the task's derived bytes per world and sample, without and with the scene record, from
its descriptor; :data:`RAW_BYTES_PER_WORLD`: what the recorder copies per step before deriving) and
what it keeps (``keep``, as the task's ``run`` decides it):

- the process (Python, Warp, MuJoCo, the kernels): :data:`PROCESS_BYTES`;
- the engine, sensors and controller: ``worlds x`` :data:`ENGINE_BYTES_PER_WORLD` (by solver);
- one recorder block in flight: ``block_rows x worlds x (raw + derived) x`` :data:`BLOCK_COPIES`;
- the kept record: ``samples x kept worlds x derived x 2`` (the blocks and their concatenation);
  ``keep="all"`` keeps every world, ``"first"`` world 0 (a multi-world ``run`` streams the rest to
  timeseries.h5 and accumulates the summary), ``"none"`` nothing (sweep chunks);
- the step times: ``steps x 8`` bytes.

The constants are measured (benchmarks/RESULTS.md, "Memory estimate vs peak RSS": each size within a
factor 1.5 of the measured peak). They refuse a run that cannot fit and never one that fits.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

#: What the recorder copies per world and step into its block buffers before deriving [B]
#: (contact pads and forces, raw wrenches, poses, the desired pose; measured from its buffers).
RAW_BYTES_PER_WORLD = 580
#: ... and the scene's raw fields (body poses, 32 contact slots x point, normal and tangential force).
RAW_SCENE_BYTES_PER_WORLD = 2072
SCENE_MAX_WORLDS = 4
#: Least rows per recorder block (the task's recorder; :func:`block_rows`).
BLOCK_ROWS = 256
#: Most rows per recorder block: a block of few worlds grows to this (fewer, larger writes: the
#: per-dataset cost of an HDF5 write is paid per block; 2048 rows are 4 s at the default 500 Hz).
BLOCK_ROWS_MAX = 2048
#: Bytes of raw fields per recorder block a few-world run grows its blocks to.
BLOCK_BYTES = 4 * 1024**2
#: Copies of a block alive while it is derived (the raw buffer, its copy, the derived arrays and
#: the float64 intermediates of the derivation).
BLOCK_COPIES = 3
#: Engine + sensors + controller state per world [B], by solver; measured (peak RSS difference,
#: benchmarks/RESULTS.md) and rounded up.
ENGINE_BYTES_PER_WORLD = 3 * 1024**2
ENGINE_BYTES_BY_SOLVER = {"mujoco_c": 1024**2, "mujoco_warp": 3 * 1024**2, "mujoco_cpu": 3 * 1024**2}
#: Fixed cost of a process that has imported Warp, Newton and MuJoCo and loaded the kernels [B]
#: (measured: benchmarks/RESULTS.md).
PROCESS_BYTES = 512 * 1024**2
#: Bytes per sweep variant held by the driver (variant dict, result row with ~30 columns, the table).
SWEEP_BYTES_PER_VARIANT = 4096
#: Fraction of the available memory a run may plan to use (the rest is left to the other processes).
USABLE_FRACTION = 0.8


class LimitError(ValueError):
    """A size, path or file that the run cannot use; the message is one line naming the field."""


def _gib(n: float) -> str:
    if n >= 1024**4:
        return f"{n / 1024**4:.3g} TiB"
    if n >= 1024**3:
        return f"{n / 1024**3:.3g} GiB"
    return f"{n / 1024**2:.3g} MiB"


def available_memory() -> int:
    """Bytes this process may still allocate: MemAvailable, capped by a cgroup v2/v1 limit if any."""
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:  # not Linux: physical memory as the bound
        try:
            avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):
            avail = 2**63
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):  # fmt: skip
        try:
            text = Path(limit_file).read_text().strip()
            if text == "max":
                continue
            limit = int(text)
            usage = int(Path(usage_file).read_text().strip())
            if limit < 2**60:
                avail = min(avail, max(0, limit - usage))
        except (OSError, ValueError):
            continue
    return int(avail)


def record_samples(duration: float, dt: float, record_rate_hz: float) -> int:
    """Samples of the time series of a run of ``duration`` [s] (as the run loop records them)."""
    steps = steps_of(duration, dt)
    every = max(1, int(round(1.0 / (record_rate_hz * dt))))
    return steps // every + 1


def steps_of(duration: float, dt: float) -> int:
    return int(round(duration / dt))


def default_keep(world_count: int, streamed: bool = True) -> str:
    """What a run keeps in memory (as a task's ``run`` defaults): with a streaming sink
    and several worlds only world 0 ("first"), else everything ("all")."""
    return "first" if (streamed and world_count > 1) else "all"


def block_rows(world_count: int, scene: bool) -> int:
    """Rows per recorder block: :data:`BLOCK_BYTES` of raw fields, a multiple of :data:`BLOCK_ROWS`
    (the time series' chunk depth) between it and :data:`BLOCK_ROWS_MAX`."""
    raw = RAW_BYTES_PER_WORLD + (RAW_SCENE_BYTES_PER_WORLD if scene else 0)
    rows = BLOCK_BYTES // max(1, world_count * raw) // BLOCK_ROWS * BLOCK_ROWS
    return int(min(BLOCK_ROWS_MAX, max(BLOCK_ROWS, rows)))


def run_bytes(world_count: int, duration: float, dt: float, record_rate_hz: float, record_scene: bool,
              keep: str | None = None, solver: str = "mujoco_warp", *, record: tuple[int, int]) -> int:  # fmt: skip
    """Estimated peak bytes of one batched run (see the module docstring). ``keep``: "all", "first" or
    "none" (default: :func:`default_keep`, a ``wamhand run``); ``record``: the task's derived bytes per
    world and sample, of its record and of its scene record (the task descriptor's ``record_bytes``)."""
    keep = default_keep(world_count) if keep is None else keep
    if keep not in ("all", "first", "none"):
        raise ValueError(f"keep: expected 'all', 'first' or 'none', got {keep!r}")
    scene = record_scene and world_count <= SCENE_MAX_WORLDS
    derived = record[0] + (record[1] if scene else 0)
    raw = RAW_BYTES_PER_WORLD + (RAW_SCENE_BYTES_PER_WORLD if scene else 0)
    samples = record_samples(duration, dt, record_rate_hz)
    kept_worlds = {"all": world_count, "first": 1, "none": 0}[keep]
    engine = ENGINE_BYTES_BY_SOLVER.get(solver, ENGINE_BYTES_PER_WORLD)
    block = min(block_rows(world_count, scene), samples) * world_count * (raw + derived) * BLOCK_COPIES
    return int(PROCESS_BYTES + world_count * engine + block + 2 * samples * kept_worlds * derived
               + 8 * steps_of(duration, dt))  # fmt: skip


def check_memory(field: str, value, needed: int, available: int | None = None) -> None:
    """Raise :class:`LimitError` when ``needed`` bytes exceed the usable share of the available memory."""
    avail = available_memory() if available is None else available
    usable = USABLE_FRACTION * avail
    if needed > usable:
        raise LimitError(f"{field}: {value} needs about {_gib(needed)} of memory, "
                         f"{_gib(avail)} available ({_gib(usable)} usable); reduce it")  # fmt: skip


def check_run(cfg, *, record: tuple[int, int], field_hint: str | None = None, available: int | None = None,
              keep: str | None = None) -> int:  # fmt: skip
    """Check a task config's shapes against the memory (``keep``, ``record`` as :func:`run_bytes`);
    returns the estimate [B]."""
    duration = cfg.run_duration
    w = cfg.sim.world_count
    try:
        solver = cfg.sim.resolved_solver()
    except Exception:  # noqa: BLE001 - an unknown device is reported by its own check
        solver = "mujoco_warp"
    args = (cfg.sim.dt, cfg.record_rate_hz, cfg.record_scene)
    need = run_bytes(w, duration, *args, keep=keep, solver=solver, record=record)
    # name the field that makes it big: the world count, or the duration x record rate
    alone_worlds = run_bytes(w, 1.0, *args, keep=keep, solver=solver, record=record)
    alone_time = run_bytes(1, duration, *args, keep="all", solver=solver, record=record)
    if field_hint is not None:
        field, value = field_hint, ""
    elif alone_worlds >= alone_time:
        field, value = "world_count", w
    else:
        field, value = "duration", f"{duration:g} s x {cfg.record_rate_hz:g} Hz record x {w} world(s)"
    check_memory(field, value, need, available)
    return need


def sweep_bytes(variant_count: int, chunk_size: int, jobs: int, chunk_run_bytes: int) -> int:
    """Peak bytes of a sweep: the driver's variant table + ``jobs`` chunk runs at once."""
    per_job = chunk_run_bytes
    return int(variant_count * SWEEP_BYTES_PER_VARIANT + max(1, jobs) * per_job)


def bench_bytes(world_count: int) -> int:
    return int(PROCESS_BYTES + world_count * ENGINE_BYTES_PER_WORLD)


# ------------------------------------------------------------------------------------ paths and files


def check_out_dir(path: str | os.PathLike | None, field: str = "out", *, must_be_empty: bool = True) -> Path:
    """Create the output folder (and parents) and prove it writable with a probe file; returns it.

    Refuses an empty path, a path that is a file, a non-empty folder (``must_be_empty``) and a folder
    that cannot be created or written (``/proc/x``), with one line naming ``field``.
    """
    if path is None or str(path).strip() == "":
        raise LimitError(f"{field}: expected a folder path, got an empty string")
    p = Path(path)
    _check_name_lengths(p, field)
    try:
        exists = p.exists()
        if exists and not p.is_dir():
            raise LimitError(f"{field}: {str(p)!r} exists and is not a folder")
        if must_be_empty and exists and any(p.iterdir()):
            raise LimitError(f"{field}: {str(p)!r} exists and is not empty; choose a new folder")
    except OSError as exc:
        raise LimitError(f"{field}: cannot use {_short(p)!r} ({exc.strerror or exc})") from None
    created = not exists
    made: list[Path] = []
    try:
        q = p
        while not q.exists():  # the folders this call creates (removed again if it fails)
            made.append(q)
            q = q.parent
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        if created:
            for q in made:
                try:
                    q.rmdir()
                except OSError:
                    pass
        raise LimitError(f"{field}: cannot write into {_short(p)!r} ({exc.strerror or exc})") from None
    return p


def check_out_file(path: str | os.PathLike | None, field: str) -> Path:
    """An output file path checked before any work: not empty, not a folder, a name the file system
    allows, and a folder to write it in (the nearest existing one writable, where the missing ones
    would be made); nothing is created. One line naming ``field`` when it cannot be used."""
    if path is None or str(path).strip() == "":
        raise LimitError(f"{field}: expected a file path, got an empty string")
    p = Path(path)
    _check_name_lengths(p, field)
    if p.is_dir() or str(path).endswith(os.sep):
        raise LimitError(f"{field}: {_short(p)!r} is a folder; expected a file path (e.g. {_short(p / 'results.json')!r})")
    if p.exists() and not os.access(p, os.W_OK):
        raise LimitError(f"{field}: {_short(p)!r} is not writable (permission denied); choose another file")
    q = p.parent if str(p.parent) else Path(".")
    while not q.exists():
        q = q.parent
    if not q.is_dir():
        raise LimitError(f"{field}: cannot write {_short(p)!r}: {_short(q)!r} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=q)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise LimitError(f"{field}: cannot write into {_short(q)!r} ({exc.strerror or exc}); choose another file") from None
    return p


def _short(p: Path, n: int = 80) -> str:
    s = str(p)
    return s if len(s) <= n else s[: n // 2] + "..." + s[-n // 2 :]


def _check_name_lengths(p: Path, field: str) -> None:
    """Refuse a path with a component longer than the file system allows (255 bytes on most)."""
    try:
        limit = os.pathconf(next((str(q) for q in [p, *p.parents] if q.exists()), "."), "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    # the longest name this run writes inside the folder is short; the folder's own parts must fit
    for part in p.parts:
        if len(os.fsencode(part)) > limit:
            raise LimitError(f"{field}: the folder name {_short(Path(part), 40)!r} has {len(os.fsencode(part))} bytes, "
                             f"more than the {limit} the file system allows; choose a shorter name")  # fmt: skip


def remove_if_empty(path: Path) -> None:
    """Undo :func:`check_out_dir` when nothing was written (bad input found after the folder was made);
    this process's lock of the folder is released first."""
    from wamhand_warp.io.folder_lock import release_folder

    release_folder(path)
    try:
        path.rmdir()
    except OSError:
        pass


def check_text_file(path: str | os.PathLike | None, field: str) -> Path:
    """:func:`check_file`, and its content is UTF-8 text (a TOML file): else one line naming the file."""
    p = check_file(path, field)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise LimitError(f"{field}: cannot read {str(p)!r} ({exc.strerror or exc})") from None
    if b"\x00" in data:
        raise LimitError(f"{field}: {str(p)!r} is a binary file, expected UTF-8 TOML text")
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LimitError(f"{field}: {str(p)!r} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                         f"expected UTF-8 TOML")  # fmt: skip
    return p


def ensure_caches(warn=None) -> list[str]:
    """Make sure the Warp kernel cache and the native engine's cache are writable; when one is not
    (an unwritable or missing HOME, a read-only cache), point it at a folder in the temp dir (through
    ``WARP_CACHE_PATH`` / ``WAMHAND_CACHE``, so pool workers inherit it) and ``warn(line)``.

    Must run before Warp initializes. Returns the warning lines."""
    lines = []
    home = os.environ.get("HOME") or ""
    xdg = os.environ.get("XDG_CACHE_HOME") or (os.path.join(home, ".cache") if home else "")
    for env, default, what in (("WARP_CACHE_PATH", os.path.join(xdg, "warp") if xdg else "", "Warp kernel cache"),
                               ("WAMHAND_CACHE", os.path.join(xdg, "wamhand_warp") if xdg else "", "native engine cache")):  # fmt: skip
        path = os.environ.get(env) or default
        if path and _writable_dir(Path(path)):
            continue
        tmp = _fallback_cache(env.lower())
        os.environ[env] = tmp
        line = f"{what}: {path or '(no HOME)'!r} is not writable; using {tmp} for this run (set {env} to keep one)"
        lines.append(line)
        if warn is not None:
            warn(line)
    return lines


def _fallback_cache(name: str) -> str:
    """``<tmp>/wamhand-<uid>-<name>``, kept between runs (so kernels compile once), when it is this
    user's own folder (mode 0700); else a fresh temporary folder."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    path = Path(tempfile.gettempdir()) / f"wamhand-{uid}-{name}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.stat()
        if st.st_uid == uid and not (st.st_mode & 0o022) and _writable_dir(path):
            return str(path)
    except OSError:
        pass
    return tempfile.mkdtemp(prefix=f"wamhand-{name}-")


def _writable_dir(p: Path) -> bool:
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=p)
        os.close(fd)
        os.unlink(probe)
        return True
    except OSError:
        return False


def check_file(path: str | os.PathLike | None, field: str) -> Path:
    """An existing, readable regular file, or :class:`LimitError` naming ``field``."""
    if path is None or str(path).strip() == "":
        raise LimitError(f"{field}: expected a file path, got an empty string")
    p = Path(path)
    if not p.exists():
        raise LimitError(f"{field}: no such file {str(p)!r}")
    if p.is_dir():
        raise LimitError(f"{field}: {str(p)!r} is a folder, expected a file")
    if not os.access(p, os.R_OK):
        raise LimitError(f"{field}: cannot read {str(p)!r}")
    return p


def check_dir(path: str | os.PathLike | None, field: str) -> Path:
    """An existing folder, or :class:`LimitError` naming ``field``."""
    if path is None or str(path).strip() == "":
        raise LimitError(f"{field}: expected a folder path, got an empty string")
    p = Path(path)
    if not p.exists():
        raise LimitError(f"{field}: no such folder {str(p)!r}")
    if not p.is_dir():
        raise LimitError(f"{field}: {str(p)!r} is a file, expected a folder")
    return p


def finite_positive(field: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise LimitError(f"{field}: expected a finite number > 0, got {value!r}")


__all__ = [
    "LimitError",
    "available_memory",
    "bench_bytes",
    "check_dir",
    "check_file",
    "check_memory",
    "check_text_file",
    "ensure_caches",
    "check_out_dir",
    "check_run",
    "default_keep",
    "run_bytes",
    "sweep_bytes",
]
