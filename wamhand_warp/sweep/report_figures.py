"""The figures of ``wamhand sweep report``: cells, main effects, the held-fraction map, Sobol indices.

Each maker draws from the report's numbers (:func:`wamhand_warp.sweep.report.build_report`) and
returns False where it does not apply (a map needs two parameters, Sobol bars a sobol sweep).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _value_text(v, spec: str) -> str:
    """A parameter value in a table or a tick: a number by ``spec``, a boolean / choice / tuple as its text."""
    return format(v, spec) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> bool:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return True


def _err(mean: np.ndarray, ci: list) -> np.ndarray:
    lo = np.array([m if c is None else c[0] for m, c in zip(mean, ci)], dtype=np.float64)
    hi = np.array([m if c is None else c[1] for m, c in zip(mean, ci)], dtype=np.float64)
    return np.clip(np.vstack([mean - lo, hi - mean]), 0.0, None)


def fig_cells(rep: dict[str, Any], rows, path: Path) -> bool:
    """Held fraction (Wilson 95 %) and mean twist (bootstrap 95 %) of every cell, in cell order."""
    cells = [c for c in rep["cells"] if c["judged"]]
    if not cells:
        return False
    plt = _plt()
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(max(6.0, 0.25 * len(cells) + 3), 5.5), sharex=True)
    i = np.arange(len(cells))
    p = np.array([c["held_fraction"] for c in cells])
    a0.errorbar(i, 100 * p, yerr=100 * _err(p, [c["held_ci"] for c in cells]), fmt="o", capsize=2, ms=3)
    a0.set_ylim(-5, 105)
    a0.set_ylabel("held [%] (Wilson 95 %)")
    t = np.array([np.nan if c["twist"]["mean"] is None else c["twist"]["mean"] for c in cells])
    a1.errorbar(i, t, yerr=_err(t, [c["twist"]["ci"] for c in cells]), fmt="s", capsize=2, ms=3, color="C1")
    a1.set_ylabel("twist max [deg] (bootstrap 95 %)")
    names = rep["parameters"]
    if len(cells) <= 40:
        a1.set_xticks(i)
        a1.set_xticklabels([", ".join(_value_text(c['params'][n], ".3g") for n in names) for c in cells], rotation=60, ha="right", fontsize=6)
    a1.set_xlabel("cell (" + ", ".join(names) + ")")
    for a in (a0, a1):
        a.grid(True, linewidth=0.4, alpha=0.6)
    a0.set_title(f"Per cell: {rep['variants']} variants, {rep['replicates']} replicate(s)")
    return _save(fig, path)


def fig_effects(rep: dict[str, Any], rows, path: Path) -> bool:
    """Main effects: per parameter, the marginal held fraction and mean twist per value (or bin)."""
    eff = rep["main_effects"]
    if not eff:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, len(eff), figsize=(4.2 * len(eff), 3.6), squeeze=False)
    for ax, (name, e) in zip(axes[0], eff.items()):
        lv = [x for x in e["levels"] if x["held_fraction"] is not None]
        if not lv:
            continue
        x = np.array([v["value"] for v in lv])
        p = np.array([v["held_fraction"] for v in lv])
        ax.errorbar(x, 100 * p, yerr=100 * _err(p, [v["held_ci"] for v in lv]), marker="o", capsize=3, label="held")
        ax.set_ylim(-5, 105)
        ax.set_xlabel(name)
        ax.set_ylabel("held [%]")
        tw = ax.twinx()
        t = np.array([np.nan if v["twist_mean"] is None else v["twist_mean"] for v in lv])
        tw.errorbar(x, t, yerr=_err(t, [v["twist_ci"] for v in lv]), marker="s", color="C1", capsize=3, label="twist")
        tw.set_ylabel("twist max [deg]", color="C1")
        ax.set_title(f"{name}: held range {e['held_range']:.2f}" if e["held_range"] is not None else name, fontsize=9)
        ax.grid(True, linewidth=0.4, alpha=0.6)
    return _save(fig, path)


def fig_map(rep: dict[str, Any], rows, path: Path) -> bool:
    """The held fraction over two parameters, its 50 % contour, the points, the analytic boundary."""
    if "map" not in rep or rep["map"]["kind"] == "empty":
        return False
    from wamhand_warp.sweep.stats import held_map

    mp = rep["map"]
    m = held_map(rows, mp["x"], mp["y"])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    frac = np.asarray(m["fraction"])
    if m["kind"] == "grid":
        im = ax.pcolormesh(m["xs"], m["ys"], frac, vmin=0, vmax=1, cmap="RdYlGn", shading="nearest")
    else:
        im = ax.contourf(m["xs"], m["ys"], frac, levels=np.linspace(0, 1, 11), cmap="RdYlGn", vmin=0, vmax=1)
    fig.colorbar(im, ax=ax, label="held fraction")
    for k, seg in enumerate(mp.get("contour_50", [])):
        seg = np.asarray(seg)
        ax.plot(seg[:, 0], seg[:, 1], "k-", linewidth=2, label="50 % held" if k == 0 else None)
    ax.scatter(m["x"], m["y"], c=m["held"], cmap="RdYlGn", vmin=0, vmax=1, edgecolors="k", s=14, linewidths=0.5)
    if "analytic_boundary" in mp:
        ab = mp["analytic_boundary"]
        ab_y = np.array([np.nan if v is None else v for v in ab["y"]], dtype=np.float64)  # None: no bound there
        ax.plot(ab["x"], ab_y, "b--", linewidth=1.5, label=ab["label"])
        ax.set_ylim(min(m["ys"]), max(m["ys"]))
    ax.set_xlabel(mp["x"])
    ax.set_ylabel(mp["y"])
    ax.set_title(f"held fraction ({m['kind']}), 50 % contour", fontsize=10)
    if mp.get("contour_50") or "analytic_boundary" in mp:
        ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def fig_sobol(rep: dict[str, Any], rows, path: Path) -> bool:
    """First-order and total Sobol indices with their 95 % intervals, for held and for twist."""
    if "sobol" not in rep:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.6))
    names = rep["parameters"]
    x = np.arange(len(names))
    for ax, out in zip(axes, ("held", "twist")):
        s = rep["sobol"][out]
        ax.set_title(f"Sobol indices of {out}", fontsize=10)
        ax.set_xticks(x)
        ax.set_xticklabels(names, fontsize=8)
        if s["variance"] is None:
            ax.text(0.5, 0.5, "no variance: every design point alike", transform=ax.transAxes, ha="center")
            continue
        for k, (key, off) in enumerate((("S1", -0.18), ("ST", 0.18))):
            v = np.array([s["indices"][n][key] for n in names], dtype=np.float64)
            ci = [s["indices"][n][f"{key}_ci"] for n in names]
            ax.bar(x + off, v, width=0.34, color=f"C{k}", label=key)
            ax.errorbar(x + off, v, yerr=_err(v, ci), fmt="none", ecolor="k", capsize=3)
        ax.axhline(0, color="k", linewidth=0.5)
        ax.legend(fontsize=8)
        ax.grid(True, axis="y", linewidth=0.4, alpha=0.6)
    return _save(fig, path)


FIGURES = {"cells": fig_cells, "effects": fig_effects, "map": fig_map, "sobol": fig_sobol}
