"""Sweep statistics per cell: the held fraction with Wilson intervals, bootstrap intervals of the metrics,
main effects per parameter, Sobol indices (``mode = "sobol"``) and the held-fraction map of two parameters.

A *cell* is one parameter point (its replicates are its rows). "Held" is the rates' success
(:func:`~wamhand_warp.sweep.analysis.failed_mask`: held and not diverged), over the judged rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from wamhand_warp.sweep.analysis import (  # noqa: F401  (param_names: re-exported for the report)
    _groups,
    failed_mask,
    judged_mask,
    param_column,
    param_names,
    wilson_interval,
)

#: The metrics summarized per cell: report name -> (column, unit).
METRICS = {"twist": ("object_twist_deg_max", "deg"), "slip": ("object_slip_m", "m"),
           "y_error": ("y_error_max_m", "m"), "least_margin": ("grasp_margin_min", "-")}  # fmt: skip


def _values(rows, column: str) -> np.ndarray:
    """A metric column as floats, NaN where missing (None) or absent."""
    out = np.full(len(rows), np.nan)
    for i, r in enumerate(rows):
        v = r.get(column)
        if v is not None and not isinstance(v, bool):
            out[i] = float(v)
    return out


def bootstrap_ci(x: np.ndarray, *, seed: int = 0, resamples: int = 2000) -> list[float] | None:
    """95 % bootstrap interval of the mean of the finite values of ``x`` (scipy.stats.bootstrap, BCa;
    percentile where BCa is undefined). None below 2 values; ``[v, v]`` when all are equal (no spread
    to resample)."""
    from scipy import stats

    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return None
    if np.ptp(x) == 0.0:
        return [float(x[0]), float(x[0])]
    import warnings

    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = stats.bootstrap((x,), np.mean, confidence_level=0.95, n_resamples=resamples, method=method,
                                  rng=np.random.default_rng(seed))  # fmt: skip
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return [lo, hi]
    return None


def _held_counts(rows) -> tuple[np.ndarray, np.ndarray]:
    judged = judged_mask(list(rows))
    return judged, judged & ~failed_mask(list(rows))


def cells(rows: Sequence[dict[str, Any]], names: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One entry per distinct parameter point, in first-seen order: ``params``, ``rows``, ``judged``,
    ``held``, ``held_fraction`` (None when nothing judged), ``held_ci`` (Wilson 95 %), and per metric of
    :data:`METRICS` ``{"mean", "ci", "n"}`` (bootstrap 95 % of the mean over the cell's rows)."""
    rows = list(rows)
    names = list(names or param_names(rows))
    judged, held = _held_counts(rows)
    keys = [tuple(_cell_value(r[f"param.{n}"]) for n in names) for r in rows]
    order: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        order.setdefault(k, []).append(i)
    out = []
    for c, (key, idx) in enumerate(order.items()):
        idx = np.asarray(idx)
        n, h = int(judged[idx].sum()), int(held[idx].sum())
        cell: dict[str, Any] = {"params": dict(zip(names, key)), "rows": len(idx), "judged": n, "held": h,
                                "held_fraction": h / n if n else None, "held_ci": list(wilson_interval(h, n)) if n else None}  # fmt: skip
        for name, (col, _) in METRICS.items():
            x = _values([rows[i] for i in idx], col)
            fin = x[np.isfinite(x)]
            cell[name] = {"mean": float(fin.mean()) if fin.size else None, "ci": bootstrap_ci(fin, seed=c), "n": int(fin.size)}
        out.append(cell)
    return out


def _cell_value(v):
    """A parameter value as a cell key: a number as float, a boolean / choice / tuple text as itself."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v


def _as_numbers(x: np.ndarray) -> np.ndarray:
    """A parameter column as numbers: itself, or a non-numeric one's first-seen index per value."""
    if x.dtype != object:
        return x
    labels = list(dict.fromkeys(x.tolist()))
    return np.array([labels.index(v) for v in x], dtype=np.float64)


def main_effects(rows: Sequence[dict[str, Any]], names: Sequence[str] | None = None,
                 bins: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Per parameter, the marginal means over every other parameter: per value (or bin of a continuous
    parameter) the held fraction (Wilson 95 %) and the mean twist (bootstrap 95 %); ``held_range`` and
    ``twist_range`` (largest minus smallest marginal mean) rank the parameters."""
    rows = list(rows)
    judged, held = _held_counts(rows)
    twist = _values(rows, METRICS["twist"][0])
    out = {}
    for name in names or param_names(rows):
        x = param_column(rows, f"param.{name}")
        labels, centres, idx = _groups(x, bins)
        levels = []
        for g, label in enumerate(labels):
            sel = idx == g
            if not sel.any():
                continue
            n, h = int(judged[sel].sum()), int(held[sel].sum())
            t = twist[sel & judged]
            t = t[np.isfinite(t)]
            levels.append({"label": label, "value": float(centres[g]), "judged": n,
                           "held_fraction": h / n if n else None, "held_ci": list(wilson_interval(h, n)) if n else None,
                           "twist_mean": float(t.mean()) if t.size else None, "twist_ci": bootstrap_ci(t, seed=g)})  # fmt: skip
        hf = [lv["held_fraction"] for lv in levels if lv["held_fraction"] is not None]
        tm = [lv["twist_mean"] for lv in levels if lv["twist_mean"] is not None]
        out[name] = {"levels": levels, "held_range": float(max(hf) - min(hf)) if hf else None,
                     "twist_range": float(max(tm) - min(tm)) if tm else None}  # fmt: skip
    return out


def sobol_outputs(rows: Sequence[dict[str, Any]], point_count: int) -> dict[str, np.ndarray]:
    """Per design point 0 .. point_count - 1 (the ``point`` column, design order): the held fraction
    and the mean twist over its replicates (NaN where a point has no judged row)."""
    rows = [r for r in rows if 0 <= int(r.get("point", -1)) < point_count]
    judged, held = _held_counts(rows)
    twist = _values(rows, METRICS["twist"][0])
    point = np.array([int(r["point"]) for r in rows], dtype=np.int64)
    n = np.bincount(point, weights=judged, minlength=point_count)
    h = np.bincount(point, weights=held, minlength=point_count)
    ok = judged & np.isfinite(twist)
    tn = np.bincount(point, weights=ok, minlength=point_count)
    ts = np.bincount(point, weights=np.where(ok, twist, 0.0), minlength=point_count)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"held": np.where(n > 0, h / np.maximum(n, 1), np.nan), "twist": np.where(tn > 0, ts / np.maximum(tn, 1), np.nan)}


def held_map(rows: Sequence[dict[str, Any]], a: str, b: str, *, mesh: int = 41) -> dict[str, Any]:
    """The held fraction over parameters ``a`` (x) and ``b`` (y). On a full grid of cells: the cells'
    fractions (``kind = "grid"``). Otherwise (random, sobol, refined points): a Gaussian-kernel
    (Nadaraya-Watson) estimate on a ``mesh`` x ``mesh`` grid, bandwidth 1/8 of each range
    (``kind = "smoothed"``). Also the judged points themselves (``x``, ``y``, ``held``)."""
    rows = list(rows)
    judged, held = _held_counts(rows)
    x = _as_numbers(param_column(rows, f"param.{a}"))[judged]
    y = _as_numbers(param_column(rows, f"param.{b}"))[judged]
    z = held[judged].astype(np.float64)
    if x.size == 0:
        return {"kind": "empty", "x": [], "y": [], "held": []}
    ux, uy = np.unique(x), np.unique(y)
    pts = {(float(p), float(q)) for p, q in zip(x, y)}
    if len(ux) >= 2 and len(uy) >= 2 and len(pts) == len(ux) * len(uy) and len(ux) * len(uy) <= 4096:
        frac = np.full((len(uy), len(ux)), np.nan)
        ix, iy = np.searchsorted(ux, x), np.searchsorted(uy, y)
        s = np.zeros_like(frac)
        c = np.zeros_like(frac)
        np.add.at(s, (iy, ix), z)
        np.add.at(c, (iy, ix), 1.0)
        frac = s / c
        return {"kind": "grid", "xs": ux, "ys": uy, "fraction": frac, "x": x, "y": y, "held": z}
    gx = np.linspace(x.min(), x.max() if x.max() > x.min() else x.min() + 1, mesh)
    gy = np.linspace(y.min(), y.max() if y.max() > y.min() else y.min() + 1, mesh)
    hx, hy = (gx[-1] - gx[0]) / 8.0, (gy[-1] - gy[0]) / 8.0
    wx = np.exp(-0.5 * ((gx[None, :, None] - x[None, None, :]) / hx) ** 2)  # (1, mx, n)
    wy = np.exp(-0.5 * ((gy[:, None, None] - y[None, None, :]) / hy) ** 2)  # (my, 1, n)
    w = wx * wy
    frac = (w * z).sum(-1) / np.maximum(w.sum(-1), 1e-300)
    return {"kind": "smoothed", "xs": gx, "ys": gy, "fraction": frac, "x": x, "y": y, "held": z}
