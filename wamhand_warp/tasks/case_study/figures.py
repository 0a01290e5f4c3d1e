"""The case study's figures of one world (paper section IV, Figs. 3, 5, 6, 7), on :mod:`wamhand_warp.io.figures`.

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

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wamhand_warp.io.figures import (  # noqa: F401 (PLOT_BUCKETS, envelope: re-exported for the callers)
    _XYZ,
    _XYZ_COLORS,
    PLOT_BUCKETS,
    _draw_phases,
    _new_figure,
    _phases,
    _plot,
    _plot_xyz,
    _save,
    _times,
    envelope,
    prebuild_shapes,
    record_get,
    world_series,
)

#: Figure files written by :func:`write_figures`, under ``<out_dir>/figures``.
FIGURE_FILES = (
    "fig3_contact_forces.png",
    "fig5_interaction_wrench.png",
    "fig6_clik_error.png",
    "fig7_object_pose_error.png",
    "push_profile.png",
    "grasp_margin.png",
)


_FINGER_NAMES = ("finger 1", "finger 2", "thumb")


#: (rows, inches per row) of each figure as a run draws it (:func:`prebuild_figures`).
FIGURE_SHAPES = {"fig3_contact_forces.png": (3, 2.3), "fig5_interaction_wrench.png": (2, 2.8),
                 "fig6_clik_error.png": (3, 2.3), "fig7_object_pose_error.png": (2, 2.8),
                 "push_profile.png": (3, 2.8), "grasp_margin.png": (2, 2.8)}  # fmt: skip


def prebuild_figures(names=FIGURE_FILES) -> None:
    """Build the empty figures of ``names`` ahead (:func:`wamhand_warp.io.figures.prebuild_shapes`)."""
    prebuild_shapes(FIGURE_SHAPES[name] for name in names)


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


#: The figures, most expensive first (rows of axes, curves): the order the free output workers take them in.
FIGURE_ORDER = ("fig3_contact_forces.png", "fig6_clik_error.png", "push_profile.png", "grasp_margin.png",
                "fig5_interaction_wrench.png", "fig7_object_pose_error.png")  # fmt: skip
#: Relative cost of each figure once the run is over (CPU seconds of a warm worker, measured on the
#: default run: three rows of axes ~0.55 s, two rows ~0.35 s): how the output workers split the work.
FIGURE_COST = {"fig3_contact_forces.png": 0.55, "fig6_clik_error.png": 0.55, "push_profile.png": 0.55,
               "grasp_margin.png": 0.35, "fig5_interaction_wrench.png": 0.35, "fig7_object_pose_error.png": 0.35}  # fmt: skip


# The recording's plots (io/recording.py): group -> (tab title, [(panel, [(record key, column, series label), ...], unit), ...])
_PLOT_PANELS = {
    "fig3_contact_forces": [
        (
            pad,
            [("true_force", k, "true"), ("tactile_force", k, "tactile"), ("desired_force", k, "desired")],
            "N",
        )
        for k, pad in enumerate(("finger1", "finger2", "thumb"))
    ],
    "fig5_interaction_wrench": [
        ("force", [("interaction_wrench", k, f"f{a}") for k, a in enumerate("xyz")], "N"),
        ("torque", [("interaction_wrench", 3 + k, f"m{a}") for k, a in enumerate("xyz")], "N m"),
    ],
    "fig6_clik_error": [
        ("wrist_position", [("clik_error", k, f"e{a}") for k, a in enumerate("xyz")], "m"),
        ("wrist_orientation", [("clik_error", 3 + k, f"eo{a}") for k, a in enumerate("xyz")], "-"),
        ("fingers", [("clik_error", 6 + k, n) for k, n in enumerate(("finger1", "finger2", "thumb"))], "m"),
    ],
    "fig7_object_pose_error": [
        ("position", [("object_pose_error", k, a) for k, a in enumerate("xyz")], "m"),
        ("orientation", [("object_pose_error", 3 + k, a) for k, a in enumerate("xyz")], "rad"),
    ],
    "push": [
        ("force", [("push_wrench", k, f"f{a}") for k, a in enumerate("xyz")], "N"),
        ("torque", [("push_wrench", 3 + k, f"m{a}") for k, a in enumerate("xyz")], "N m"),
    ],
}


_PLOT_TITLES = {
    "fig3_contact_forces": "Fig. 3 contact forces",
    "fig5_interaction_wrench": "Fig. 5 wrist wrench",
    "fig6_clik_error": "Fig. 6 CLIK error",
    "fig7_object_pose_error": "Fig. 7 object pose error",
    "push": "Push",
}



RECORDING_PLOTS = {group: (_PLOT_TITLES[group], panels) for group, panels in _PLOT_PANELS.items()}
