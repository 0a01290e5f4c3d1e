"""The grasp-margin figure (``figures/grasp_margin.png``): margin over time and the share per grasp axis.

Reads the record fields of :class:`wamhand_warp.control.margin.GraspMargin` (``grasp_margin``,
``grasp_load``, ``grasp_capacity``) written by the case study's recorder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Axes drawn in the lower panel (the force along the grasp axis is carried by the normal forces).
_DRAWN = ((0, "torque about grasp axis"), (1, "torque about finger-separation axis"),
          (2, "torque about their normal"), (4, "force along finger separation"), (5, "force along normal"))  # fmt: skip


def grasp_margin_figure(record, t, world, phases, path: Path) -> Path | None:
    """Upper panel: ``1 - u`` (share of the friction capacity in use), 0 = the load reaches the capacity;
    lower panel: ``|load_a| / capacity_a`` per grasp axis (pure capacities)."""
    from wamhand_warp.io.figures import _draw_phases, _new_figure, _save, world_series

    m = world_series(record, "grasp_margin", world, 1)
    if m is None:
        return None
    load = world_series(record, "grasp_load", world, 6)
    cap = world_series(record, "grasp_capacity", world, 6)
    rows = 2 if load is not None and cap is not None else 1
    fig, axes = _new_figure(rows, f"Grasp margin from the sensed contacts and F/T, world {world}", 2.8)
    axes[0].plot(t, m[:, 0], color="tab:blue", linewidth=1.0, label="margin 1 - u")
    axes[0].axhline(0.0, color="tab:red", linewidth=0.8, linestyle="--", label="capacity reached")
    axes[0].set_ylabel("grasp margin [-]")
    lo = np.nanmin(m[:, 0]) if np.isfinite(m).any() else 0.0
    axes[0].set_ylim(max(-2.0, min(-0.1, lo - 0.05)), 1.05)  # first-contact transients clipped
    axes[0].legend(loc="lower left", fontsize=7, ncol=2)
    if rows == 2:
        with np.errstate(divide="ignore", invalid="ignore"):
            share = np.abs(load) / cap
        for a, label in _DRAWN:
            axes[1].plot(t, share[:, a], linewidth=0.9, label=label)
        axes[1].set_ylabel("|load| / capacity per axis")
        top = float(np.nanmax(np.where(np.isfinite(share), share, 0.0))) if share.size else 1.0
        axes[1].set_ylim(0.0, min(3.0, max(1.1, 1.05 * top)))
        axes[1].axhline(1.0, color="tab:red", linewidth=0.8, linestyle="--")
        axes[1].legend(loc="upper left", fontsize=6, ncol=2)
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)
