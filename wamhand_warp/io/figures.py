"""The figure toolkit of the tasks' Matplotlib figures: records, envelopes, fixed-layout axes, phase
lines, PNG writing, and the success-rate figure of a sweep (:func:`plot_sweep`).

A *record* is a mapping (or an object with attributes) of NumPy arrays sampled at ``T`` times in
``W`` worlds (``time`` (T,) required; a task's figures module says which keys it draws). Matplotlib
(Agg backend) is imported inside the functions.

Every curve is drawn from the full-rate record, decimated to its min/max envelope (:func:`envelope`,
:data:`PLOT_BUCKETS` runs of samples, more than an axes' pixel columns): each run's lowest and highest
sample are kept, so a one-sample spike is drawn as it would be at full rate. The layout is fixed in
inches (:func:`_save`; no ``tight_layout``, which costs a second full text layout per figure). A
figures module of a task (e.g. ``tasks/<task>/figures.py``) builds on these and declares
``FIGURE_FILES``, ``FIGURE_KEYS``, ``draw_figure`` and ``prebuild_figures``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Runs of samples a curve is decimated to (two points each): more than the ~770 pixel columns of a
#: figure's axes (8 in at 110 dpi, less the margins), so the decimated curve draws as the full one.
PLOT_BUCKETS = 1000


_XYZ = ("x", "y", "z")


_XYZ_COLORS = ("tab:red", "tab:green", "tab:blue")


def record_get(record: Any, key: str) -> Any:
    """``record[key]`` for a mapping (``record.key`` otherwise); None when absent."""
    if record is None:
        return None
    if isinstance(record, Mapping) or hasattr(record, "keys"):
        try:
            return record[key] if key in record else None
        except Exception:  # noqa: BLE001 - e.g. an NpzFile raising on odd keys
            return None
    return getattr(record, key, None)


def world_series(record: Any, key: str, world: int, min_cols: int = 1) -> np.ndarray | None:
    """``record[key][:, world]`` as float64 (T, k), or None when absent / malformed.

    Accepts (T, W, k) and (T, W) (treated as k = 1).
    """
    a = record_get(record, key)
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 3:
        if not (0 <= world < a.shape[1]):
            return None
        out = a[:, world, :]
    elif a.ndim == 2:
        out = a[:, world : world + 1] if world < a.shape[1] else None
    else:
        return None
    if out is None or out.shape[1] < min_cols:
        return None
    return out


def _phases(record: Any, phases: Mapping[str, float] | None) -> dict[str, float]:
    if phases is None:
        phases = record_get(record, "phases")
    if not phases:
        return {}
    out = {}
    for name, t in dict(phases).items():
        try:
            t = float(t)
        except (TypeError, ValueError):
            continue
        if math.isfinite(t):
            out[str(name)] = t
    return out


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = PLOT_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` decimated to its min/max envelope: the samples split into ``buckets`` runs of equal
    length (the last one shorter) and, of each run, its lowest and its highest sample, in time order,
    with the first and last samples (a run with a NaN also keeps its first NaN, so a gap stays a gap). Every point is a sample of the
    input; each run's extremes (so every spike) are kept. Unchanged when ``len(t) <= 2 * buckets``."""
    t = np.asarray(t)
    y = np.asarray(y)
    n = t.shape[0]
    if n <= 2 * buckets:
        return t, y
    k = -(-n // buckets)  # samples per run
    runs = -(-n // k)
    pad = runs * k - n
    yf = y.astype(np.float64, copy=False)
    nan = np.isnan(yf)
    lo_v = np.where(nan, np.inf, yf)
    hi_v = np.where(nan, -np.inf, yf)
    if pad:  # the last run padded with its own last value (never chosen over a real sample: ties take the first)
        lo_v = np.concatenate([lo_v, np.full(pad, lo_v[-1])])
        hi_v = np.concatenate([hi_v, np.full(pad, hi_v[-1])])
    base = np.arange(runs) * k
    lo = base + np.argmin(lo_v.reshape(runs, k), axis=1)
    hi = base + np.argmax(hi_v.reshape(runs, k), axis=1)
    idx = [lo, hi]
    if nan.any():
        nan_p = np.concatenate([nan, np.zeros(pad, dtype=bool)]).reshape(runs, k)
        has = nan_p.any(axis=1)
        idx.append((base + np.argmax(nan_p, axis=1))[has])
    idx.append(np.array([0, n - 1]))  # the first and last samples: the same x extent as the full curve
    keep = np.unique(np.minimum(np.concatenate(idx), n - 1))
    return t[keep], y[keep]


def _plot(ax, t, y, *args, **kwargs):
    """``ax.plot`` of one curve, decimated to its envelope (:func:`envelope`)."""
    te, ye = envelope(t, y)
    return ax.plot(te, ye, *args, **kwargs)


def _draw_phases(axes, phases: dict[str, float], label_axis=None) -> None:
    """Vertical dashed lines at the phase times; names written on ``label_axis`` (the top one)."""
    if not phases:
        return
    for ax in axes:
        for t in phases.values():
            ax.axvline(t, color="0.45", linestyle="--", linewidth=0.8, zorder=0)
    if label_axis is not None:
        import matplotlib.transforms as mtransforms

        trans = mtransforms.blended_transform_factory(label_axis.transData, label_axis.transAxes)
        for name, t in phases.items():
            label_axis.text(t, 1.01, name, transform=trans, rotation=30, fontsize=7, ha="left", va="bottom", color="0.3")


#: Resolution of the figure files [dots per inch].
DPI = 110


#: zlib level of the PNG files: 1 writes them in half the time of Pillow's default (6), about 10 % larger.
PNG_COMPRESS_LEVEL = 1


#: Layout of every figure [in]: left, right, bottom, top margins, and the gap between stacked axes.
_MARGINS_IN = (0.95, 0.45, 0.5, 1.05, 0.22)


_TICKS_AHEAD = 12  # ticks made per axis ahead: more than the figures show (5 s steps over 40 s, ~8 on y)


_BLANKS: dict[tuple[int, float], list] = {}


def _blank_figure(rows: int, height_per_row: float):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    width, height = 8.0, 1.2 + height_per_row * rows
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(width, height), squeeze=False)
    # a fixed layout in inches (what tight_layout gave these figures, at a fraction of its cost): room
    # on the left for a two-line label and its ticks, on the top for the title and the phase names
    left, right, bottom, top, gap = _MARGINS_IN
    axes_h = (height - top - bottom - gap * (rows - 1)) / rows
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / height, top=1.0 - top / height,
                        hspace=gap / axes_h)  # fmt: skip
    axes = list(axes[:, 0])
    for ax in axes:
        ax.grid(True, linewidth=0.4, alpha=0.6)
    axes[-1].set_xlabel("time [s]")
    return fig, axes


def _new_figure(rows: int, title: str, height_per_row: float = 2.3):
    """An empty figure of ``rows`` stacked axes sharing the time axis: one built ahead
    (:func:`prebuild_figures`) when there is one of that shape, else a new one."""
    ahead = _BLANKS.get((rows, height_per_row))
    fig, axes = ahead.pop() if ahead else _blank_figure(rows, height_per_row)
    fig.suptitle(title, fontsize=11)
    return fig, axes


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    plt.close(fig)
    return path


def _plot_xyz(ax, t, data, scale: float, fmt: str = "{}", linestyle="-") -> None:
    for k in range(3):
        _plot(ax, t, scale * data[:, k], color=_XYZ_COLORS[k], linestyle=linestyle, linewidth=1.0, label=fmt.format(_XYZ[k]))
    ax.legend(loc="upper right", fontsize=7, ncol=3)


def _times(record: Any) -> np.ndarray:
    t = record_get(record, "time")
    if t is None:
        raise ValueError("record: missing 'time'")
    return np.asarray(t, dtype=np.float64).reshape(-1)


def plot_sweep(results_rows: Sequence[Mapping[str, Any]], param_name: str, out_path: str | Path,
               title: str | None = None) -> Path:  # fmt: skip
    """Plot the success rate (with 95 % Wilson intervals and counts) against swept parameter
    ``param_name`` (column ``param.<name>``), grouped and judged by :func:`wamhand_warp.sweep.analysis.rate_table`
    (the same numbers as the printed table); ``title`` says what success measured (e.g. a grasp-only
    run's "held 0-2 s, no transport")."""
    from wamhand_warp.sweep.analysis import rate_table, wilson_interval

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    rows = list(results_rows)
    try:
        rates = rate_table(rows, param_name)
        empty = f"no outcome judged in any of the {len(rows)} rows"
    except ValueError:  # no such parameter column: an empty figure that says so
        rates, empty = [], "no rows with this parameter"
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    if rates:
        xs = np.array([r[1] for r in rates])
        p = np.array([r[2] / r[3] for r in rates])
        lo_hi = np.array([wilson_interval(r[2], r[3]) for r in rates])
        yerr = np.clip(np.vstack([p - lo_hi[:, 0], lo_hi[:, 1] - p]), 0.0, None)  # never negative
        ax.errorbar(xs, 100 * p, yerr=100 * yerr, marker="o", capsize=3, linewidth=1.2)
        for x, pp, r in zip(xs, p, rates, strict=True):
            ax.annotate(f"{r[2]}/{r[3]}", (x, 100 * pp), textcoords="offset points", xytext=(0, 7), ha="center", fontsize=7)
        if not all(r[0] == f"{r[1]:.4g}" for r in rates):
            ax.set_xticks(xs)
            ax.set_xticklabels([r[0] for r in rates], rotation=30, ha="right", fontsize=7)
    else:
        ax.text(0.5, 0.5, empty, transform=ax.transAxes, ha="center")
    ax.set_ylim(-5, 110)
    ax.set_xlabel(param_name)
    ax.set_ylabel("success rate [%]")
    ax.set_title(title or f"Grasp-and-transport success vs {param_name} (paper Sec. IV task)")
    ax.grid(True, linewidth=0.4, alpha=0.6)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return out_path


def prebuild_shapes(shapes) -> None:
    """Build empty figures of the (rows, inches per row) ``shapes`` ahead (axes, grid, labels and their
    tick objects, the costliest part of a figure after its text), for :func:`_new_figure` to take: an
    output worker does this while the run simulates. The figures drawn are the same, byte for byte."""
    for rows, per_row in shapes:
        fig, axes = _blank_figure(rows, per_row)
        for ax in axes:  # made now, as the first draw would make them (Axis.get_major_ticks)
            ax.xaxis.get_major_ticks(_TICKS_AHEAD)
            ax.yaxis.get_major_ticks(_TICKS_AHEAD)
        _BLANKS.setdefault((rows, per_row), []).append((fig, axes))
