"""Matplotlib figures of one world of a case-study run (paper section IV, Figs. 3, 5, 6, 7).

:func:`write_figures` takes a *record*: a mapping (or an object with attributes) of NumPy arrays
sampled at ``T`` times in ``W`` worlds,

==================  ============  ================================================================
key                 shape         meaning
==================  ============  ================================================================
time                (T,)          simulation time [s] (required)
true_force          (T, W, 4)     engine normal force per pad [N] (finger 1, finger 2, thumb, palm)
tactile_force       (T, W, 4)     tactile estimate of the normal force [N]
desired_force       (T, W, 3)     desired normal force [N]
interaction_wrench  (T, W, 6)     h_h - h_comp in the base frame [N, N m]
clik_error          (T, W, 9)     wrist position [m], wrist orientation (quaternion vector part), fingers [m]
object_pose_error   (T, W, 6)     object position [m] (base frame), orientation (quaternion vector part)
palm_pose           (T, W, 7)     measured palm pose [p, quat xyzw] (Fig. 6: the object's lever in W)
object_pose         (T, W, 7)     object pose [p, quat xyzw]

Fig. 6 plots the object's IK error (:func:`object_ik_error`), Figs. 6 and 7 every orientation error as
a rotation vector (angle x axis) in rad (:func:`rotation_vector`).
push_wrench         (T, W, 6)     the person's wrench on the object [N, N m]
hand_target_offset  (T, W, 3)     the person's hand target excursion (arm model) [m]
phases              dict          named times [s] drawn as vertical lines (optional)
==================  ============  ================================================================

Every key but ``time`` is optional: a figure whose data are missing is not written, a curve whose
data are missing is left out. Matplotlib (Agg backend) is imported inside the functions.

Every curve is drawn from the full-rate record, decimated to its min/max envelope (:func:`envelope`,
:data:`PLOT_BUCKETS` runs of samples, more than an axes' pixel columns): each run's lowest and highest
sample are kept, so a one-sample spike is drawn as it would be at full rate. The layout is fixed in
inches (:func:`_save`; no ``tight_layout``, which costs a second full text layout per figure).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Figure files written by :func:`write_figures`, under ``<out_dir>/figures``.
FIGURE_FILES = (
    "fig3_contact_forces.png",
    "fig5_interaction_wrench.png",
    "fig6_clik_error.png",
    "fig7_object_pose_error.png",
    "push_profile.png",
    "grasp_margin.png",
)

#: Runs of samples a curve is decimated to (two points each): more than the ~770 pixel columns of a
#: figure's axes (8 in at 110 dpi, less the margins), so the decimated curve draws as the full one.
PLOT_BUCKETS = 1000

_FINGER_NAMES = ("finger 1", "finger 2", "thumb")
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


#: (rows, inches per row) of each figure as a run draws it (:func:`prebuild_figures`).
FIGURE_SHAPES = {"fig3_contact_forces.png": (3, 2.3), "fig5_interaction_wrench.png": (2, 2.8),
                 "fig6_clik_error.png": (3, 2.3), "fig7_object_pose_error.png": (2, 2.8),
                 "push_profile.png": (3, 2.8), "grasp_margin.png": (2, 2.8)}  # fmt: skip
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


def prebuild_figures(names=FIGURE_FILES) -> None:
    """Build the empty figures of ``names`` ahead (axes, grid, labels and their tick objects, the
    costliest part of a figure after its text), for :func:`_new_figure` to take: an output worker does
    this while the run simulates. The figures drawn are the same, byte for byte."""
    for name in names:
        rows, per_row = FIGURE_SHAPES[name]
        fig, axes = _blank_figure(rows, per_row)
        for ax in axes:  # made now, as the first draw would make them (Axis.get_major_ticks)
            ax.xaxis.get_major_ticks(_TICKS_AHEAD)
            ax.yaxis.get_major_ticks(_TICKS_AHEAD)
        _BLANKS.setdefault((rows, per_row), []).append((fig, axes))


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


def _fig3(record, t, world, phases, path: Path) -> Path | None:
    true_f = world_series(record, "true_force", world, 3)
    tact_f = world_series(record, "tactile_force", world, 3)
    des_f = world_series(record, "desired_force", world, 3)
    if true_f is None and tact_f is None and des_f is None:
        return None
    fig, axes = _new_figure(3, f"Normal contact forces, world {world} (cf. paper Fig. 3)")
    for i, ax in enumerate(axes):
        if true_f is not None:
            _plot(ax, t, true_f[:, i], color="tab:blue", linewidth=1.0, label="true (engine)")
        if tact_f is not None:
            _plot(ax, t, tact_f[:, i], color="tab:orange", linewidth=0.9, alpha=0.9, label="tactile estimate")
        if des_f is not None:
            _plot(ax, t, des_f[:, i], color="k", linestyle="--", linewidth=1.0, label="desired")
        ax.set_ylabel(f"{_FINGER_NAMES[i]}\nnormal force [N]")
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)


def _fig5(record, t, world, phases, path: Path) -> Path | None:
    h = world_series(record, "interaction_wrench", world, 6)
    if h is None:
        return None
    fig, axes = _new_figure(2, f"Wrist interaction forces and torques (base frame), world {world} (cf. paper Fig. 5)", 2.8)
    _plot_xyz(axes[0], t, h[:, 0:3], 1.0, "f{}")
    axes[0].set_ylabel("force [N]")
    _plot_xyz(axes[1], t, h[:, 3:6], 1.0, "m{}")
    axes[1].set_ylabel("torque [N m]")
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)


def rotation_vector(eps: np.ndarray) -> np.ndarray:
    """Quaternion vector part ``eps`` (..., 3) of a shortest (eta >= 0) unit quaternion -> rotation
    vector ``angle * axis`` [rad] (angle = 2 asin|eps|; ~ 2 eps for small errors)."""
    eps = np.asarray(eps, dtype=np.float64)
    n = np.linalg.norm(eps, axis=-1, keepdims=True)
    angle = 2.0 * np.arcsin(np.clip(n, 0.0, 1.0))
    return np.where(n > 1e-12, eps * angle / np.maximum(n, 1e-300), 2.0 * eps)


def _rotation_from_vector_part(eps: np.ndarray) -> np.ndarray:
    """(T, 3) vector part (eta >= 0) -> (T, 3, 3) rotation matrices."""
    x, y, z = eps[:, 0], eps[:, 1], eps[:, 2]
    w = np.sqrt(np.clip(1.0 - (eps**2).sum(axis=1), 0.0, 1.0))
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def object_ik_error(record: Any, world: int) -> np.ndarray | None:
    """The object's closed-loop IK error (paper Fig. 6), (T, 6): position [m], rotation vector [rad].

    The object is carried rigidly at ``r`` (its centre in the hand frame W at the first sample), so
    its reference pose is the wrist reference composed with ``r`` and its IK pose the FK of ``q_r``
    composed with ``r``: orientation error = the wrist's (``Q_r * Q_e^-1``, as a rotation vector) and
    position error ``e_p + (dR - I) R_e r`` with ``dR = R_r R_e^T``. ``R_e`` (FK of ``q_r``) is taken as
    the measured palm orientation (they differ by the joint servos' lag: a second-order term).
    Without palm/object poses, the wrist's own error (r = 0) is returned.
    """
    e = world_series(record, "clik_error", world, 6)
    if e is None:
        return None
    e_p, e_o = e[:, 0:3].astype(np.float64), e[:, 3:6].astype(np.float64)
    palm = world_series(record, "palm_pose", world, 7)
    obj = world_series(record, "object_pose", world, 7)
    if palm is not None and obj is not None and palm.shape[0] == e.shape[0]:
        from wamhand_warp.spatial import quat_to_matrix

        r_palm = quat_to_matrix(palm[:, 3:])
        r_w = r_palm[0].T @ (obj[0, :3] - palm[0, :3])
        d_r = _rotation_from_vector_part(e_o)
        lever = np.einsum("tij,j->ti", r_palm, r_w)
        e_p = e_p + np.einsum("tij,tj->ti", d_r, lever) - lever
    return np.concatenate([e_p, rotation_vector(e_o)], axis=1)


def _fig6(record, t, world, phases, path: Path) -> Path | None:
    e = world_series(record, "clik_error", world, 6)
    if e is None:
        return None
    obj = object_ik_error(record, world)
    rows = 3 if e.shape[1] >= 9 else 2
    fig, axes = _new_figure(rows, f"Closed-loop inverse kinematics error of the object, world {world} (cf. paper Fig. 6)")
    _plot_xyz(axes[0], t, obj[:, 0:3], 1e3, "e_p,{}")
    axes[0].set_ylabel("object position\nIK error [mm]")
    _plot_xyz(axes[1], t, obj[:, 3:6], 1.0, "e_o,{}")
    axes[1].set_ylabel("object orientation IK error\n(rotation vector) [rad]")
    if rows == 3:
        for i in range(3):
            _plot(axes[2], t, 1e3 * e[:, 6 + i], linewidth=1.0, label=_FINGER_NAMES[i])
        axes[2].set_ylabel("finger error along\nthe normal [mm]")
        axes[2].legend(loc="upper right", fontsize=7, ncol=3)
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)


def _fig7(record, t, world, phases, path: Path) -> Path | None:
    e = world_series(record, "object_pose_error", world, 6)
    if e is None:
        return None
    fig, axes = _new_figure(2, f"Object pose error (base frame), world {world} (cf. paper Fig. 7)", 2.8)
    _plot_xyz(axes[0], t, e[:, 0:3], 1e3, "{}")
    axes[0].set_ylabel("position error [mm]")
    _plot_xyz(axes[1], t, rotation_vector(e[:, 3:6]), 1.0, "{}")
    axes[1].set_ylabel("orientation error\n(rotation vector) [rad]")
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)


def _push(record, t, world, phases, path: Path) -> Path | None:
    """The person on the handle: with the arm model (a recorded ``hand_target_offset``) the hand
    target's excursion on top, then the resulting handle force (and torque about the object origin)."""
    p = world_series(record, "push_wrench", world, 3)
    if p is None:
        return None
    exc = world_series(record, "hand_target_offset", world, 3)
    arm = exc is not None and bool(np.any(exc != 0.0))
    rows = (2 if p.shape[1] >= 6 else 1) + int(arm)
    title = (f"The person's arm on the handle: hand target excursion and handle force, world {world}" if arm
             else f"Human push on the object handle, world {world} (paper Sec. IV, Fig. 5 set-up)")  # fmt: skip
    fig, axes = _new_figure(rows, title, 2.8)
    k = 0
    if arm:
        _plot_xyz(axes[0], t, exc, 100.0, "target {}")
        axes[0].set_ylabel("hand target\nexcursion [cm]")
        k = 1
    _plot_xyz(axes[k], t, p[:, 0:3], 1.0, "f{}")
    axes[k].set_ylabel("handle force [N]" if arm else "push force [N]")
    if p.shape[1] >= 6:
        _plot_xyz(axes[k + 1], t, p[:, 3:6], 1.0, "m{}")
        axes[k + 1].set_ylabel("torque about\nobject origin [N m]" if arm else "push torque [N m]")
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)


#: Axes drawn in the lower panel (the force along the grasp axis is carried by the normal forces).
_DRAWN = ((0, "torque about grasp axis"), (1, "torque about finger-separation axis"),
          (2, "torque about their normal"), (4, "force along finger separation"), (5, "force along normal"))  # fmt: skip


def grasp_margin_figure(record, t, world, phases, path: Path) -> Path | None:
    """Upper panel: ``1 - u`` (share of the friction capacity in use), 0 = the load reaches the capacity;
    lower panel: ``|load_a| / capacity_a`` per grasp axis (pure capacities)."""
    m = world_series(record, "grasp_margin", world, 1)
    if m is None:
        return None
    load = world_series(record, "grasp_load", world, 6)
    cap = world_series(record, "grasp_capacity", world, 6)
    rows = 2 if load is not None and cap is not None else 1
    fig, axes = _new_figure(rows, f"Grasp margin from the sensed contacts and F/T, world {world}", 2.8)
    _plot(axes[0], t, m[:, 0], color="tab:blue", linewidth=1.0, label="margin 1 - u")
    axes[0].axhline(0.0, color="tab:red", linewidth=0.8, linestyle="--", label="capacity reached")
    axes[0].set_ylabel("grasp margin [-]")
    lo = np.nanmin(m[:, 0]) if np.isfinite(m).any() else 0.0
    axes[0].set_ylim(max(-2.0, min(-0.1, lo - 0.05)), 1.05)  # first-contact transients clipped
    axes[0].legend(loc="lower left", fontsize=7, ncol=2)
    if rows == 2:
        with np.errstate(divide="ignore", invalid="ignore"):
            share = np.abs(load) / cap
        for a, label in _DRAWN:
            _plot(axes[1], t, share[:, a], linewidth=0.9, label=label)
        axes[1].set_ylabel("|load| / capacity per axis")
        top = float(np.nanmax(np.where(np.isfinite(share), share, 0.0))) if share.size else 1.0
        axes[1].set_ylim(0.0, min(3.0, max(1.1, 1.05 * top)))
        axes[1].axhline(1.0, color="tab:red", linewidth=0.8, linestyle="--")
        axes[1].legend(loc="upper left", fontsize=6, ncol=2)
    _draw_phases(axes, phases, axes[0])
    return _save(fig, path)


def _times(record: Any) -> np.ndarray:
    t = record_get(record, "time")
    if t is None:
        raise ValueError("record: missing 'time'")
    return np.asarray(t, dtype=np.float64).reshape(-1)


def draw_figure(record: Any, name: str, path: str | Path, world: int = 0, phases: Mapping[str, float] | None = None) -> Path | None:
    """Draw the figure ``name`` (one of :data:`FIGURE_FILES`) of ``world`` into ``path``; None (nothing
    written) when its data are missing from the record."""
    if name not in _MAKERS:
        raise ValueError(f"figure: expected one of {', '.join(FIGURE_FILES)}, got {name!r}")
    return _MAKERS[name](record, _times(record), world, _phases(record, phases), Path(path))


def write_figures(record: Any, out_dir: str | Path, world: int = 0, phases: Mapping[str, float] | None = None) -> list[Path]:
    """Write the case-study figures of ``world`` under ``<out_dir>/figures``; return their paths.

    ``phases`` ({name: time [s]}, default ``record["phases"]``) are drawn as vertical lines. A
    figure whose data are missing from the record is skipped (and not returned).
    """
    t = _times(record)
    ph = _phases(record, phases)
    fig_dir = Path(out_dir) / "figures"
    out: list[Path] = []
    for name in FIGURE_FILES:
        p = _MAKERS[name](record, t, world, ph, fig_dir / name)
        if p is not None:
            out.append(p)
    return out


#: The keys of a record that the figures read.
FIGURE_KEYS = ("time", "true_force", "tactile_force", "desired_force", "interaction_wrench", "clik_error",
               "object_pose_error", "palm_pose", "object_pose", "push_wrench", "hand_target_offset",
               "grasp_margin", "grasp_load", "grasp_capacity")  # fmt: skip


_MAKERS = dict(zip(FIGURE_FILES, (_fig3, _fig5, _fig6, _fig7, _push, grasp_margin_figure), strict=True))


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
