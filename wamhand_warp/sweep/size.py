"""A sweep's size, said before it starts: variants, chunks, the estimated time and the memory.

The time is the sweep's world-seconds (variants x simulated duration) over a rate in world-seconds
simulated per wall second, taken from, in order:

1. this folder (a resume): its manifest's chunks done over its wall time;
2. this machine: the rate the last sweep measured with the same engine, kept in
   ``<WAMHAND_CACHE>/sweep_rates.json`` (written when a sweep ends, from its chunks after the first, where
   a chunk simulates at least 10 world-seconds: a shorter one measures its build, not the rate; a sweep
   of longer chunks than the one kept replaces it);
3. :data:`FALLBACK_WORLD_S_PER_S` per core, an ESTIMATE (MuJoCo C steps this model at ~63k env-steps/s
   on one core at dt = 1 ms, i.e. ~63 world-s/s for the physics alone; the sensors, the controller
   and the recording cost about as much again), said as such.

The rule: a sweep estimated at more than :data:`BIG_SWEEP_S` (one hour) prints its size line and waits
:data:`WAIT_S` seconds before it makes its folder (Ctrl-C then stops it with nothing written); ``--yes``
skips the wait.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

#: Over this estimate [s] a sweep waits :data:`WAIT_S` before it starts, unless ``--yes``.
BIG_SWEEP_S = 3600.0
#: The wait [s] before a big sweep starts.
WAIT_S = 5.0
#: World-seconds simulated per wall second and per core when nothing was measured here (ESTIMATE, see
#: the module docstring).
FALLBACK_WORLD_S_PER_S = 30.0
RATES_NAME = "sweep_rates.json"


def _rates_path() -> Path:
    return Path(os.environ.get("WAMHAND_CACHE") or Path.home() / ".cache" / "wamhand_warp") / RATES_NAME


def folder_rate(out_dir: str | os.PathLike | None, chunk_size: int, duration_s: float) -> float | None:
    """World-s/s of the chunks this folder's sweep has done (its manifest), None when it has none."""
    if out_dir is None:
        return None
    try:
        man = json.loads((Path(out_dir) / "manifest.json").read_text(encoding="utf-8"))
        done = int((man.get("extra") or {}).get("chunks_done") or 0)
        wall = float(man.get("wall_time_s") or 0.0)
    except (OSError, ValueError, TypeError, AttributeError):
        return None
    return done * chunk_size * duration_s / wall if done > 0 and wall > 0 else None


def machine_rate(solver: str) -> float | None:
    """World-s/s the last sweep on this machine measured with ``solver`` (None when none did)."""
    try:
        value = json.loads(_rates_path().read_text(encoding="utf-8")).get(solver)
        return float(value["world_s_per_s"]) if isinstance(value, dict) and float(value["world_s_per_s"]) > 0 else None
    except (OSError, ValueError, TypeError, KeyError):
        return None


def remember_rate(solver: str, world_seconds: float, wall_s: float, chunk_world_s: float = 0.0) -> None:
    """Keep the rate a sweep measured (for the next sweep's estimate), unless a sweep of longer chunks
    (``chunk_world_s``: world-seconds per chunk, the closer to a long sweep's rate) measured one already;
    a failure to write is ignored."""
    if world_seconds <= 0 or wall_s <= 0:
        return
    path = _rates_path()
    try:
        data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        if not isinstance(data, dict):
            data = {}
        old = data.get(solver)
        if isinstance(old, dict) and float(old.get("chunk_world_s", 0.0)) > chunk_world_s:
            return
        data[solver] = {"world_s_per_s": world_seconds / wall_s, "chunk_world_s": chunk_world_s}
        from wamhand_warp.config import write_text_atomic

        write_text_atomic(path, json.dumps(data, indent=1) + "\n")
    except (OSError, ValueError):
        pass


def estimate(n_variants: int, duration_s: float, solver: str, chunk_size: int, out_dir=None,
             cores: int | None = None) -> tuple[float, str]:  # fmt: skip
    """``(seconds, where the rate came from)`` of a sweep of ``n_variants`` runs of ``duration_s``."""
    world_s = n_variants * duration_s
    rate = folder_rate(out_dir, chunk_size, duration_s)
    if rate is not None:
        return world_s / rate, f"{rate:.3g} world-s/s measured in this folder"
    rate = machine_rate(solver)
    if rate is not None:
        return world_s / rate, f"{rate:.3g} world-s/s measured on this machine ({solver})"
    if cores is None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    rate = FALLBACK_WORLD_S_PER_S * max(1, cores)
    return world_s / rate, f"{rate:.3g} world-s/s, an ESTIMATE: no sweep measured on this machine yet"


def _span(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def size_line(n_variants: int, chunk_size: int, duration_s: float, seconds: float, source: str, memory_bytes: int) -> str:
    """The one line a sweep prints before anything else."""
    chunks = -(-n_variants // chunk_size)
    return (f"sweep size: {n_variants} variants in {chunks} chunks of {chunk_size}, {n_variants * duration_s:.6g} "
            f"world-seconds; estimated {_span(seconds)} ({source}); memory ~{memory_bytes / 2**20:.0f} MiB")  # fmt: skip


def is_big(seconds: float) -> bool:
    return seconds > BIG_SWEEP_S


__all__ = ["BIG_SWEEP_S", "FALLBACK_WORLD_S_PER_S", "WAIT_S", "estimate", "folder_rate", "is_big", "machine_rate",
           "remember_rate", "size_line"]
