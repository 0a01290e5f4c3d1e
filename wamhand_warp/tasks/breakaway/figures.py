"""The breakaway task's figure: the object's turn in the hand against the applied torque."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

FIGURE_FILES = ("breakaway_turn.png",)
#: The record's keys the figure reads.
FIGURE_KEYS = ("time", "turn_deg", "applied_torque")


def prebuild_figures(names=FIGURE_FILES) -> None:
    """Nothing to build ahead (one small figure)."""


def draw_figure(record: Any, name: str, path: str | Path, world: int = 0, phases: Mapping[str, float] | None = None) -> Path | None:
    """The turn [deg] and the applied torque [N m] of ``world`` over time; None without the data."""
    if name not in FIGURE_FILES or any(k not in record for k in FIGURE_KEYS):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(record["time"], dtype=np.float64)
    turn = np.asarray(record["turn_deg"], dtype=np.float64)
    tau = np.asarray(record["applied_torque"], dtype=np.float64)
    col = lambda a: a[:, world] if a.ndim > 1 else a  # noqa: E731
    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
    ax.plot(t, col(turn), color="tab:blue", label="turn in the hand [deg]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("turn [deg]", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(t, col(tau), color="tab:red", label="applied torque [N m]")
    ax2.set_ylabel("torque [N m]", color="tab:red")
    for label, when in (phases or {}).items():
        ax.axvline(when, color="0.6", linewidth=0.8, linestyle=":")
        ax.text(when, ax.get_ylim()[1], f" {label}", fontsize=7, va="top", color="0.4")
    ax.set_title("breakaway: the object's turn in the hand and the torque ramp", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)
    return Path(path)
