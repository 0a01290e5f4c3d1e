"""The grasp margin at the engine's contacts (ground truth, for metrics) and each pad's friction usage.

Owns :class:`TrueGraspMargin` (kernel :mod:`wamhand_warp.kernels.margin_truth`) and its NumPy float64
reference :func:`true_margin_reference`. The model is :mod:`wamhand_warp.control.margin`'s, fed with the
engine's hand/object contacts (points, normals, normal and tangential forces) instead of the controller's
sensed ones; it is engine ground truth, recorded beside the sensed margin and never read by the controller.
What the seam does not carry: the pads' condim-4 torsional moments (not in the load; their capacity is).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from wamhand_warp.control import margin as cm
from wamhand_warp.kernels import margin_truth as kt

__all__ = ["TrueGraspMargin", "true_margin_reference"]


def _pad_aggregate(pad, point, normal, force_n, force_t, sensed_point, sensed_normal):
    fsum = np.zeros(3)
    pts = np.asarray(sensed_point, dtype=np.float64).copy()
    nrm = np.asarray(sensed_normal, dtype=np.float64).copy()
    tabs = np.zeros(3)
    for i in range(3):
        sel = pad == i
        if not np.any(sel):
            continue
        fn = force_n[sel]
        fsum[i] = fn.sum()
        if fsum[i] > 0:
            pts[i] = (fn[:, None] * point[sel]).sum(axis=0) / fsum[i]
            v = (fn[:, None] * normal[sel]).sum(axis=0)
            nrm[i] = v / np.linalg.norm(v)
        tabs[i] = np.linalg.norm(force_t[sel], axis=1).sum()
    return fsum, pts, nrm, tabs


def true_margin_reference(pad, point, normal, force_n, force_t, sensed_point, sensed_normal, mu: float,
                          mu_t: float) -> dict:
    """One world of :class:`TrueGraspMargin` in float64 from its valid contact slots (arrays of the slots:
    ``pad`` (K,), ``point`` / ``normal`` / ``force_t`` (K, 3), ``force_n`` (K,)). Returns ``load`` (6,),
    ``capacity`` (6,), ``usage``, ``margin``, ``pad_usage`` (3,), ``worst_pad``."""
    pad = np.asarray(pad, dtype=np.int64)
    point, normal = np.asarray(point, float).reshape(-1, 3), np.asarray(normal, float).reshape(-1, 3)
    force_n, force_t = np.asarray(force_n, float).reshape(-1), np.asarray(force_t, float).reshape(-1, 3)
    fsum, pts, nrm, tabs = _pad_aggregate(pad, point, normal, force_n, force_t, sensed_point, sensed_normal)
    with np.errstate(divide="ignore", invalid="ignore"):
        pad_usage = np.where(fsum > 0, tabs / (mu * fsum), np.nan)
    worst = int(np.nanargmax(pad_usage)) if np.any(np.isfinite(pad_usage)) else -1
    c = pts.mean(axis=0)
    r = cm.grasp_frame_reference(pts)
    on_pad = (pad >= 0) & (pad <= 2)
    f = force_t[on_pad].sum(axis=0)
    m = np.cross(point[on_pad] - c, force_t[on_pad]).sum(axis=0)
    t_axis = float(((force_n[on_pad, None] * normal[on_pad] + force_t[on_pad]) @ r[:, 0]).sum())
    load = np.r_[r.T @ m, r.T @ f]
    load[3] = t_axis
    out = {"load": load, "pad_usage": pad_usage, "worst_pad": worst}
    if fsum.sum() < cm.MIN_GRASP_FORCE:
        out.update(capacity=np.zeros(6), usage=math.nan, margin=math.nan)
        return out
    pg, ng = (pts - c) @ r, nrm @ r
    cap = cm.capacity_reference(pg, ng, fsum, mu, mu_t)
    cap[3] = cm.axis_capacity_reference(ng, fsum)
    u = cm.usage_reference(pg, ng, fsum, load, mu, mu_t)
    out.update(capacity=cap, usage=u, margin=1.0 - u)
    return out


class TrueGraspMargin:
    """Batched ground-truth grasp margin and pad friction usage of every world (engine contacts).

    Args:
        world_count: number of worlds.
        mu: sliding coefficient pad/object, scalar or (world_count,) (the engine's).
        device: Warp device.
        iterations: golden-section steps per level of the dual search.

    Outputs (overwritten by :meth:`step`): ``load``, ``capacity`` (world_count, 6) (as
    :class:`~wamhand_warp.control.margin.GraspMargin`'s); ``usage``, ``margin`` (world_count,) (NaN
    without a grasp); ``pad_usage`` (world_count, 3) [1]; ``worst_pad`` (world_count,) int32 (-1: none).
    """

    def __init__(self, world_count: int, *, mu=0.8, device=None, iterations: int = cm.DEFAULT_ITERATIONS) -> None:
        if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        if isinstance(iterations, bool) or not isinstance(iterations, int) or not 4 <= iterations <= 60:
            raise ValueError(f"iterations: expected an integer 4..60, got {iterations!r}")
        self.world_count = w = world_count
        self.device = d = wp.get_device(device)
        self.iterations = iterations
        self.mu = wp.zeros(w, dtype=wp.float32, device=d)
        self.mu_t = wp.zeros(w, dtype=wp.float32, device=d)
        self.set_friction(mu)
        self.load = wp.zeros((w, 6), dtype=wp.float32, device=d)
        self.capacity = wp.zeros((w, 6), dtype=wp.float32, device=d)
        self.usage = wp.full(w, math.nan, dtype=wp.float32, device=d)
        self.margin = wp.full(w, math.nan, dtype=wp.float32, device=d)
        self.pad_usage = wp.full((w, 3), math.nan, dtype=wp.float32, device=d)
        self.worst_pad = wp.full(w, -1, dtype=wp.int32, device=d)
        #: The engine pads the capacity used: force-weighted points and normals (world), normal forces [N].
        self.pad_point = wp.zeros((w, 3), dtype=wp.vec3, device=d)
        self.pad_normal = wp.zeros((w, 3), dtype=wp.vec3, device=d)
        self.pad_force = wp.zeros((w, 3), dtype=wp.float32, device=d)

    set_friction = cm.GraspMargin.set_friction

    def step_arrays(self, contact_count, contact_pad, contact_point, contact_normal, contact_force_n,
                    contact_force_t, sensed_point, sensed_normal, with_capacity: bool = True) -> None:
        """One launch over all worlds (shapes as in the kernel)."""
        wp.launch(
            kt.true_grasp_margin_kernel, dim=self.world_count,
            inputs=[contact_count, contact_pad, contact_point, contact_normal, contact_force_n, contact_force_t,
                    sensed_point, sensed_normal, self.mu, self.mu_t, float(cm.MIN_GRASP_FORCE),
                    int(self.iterations), int(bool(with_capacity))],
            outputs=[self.load, self.capacity, self.usage, self.margin, self.pad_usage, self.worst_pad,
                     self.pad_point, self.pad_normal, self.pad_force],
            device=self.device,
        )  # fmt: skip

    def step(self, signals, controller, with_capacity: bool = True) -> None:
        """From the engine's :class:`~wamhand_warp.engines.signals.EngineSignals` (the controller's pad
        points and normals stand in for a pad without an engine contact)."""
        s = signals
        self.step_arrays(s.contact_count, s.contact_pad, s.contact_point, s.contact_normal, s.contact_force_n,
                         s.contact_force_t, controller.contact_point, controller.contact_normal, with_capacity)

    def torque_breakaway(self, torque_axis, preload=None) -> tuple:
        """Pure torque capacity and breakaway from ``preload`` (default the current true ``load``) about a
        world torque axis per world, at the engine pads of the last :meth:`step`; (world_count,) [N m] each."""
        return cm.GraspMargin.torque_breakaway(_AsSensed(self), self.pad_point, self.pad_normal, self.pad_force,
                                               torque_axis, preload)


class _AsSensed:
    """A :class:`TrueGraspMargin` seen as a GraspMargin with the engine's normals as they are."""

    normals = "sensed"

    def __init__(self, block: TrueGraspMargin) -> None:
        self.world_count, self.device, self.iterations = block.world_count, block.device, block.iterations
        self.mu, self.mu_t, self.load = block.mu, block.mu_t, block.load
