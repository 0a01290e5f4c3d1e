"""``wamhand sweep refine``: add variants where neighbouring outcomes differ, and report the boundary.

Bisection along grid edges. A *line* is the cells that share every parameter but ``param``; an edge
joins two neighbouring values on a line. Each round adds, on every line, the midpoint of its widest
edge whose two cells' held fractions differ (an edge whose majority outcome flips first), with the
sweep's replicates and their matched nuisance seeds, until the budget is spent. The boundary of a line
is its narrowest edge whose majority outcome (held fraction >= 0.5) flips. Bisection rather than the
``adaptive`` library: the outcome is a step (held or not), for which halving the bracketing edge is the
optimal 1-D search (one bit per run); it is deterministic, so the same folder always adds the same
points and a cut round resumes exactly; and it needs no event loop or new dependency.

The rounds are recorded in ``refine.json`` before they run; their chunks go to ``refine/`` (the
sweep's chunk size, written atomically), and ``results.parquet`` is rewritten with every row. Added
points continue the sweep's numbering (``point`` >= the spec's point count, ``id`` = point *
replicates + replicate). A variant on disk is never run again, and a point the folder has is never
added again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


from wamhand_warp.sweep import storage
from wamhand_warp.sweep.spec import SweepSpec, _tidy, nuisance_seeds, registry_param, variant_seed

REFINE_META = "refine.json"
REFINE_DIR = "refine"


def refine_chunk_name(round_index: int, k: int) -> str:
    return f"round_{round_index:03d}_{storage.chunk_name(k)}"


def refined_rows(out_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows ``wamhand sweep refine`` added (its chunk files), by id."""
    folder = Path(out_dir) / REFINE_DIR
    rows: list[dict[str, Any]] = []
    if folder.is_dir():
        for path in sorted(folder.glob("round_*")):
            if not path.name.startswith(".") and path.suffix in (".parquet", ".csv"):
                rows.extend(storage.read_rows(path))
    return sorted(rows, key=lambda r: int(r["id"]))


def all_rows(out_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """Every row of a finished sweep folder: its results (which already hold the refined rows when
    refine wrote them) and any refined rows not yet joined, once each, by id."""
    rows = {int(r["id"]): r for r in storage.load_results(out_dir)}
    for r in refined_rows(out_dir):
        rows.setdefault(int(r["id"]), r)
    return [rows[k] for k in sorted(rows)]


def _lines(rows, names, param: str) -> dict[tuple, list[tuple[float, float | None]]]:
    """Per line (the other parameters' values): [(value of ``param``, held fraction or None)], sorted."""
    from wamhand_warp.sweep.stats import cells

    out: dict[tuple, list[tuple[float, float | None]]] = {}
    for c in cells(rows, names):
        key = tuple((n, c["params"][n]) for n in names if n != param)
        out.setdefault(key, []).append((c["params"][param], c["held_fraction"]))
    return {k: sorted(v) for k, v in out.items()}


def _edges(line):
    """Neighbouring judged cells of a line: (lo, hi, f_lo, f_hi)."""
    pts = [(x, f) for x, f in line if f is not None]
    return [(a, b, fa, fb) for (a, fa), (b, fb) in zip(pts, pts[1:])]


def plan_round(rows, spec: SweepSpec, param: str, max_points: int) -> list[dict[str, float]]:
    """The points of the next round: on each line, the midpoint of its widest edge whose held
    fractions differ (a flip of the majority outcome first); at most ``max_points``, no point the rows
    have; [] when no edge differs (or the edges are below 1e-9 of the range)."""
    names = list(spec.names)
    have = {tuple(float(r[f"param.{n}"]) for n in names) for r in rows}
    p = registry_param(param)
    span = max(p.high - p.low, 1e-12)
    cands = []
    for key, line in _lines(rows, names, param).items():
        best = None
        for a, b, fa, fb in _edges(line):
            if fa == fb or (b - a) < 1e-9 * span:
                continue
            flips = (fa >= 0.5) != (fb >= 0.5)
            score = (flips, b - a)
            if best is None or score > best[0]:
                best = (score, a, b)
        if best is None:
            continue
        point = dict(key)
        point[param] = _tidy(0.5 * (best[1] + best[2]))
        full = tuple(float(point[n]) for n in names)
        if full not in have:
            cands.append((best[0], point))
    cands.sort(key=lambda c: (not c[0][0], -c[0][1]))
    return [{n: float(pt[n]) for n in names} for _, pt in cands[: max(0, max_points)]]


def boundary(rows, spec: SweepSpec, param: str) -> dict[str, Any]:
    """The boundary along ``param``: per line its narrowest edge whose majority outcome flips
    (``interval`` [lo, hi] of ``param``, with the held fractions at both ends), or why none
    (held everywhere, nowhere, or no flip); ``interval``: the hull of the lines' intervals."""
    names = list(spec.names)
    lines = []
    for key, line in _lines(rows, names, param).items():
        flips = [(b - a, a, b, fa, fb) for a, b, fa, fb in _edges(line) if (fa >= 0.5) != (fb >= 0.5)]
        entry: dict[str, Any] = {"at": dict(key), "cells": len(line)}
        if flips:
            w, a, b, fa, fb = min(flips)
            entry.update(interval=[a, b], width=w, held_fraction=[fa, fb], flips=len(flips))
        else:
            fr = [f for _, f in line if f is not None]
            entry.update(interval=None, why=("no judged cell" if not fr else "held (>= 50 %) at every value" if min(fr) >= 0.5
                                             else "not held (< 50 %) at any value" if max(fr) < 0.5 else "no flip"))  # fmt: skip
        lines.append(entry)
    ivs = [e["interval"] for e in lines if e["interval"] is not None]
    return {"param": param, "lines": lines,
            "interval": [min(i[0] for i in ivs), max(i[1] for i in ivs)] if ivs else None,
            "width": max(i[1] - i[0] for i in ivs) if ivs else None}  # fmt: skip


def _read_meta(out: Path) -> dict[str, Any]:
    path = out / REFINE_META
    if not path.is_file():
        return {"rounds": []}
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
        assert isinstance(meta, dict) and isinstance(meta.get("rounds"), list)
    except (OSError, ValueError, AssertionError):
        raise ValueError(f"refine: {path} is unreadable or damaged; remove it and {out / REFINE_DIR} "
                         f"to start the refinement again") from None  # fmt: skip
    return meta


def _round_variants(spec: SweepSpec, rnd: Mapping[str, Any]) -> list[dict[str, Any]]:
    k = spec.replicates
    out = []
    for j, params in enumerate(rnd["points"]):
        point = int(rnd["first_point"]) + j
        for r in range(k):
            out.append({"id": point * k + r, "point": point, "replicate": r, "seed": variant_seed(spec.seed, point, r),
                        "nuisance": nuisance_seeds(spec, r), "params": {n: float(params[n]) for n in spec.names}})  # fmt: skip
    return out


def locate(spec: SweepSpec, out_dir: str | os.PathLike, chunk_size: int, variant_id: int):
    """``(chunk variants, chunk file)`` of an added variant ``variant_id`` (its round's chunk), or None
    where no round of the folder holds it."""
    out = Path(out_dir)
    for i, rnd in enumerate(_read_meta(out)["rounds"]):
        vs = _round_variants(spec, rnd)
        for k in range(0, len(vs), chunk_size):
            chunk = vs[k : k + chunk_size]
            if any(int(v["id"]) == variant_id for v in chunk):
                return chunk, out / REFINE_DIR / refine_chunk_name(i, k // chunk_size)
    return None


def refine(spec: SweepSpec, out_dir: str | os.PathLike, run_chunk, chunk_size: int, param: str, budget: int, *,
           executor=None, progress: Callable[[int, int, int], None] | None = None,
           metadata: Mapping[str, str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Add up to ``budget`` variants to the finished sweep in ``out_dir`` where neighbouring outcomes
    along ``param`` differ (:func:`plan_round`), running them as ``run_chunk`` chunks of ``chunk_size``
    on ``executor``; a round recorded but cut short is finished first. Returns :func:`boundary` with
    ``added`` (variants run now) and ``rounds``. ``progress(round, variants_added, budget)``. The
    folder's lock (:mod:`wamhand_warp.io.folder_lock`) is held throughout: one writer per folder."""
    from wamhand_warp.io import folder_lock

    own = not folder_lock.holds(out_dir)
    folder_lock.lock_folder(out_dir, "refine")
    try:
        return _refine(spec, out_dir, run_chunk, chunk_size, param, budget, executor=executor, progress=progress,
                       metadata=metadata)  # fmt: skip
    finally:
        if own:
            folder_lock.release_folder(out_dir)


def _refine(spec, out_dir, run_chunk, chunk_size, param, budget, *, executor, progress, metadata) -> dict[str, Any]:
    from wamhand_warp import config
    from wamhand_warp.sweep.executors import SerialExecutor

    if param not in spec.names:
        raise ValueError(f"param: {param!r} is not swept in this folder; swept: {', '.join(spec.names)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < spec.replicates:
        raise ValueError(f"budget: expected an integer >= {spec.replicates} (variants to add; each point costs the "
                         f"sweep's {spec.replicates} replicate(s)), got {budget!r}")  # fmt: skip
    out = Path(out_dir)
    folder = out / REFINE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    storage.remove_partial_writes(folder)
    meta = _read_meta(out)
    meta.setdefault("spec_hash", spec.hash())
    if meta["spec_hash"] != spec.hash():
        raise ValueError(f"refine: {out / REFINE_META} belongs to another sweep (spec hash {str(meta['spec_hash'])[:12]})")
    executor = executor or SerialExecutor()
    added = 0
    while True:
        pending = None
        for i, rnd in enumerate(meta["rounds"]):
            vs = _round_variants(spec, rnd)
            chunks = [vs[s : s + chunk_size] for s in range(0, len(vs), chunk_size)]
            todo = [(k, c) for k, c in enumerate(chunks) if not (folder / refine_chunk_name(i, k)).exists()]
            if todo:
                pending = (i, chunks, todo)
                break
        if pending is None:
            left = budget - added
            rows = all_rows(out)
            pts = plan_round(rows, spec, param, left // spec.replicates)
            if not pts:
                break
            used = {int(r["point"]) for r in rows}
            first = max(max(used) + 1, spec.point_count) if used else spec.point_count
            meta["rounds"].append({"param": param, "first_point": first, "points": pts})
            config.write_text_atomic(out / REFINE_META, json.dumps(meta, indent=1) + "\n")
            continue
        i, chunks, todo = pending
        if sum(len(c) for _, c in todo) > budget - added and added > 0:
            break
        for k, metrics in executor.map(run_chunk, todo):
            metrics = list(metrics)
            chunk = chunks[k]
            if len(metrics) != len(chunk):
                raise ValueError(f"run_chunk returned {len(metrics)} metric dicts for a chunk of {len(chunk)} variants")
            storage.write_rows([storage.result_row(v, m) for v, m in zip(chunk, metrics)], folder / refine_chunk_name(i, k), metadata)
            added += len(chunk)
        if progress is not None:
            progress(i, added, budget)
        if added >= budget:
            break
    rows = {int(r["id"]): r for r in storage.read_rows(storage.results_path(out)) if int(r["point"]) < spec.point_count}
    for r in refined_rows(out):
        rows[int(r["id"])] = r
    _, joined = storage.normalize_columns([rows[k] for k in sorted(rows)])
    storage.write_rows(joined, storage.results_path(out), metadata)
    res = boundary(joined, spec, param)
    res.update(added=added, rounds=len(meta["rounds"]), budget=budget)
    return res


def boundary_line(b: dict[str, Any], unit: str = "") -> str:
    """One line per parameter: its boundary interval (or why none)."""
    if b["interval"] is None:
        whys = sorted({e.get("why", "") for e in b["lines"]})
        return f"{b['param']}: no boundary found ({'; '.join(whys)})"
    lo, hi = b["interval"]
    per = "" if len(b["lines"]) == 1 else f" over {len(b['lines'])} lines (widest line interval {b['width']:.4g})"
    return f"{b['param']}: boundary in [{lo:.6g}, {hi:.6g}] {unit}".rstrip() + f" (width {hi - lo:.4g}){per}"


__all__ = ["all_rows", "boundary", "boundary_line", "locate", "plan_round", "refine", "refined_rows"]
