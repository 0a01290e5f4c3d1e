"""Sweep statistics: failures, success rate per parameter, worst cases (one module for the table and the figure)."""

from __future__ import annotations

import io
import math
import os
from typing import Any

import numpy as np

from wamhand_warp.sweep import storage
from wamhand_warp.sweep.storage import load_results

MODES = ("grid", "random")
KINDS = ("list", "grid", "uniform", "loguniform")



def _rows(results) -> list[dict[str, Any]]:
    if isinstance(results, (str, os.PathLike)):
        return load_results(results)
    if storage.HAVE_ARROW and isinstance(results, storage.pa.Table):
        return results.to_pylist()
    return list(results)


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def judged_mask(rows: list[dict[str, Any]]) -> np.ndarray:
    """Per row: an outcome was decided. Not judged: no ``success`` / ``held`` value (None or NaN: a
    task decides nothing in a run that ends before its outcome window opens) and not diverged (a
    diverged row is judged: a failure). Rows without those columns are judged."""
    out = np.ones(len(rows), dtype=bool)
    for i, r in enumerate(rows):
        keys = [k for k in ("success", "held") if k in r]
        if keys and not bool(r.get("diverged")) and all(_missing(r[k]) for k in keys):
            out[i] = False
    return out


def _judged_and_failed(rows: list[dict[str, Any]], failed: str | None) -> tuple[np.ndarray, np.ndarray]:
    """The rows the rates count (every row when the caller names its own ``failed`` column) and the
    failed ones among them (a row not judged never fails)."""
    judged = judged_mask(rows) if failed is None else np.ones(len(rows), dtype=bool)
    return judged, failed_mask(rows, failed)


def failed_mask(rows: list[dict[str, Any]], failed: str | None = None) -> np.ndarray:
    """Per row: failed = the column ``failed`` is true, or by default diverged, or ``success`` /
    ``held`` false (when those columns exist). A row not judged (:func:`judged_mask`) has not failed."""
    out = np.zeros(len(rows), dtype=bool)
    for i, r in enumerate(rows):
        if failed is not None:
            out[i] = bool(r.get(failed))
            continue
        bad = bool(r.get("diverged"))
        for key in ("success", "held"):
            if key in r and not _missing(r[key]):
                bad = bad or not bool(r[key])
        out[i] = bad
    return out


def param_names(rows: list[dict[str, Any]]) -> list[str]:
    """The swept parameters of a results table, in first-seen order (the ``param.`` columns)."""
    names: list[str] = []
    for r in rows:
        for k in r:
            if k.startswith("param.") and k[6:] not in names:
                names.append(k[6:])
    return names


def param_column(rows: list[dict[str, Any]], col: str) -> np.ndarray:
    """A parameter column: float64 for numbers, else (a boolean, a string of a Literal, a tuple's text)
    an object array of its text."""
    vals = [r[col] for r in rows]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals if v is not None):
        return np.array([np.nan if v is None else float(v) for v in vals])
    return np.array([str(v).lower() if isinstance(v, bool) else str(v) for v in vals], dtype=object)


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _groups(x: np.ndarray, bins: int | None) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Labels, centres and per-row group index: distinct values if few (every distinct text of a
    non-numeric parameter, centre = its index), else ``bins`` equal-width bins."""
    if x.dtype == object:
        labels = list(dict.fromkeys(x.tolist()))
        return labels, np.arange(len(labels), dtype=np.float64), np.array([labels.index(v) for v in x])
    uniq = np.unique(x)
    if bins is None and len(uniq) <= 12:
        idx = np.searchsorted(uniq, x)
        return [f"{v:.4g}" for v in uniq], uniq, idx
    nb = bins or 6
    lo, hi = float(x.min()), float(x.max())
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, nb + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
    labels = [f"[{edges[i]:.4g}, {edges[i + 1]:.4g}{']' if i == nb - 1 else ')'}" for i in range(nb)]
    return labels, 0.5 * (edges[:-1] + edges[1:]), idx


def rate_table(results, name: str, *, bins: int | None = None, failed: str | None = None) -> list[tuple[str, float, int, int]]:
    """Per distinct value (or bin) of parameter ``name``: ``(label, value or bin centre, successes, runs)``
    over the judged rows (:func:`judged_mask`; a value with none is left out), success = not
    :func:`failed_mask`. The one grouping and failure definition of the printed table
    (:func:`failure_table`) and the figure (:func:`~wamhand_warp.io.figures.plot_sweep`)."""
    rows = _rows(results)
    col = f"param.{name}"
    if not rows or col not in rows[0]:
        raise ValueError(f"no parameter {name!r} in the results; have: {', '.join(param_names(rows))}")
    x = param_column(rows, col)
    judged, bad = _judged_and_failed(rows, failed)
    labels, centres, idx = _groups(x, bins)
    count = np.bincount(idx, weights=judged, minlength=len(centres)).astype(int)
    fails = np.bincount(idx, weights=bad, minlength=len(centres)).astype(int)
    return [(labels[g], float(centres[g]), int(count[g] - fails[g]), int(count[g])) for g in range(len(centres)) if count[g] > 0]


def success_rate_by_param(results, name: str, *, bins: int | None = None, failed: str | None = None):
    """``(values, success_rate, count)`` arrays per distinct value (or bin centre) of parameter ``name``."""
    table = rate_table(results, name, bins=bins, failed=failed)
    x = np.array([r[1] for r in table])
    count = np.array([r[3] for r in table])
    return x, np.array([r[2] for r in table]) / count, count


def wilson_interval(successes: int, runs: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % (``z`` = 1.96) Wilson score interval of a success rate ``successes / runs``.

    Clamped so that ``0 <= lo <= p <= hi <= 1`` holds exactly: in floats the closed form gives
    ``hi = 1 - 1.1e-16`` at 6/6 and ``lo = 2.8e-17`` at 0/11, which made error bars negative; at
    0/n the lower end is 0 and at n/n the upper end is 1, as the exact interval's are."""
    if runs == 0:
        return (0.0, 0.0)
    p = successes / runs
    den = 1.0 + z * z / runs
    c = (p + z * z / (2 * runs)) / den
    h = z * math.sqrt(p * (1 - p) / runs + z * z / (4 * runs * runs)) / den
    lo = 0.0 if successes <= 0 else min(p, max(0.0, c - h))
    hi = 1.0 if successes >= runs else max(p, min(1.0, c + h))
    return (lo, hi)


def failure_table(results, *, worst: int = 5, sort_by: str | None = None, failed: str | None = None,
                  bins: int | None = None) -> str:  # fmt: skip
    """Plain-text table: per parameter and value (or bin) the judged runs, failures and failure rate
    (the first line says how many rows were not judged, and why); then the ``worst`` failed variants
    (by ``sort_by`` descending if given, else by id) with their values."""
    rows = _rows(results)
    judged, bad = _judged_and_failed(rows, failed)
    names = param_names(rows)
    buf = io.StringIO()
    n_judged = int(judged.sum())
    pct = 100.0 * bad.sum() / n_judged if n_judged else 0.0
    outcomes = ""
    if any("dropped" in r or "twisted" in r for r in rows):  # a task's grasp outcome columns
        outcomes = (f": {sum(bool(r.get('dropped')) for r in rows)} dropped, "
                    f"{sum(bool(r.get('twisted')) for r in rows)} twisted")  # fmt: skip
    if n_judged == len(rows):
        buf.write(f"{len(rows)} variants, {int(bad.sum())} failed ({pct:.1f} %){outcomes}\n\n")
    else:  # the rates are of the judged rows; why the others were not judged, as the rows say
        reasons = sorted({str(r.get("held_reason")) for r, j in zip(rows, judged) if not j and r.get("held_reason")})
        why = f" ({'; '.join(reasons[:2])}{'; ...' if len(reasons) > 2 else ''})" if reasons else ""
        buf.write(f"{len(rows)} variants, {len(rows) - n_judged} not judged{why}; {int(bad.sum())} failed of "
                  f"{n_judged} judged" + (f" ({pct:.1f} %)" if n_judged else "") + f"{outcomes}\n\n")  # fmt: skip
    buf.write(f"{'parameter':<20} {'value':<22} {'runs':>6} {'failed':>7} {'rate':>7}\n")
    for name in names:
        x = param_column(rows, f"param.{name}")
        labels, _, idx = _groups(x, bins)
        for g, label in enumerate(labels):
            sel = idx == g
            if not sel.any():
                continue
            n = int(judged[sel].sum())  # runs = the judged ones
            f = int(bad[sel].sum())
            rate = f"{100.0 * f / n:>6.1f}%" if n else f"{'-':>7}"
            buf.write(f"{name:<20} {label:<22} {n:>6} {f:>7} {rate}\n")
    failed_rows = [r for r, b in zip(rows, bad) if b]
    if sort_by is not None:
        failed_rows.sort(key=lambda r: -math.inf if r.get(sort_by) is None else -float(r[sort_by]))
    if failed_rows and worst > 0:
        buf.write(f"\nworst failed variants{f' (by {sort_by})' if sort_by else ''}:\n")
        for r in failed_rows[:worst]:
            vals = ", ".join(f"{n}={_fmt(r[f'param.{n}'])}" for n in names)
            extra = f", {sort_by}={r.get(sort_by)}" if sort_by else ""
            why = f" -- {r['held_reason']}" if r.get("held_reason") else ""
            buf.write(f"  id {r['id']}: {vals}{extra}{', diverged' if r.get('diverged') else ''}{why}\n")
    return buf.getvalue()
