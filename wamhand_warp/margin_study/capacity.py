"""The margin sweep's analytic boundary: which variants the grasp's capacity model predicts to hold.

Owns the capacity prediction (:func:`handle_capacity`, :func:`peak_handle_force`, :func:`predict`,
:func:`boundary`). The slip / twist model behind the prediction of ``held`` is
:mod:`wamhand_warp.margin_study.twist`; the analysis of a finished sweep (agreement counts,
figure) is :mod:`wamhand_warp.margin_study.analysis`.

Prediction, per variant (an :class:`~wamhand_warp.tasks.case_study.cfg.ExperimentCfg`), with no simulation:

1. Capacity at the handle (:func:`handle_capacity`): the nominal grasp (fingertip contact points of
   the planned grasp, normals along the grasp axis, the desired normal forces 5 / 5 / 10 N, the
   contact model's ``mu`` and ``mu_t``), the friction wrench it must supply for the object's weight
   as the preload, and the largest handle force ``F*`` along a direction ``d`` for which the load stays
   inside the soft-finger friction set: ``max { F : u(w_weight + F w_d) <= 1 }``
   (:mod:`wamhand_warp.control.margin`). Because ``u`` scales as ``1 / mu``, ``F*(mu)`` is the level
   ``mu`` crossing of ``u_1(w_weight + F w_d)`` (``u`` at ``mu = 1``), evaluated in one batched launch.
2. Handle force at the excursion (:func:`peak_handle_force`): each of the person's pulses (the seeded
   timing and directions, a raised-cosine excursion of the hand target) pulls the handle through the
   human stiffness and damping; the handle moves as the wrist impedance lets it, per base axis: x and z
   (compliant) the translational impedance ``M x'' + D x' + K x = f``, y (stiff in translation) through
   the compliant wrist rotation about z, ``I/L^2, D_o/L^2, K_o/L^2`` at the handle's lever ``L`` from
   the wrist. The force is linear in the excursion: ``F_p(e) = e F_p(1 m)``.
   With the payload (:func:`~wamhand_warp.margin_study.twist.payload_boundary`, what the
   analysis draws) the hand and object below the wrist's F/T sensor add to the apparent mass on x and
   z (the impedance acts on the F/T reading, whose compensation ``h_comp`` has no inertial term).
3. No overload iff every pulse stays under its capacity: ``e < e* = min_p F*_p / F_p(1 m)``.
4. Held (:mod:`wamhand_warp.margin_study.twist`): overload is not failure; the grasp
   slips while overloaded and the outcome is the twist that slip accumulates (predicted held: twist
   < 5 deg and slide < 10 mm). :mod:`~wamhand_warp.margin_study.analysis` compares both with a sweep.

The boundaries are computed from the model alone (no value is fitted to the sweep's outcomes).
"""

from __future__ import annotations

import math
import numpy as np

__all__ = ["boundary", "handle_capacity", "nominal_grasp", "peak_handle_force", "predict"]

GRAVITY = 9.81


def nominal_grasp(cfg) -> dict:
    """Contact points, normals (finger into object), normal forces, handle point and object centre of the
    planned grasp at t = 0, world frame (from the scene's set-up IK and the fingertips' FK)."""
    from wamhand_warp.control.clik import finger_kinematics
    from wamhand_warp.model.scene import contact_hand_q, initial_configuration
    from wamhand_warp.tasks.case_study import scenario as sc

    scene = sc.scene_for_scenario(cfg.scenario, cfg.scene)
    ini = initial_configuration(scene)
    tips_w = finger_kinematics(contact_hand_q(ini)[None], device="cpu")["frames"][0, :, 3, :3].astype(np.float64)
    palm = ini.palm_pose
    pts = tips_w @ palm[:3, :3].T + palm[:3, 3]
    axis = pts[2] - 0.5 * (pts[0] + pts[1])
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    normals = np.stack([axis, axis, -axis])
    obj = ini.object_pose
    handle = obj[:3, :3] @ np.asarray(cfg.scenario.person.handle_point, dtype=np.float64) + obj[:3, 3]
    return {"points": pts, "normals": normals, "force_n": np.asarray(cfg.scenario.grasp.desired_normal_forces, float),
            "handle": handle, "centre_of_mass": obj[:3, 3].copy(), "palm": palm}  # fmt: skip


def _grasp_problem(g: dict):
    from wamhand_warp.control.margin import grasp_frame_reference

    c = g["points"].mean(axis=0)
    r = grasp_frame_reference(g["points"])
    return c, r, (g["points"] - c) @ r, g["normals"] @ r


def _wrench(r, c, point, force) -> np.ndarray:
    """[moment about c; force] in the grasp frame of a world force at a world point."""
    return np.r_[r.T @ np.cross(point - c, force), r.T @ force]


def handle_capacity(g: dict, mass: np.ndarray, mu: np.ndarray, directions: np.ndarray, f_max: float = 40.0,
                    samples: int = 161) -> np.ndarray:
    """``F*`` [N] (len(mass), len(mu), len(directions)): largest handle force along each world direction
    that the nominal grasp ``g`` carries with the object's weight, per mass [kg] and friction."""
    import warp as wp

    from wamhand_warp.control.margin import DEFAULT_ITERATIONS
    from wamhand_warp.kernels import margin as km

    c, r, pts, nrm = _grasp_problem(g)
    mass, mu, directions = np.atleast_1d(mass), np.atleast_1d(mu), np.atleast_2d(directions)
    forces = np.linspace(0.0, f_max, samples)
    rows = []
    for m in mass:
        # the grasp supplies the weight's opposite and the handle force's opposite
        w0 = -_wrench(r, c, g["centre_of_mass"], np.array([0.0, 0.0, -m * GRAVITY]))
        for d in directions:
            e = -_wrench(r, c, g["handle"], d / np.linalg.norm(d))
            rows.append(w0[None] + forces[:, None] * e[None])
    wr = np.concatenate(rows)  # (len(mass) * len(dir) * samples, 6)
    n = wr.shape[0]
    cap, usage = wp.zeros((n, 6), dtype=wp.float32, device="cpu"), wp.zeros(n, dtype=wp.float32, device="cpu")
    tile = lambda x: wp.array(np.broadcast_to(x.astype(np.float32), (n, *x.shape)).copy(), dtype=wp.vec3, device="cpu")  # noqa: E731
    wp.launch(km.grasp_capacity_kernel, dim=n,
              inputs=[tile(pts), tile(nrm), wp.array(np.tile(g["force_n"], (n, 1)).astype(np.float32), device="cpu"),
                      wp.array(wr.astype(np.float32), device="cpu"), wp.full(n, 1.0, dtype=wp.float32, device="cpu"),
                      wp.full(n, _mu_t_per_mu(), dtype=wp.float32, device="cpu"), DEFAULT_ITERATIONS],
              outputs=[cap, usage], device="cpu")  # fmt: skip
    u1 = usage.numpy().astype(np.float64).reshape(len(mass), len(directions), samples)  # u at mu = 1
    out = np.zeros((len(mass), len(mu), len(directions)))
    for i in range(len(mass)):
        for k in range(len(directions)):
            for j, m_ in enumerate(mu):
                over = np.nonzero(u1[i, k] > m_)[0]
                if over.size == 0:
                    out[i, j, k] = f_max
                elif over[0] == 0:
                    out[i, j, k] = 0.0
                else:  # linear interpolation of the crossing
                    a, b = over[0] - 1, over[0]
                    fa, fb = u1[i, k, a] - m_, u1[i, k, b] - m_
                    out[i, j, k] = forces[a] + (forces[b] - forces[a]) * (-fa) / (fb - fa)
    return out


def _mu_t_per_mu() -> float:
    from wamhand_warp.model.contact_model import torsional_coefficient

    return torsional_coefficient(1.0)  # mu_t is proportional to mu


def _bump(u: np.ndarray, shape: str) -> np.ndarray:
    uc = np.clip(u, 0.0, 1.0)
    if shape == "min_jerk":
        b = 64.0 * uc**3 * (1.0 - uc) ** 3
    else:
        b = 0.5 * (1.0 - np.cos(2.0 * np.pi * uc))
    return np.where((u > 0) & (u < 1), b, 0.0)


def _axis_models(cfg, g: dict) -> list[tuple[float, float, float]]:
    """(mass, damping, stiffness) of the handle's motion along base x, y, z (see the module docstring)."""
    imp = cfg.controller.impedance
    m, d = imp.mass, imp.damping
    kp, ko = imp.stiffness_p, imp.stiffness_o
    lever = float(np.hypot(*(g["handle"] - g["palm"][:3, 3])[:2]))  # wrist z axis to the handle
    l2 = lever * lever
    return [(m[0], d[0], kp[0]), (m[5] / l2, d[5] / l2, ko[2] / l2), (m[2], d[2], kp[2])]


def peak_handle_force(cfg, g: dict | None = None, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Per pulse of the person, the peak handle force along its direction per metre of excursion [N/m]
    and the direction (P, 3) (the person's stiffness / damping and the wrist impedance of ``cfg``)."""
    from wamhand_warp.tasks.case_study import scenario as sc

    g = nominal_grasp(cfg) if g is None else g
    s = cfg.scenario
    try:  # the arm model's unit profile (timing / directions of the seeded pulses)
        prof = sc.push_profile(s, unit=True)
        peak = np.asarray(prof.peak_force, dtype=np.float64)
    except TypeError:  # a scenario module without the arm model: same stream, factor from the axis scale
        prof = sc.push_profile(s)
        axis = np.argmax(np.abs(prof.direction), axis=-1)
        peak = np.asarray(s.push.axis_scale, dtype=np.float64)[axis] * s.push.amplitude_scale
    k_h = float(s.person.stiffness)
    d_h = float(s.person.damping)
    models = _axis_models(cfg, g)
    out = np.zeros(prof.count)
    for p in range(prof.count):
        t = np.arange(0.0, prof.duration[p] + 1e-9, dt)
        x_t = peak[p] * _bump(t / prof.duration[p], prof.shape)[:, None] * prof.direction[p][None]  # per metre
        v_t = np.gradient(x_t, dt, axis=0)
        f = np.zeros_like(x_t)
        for a, (m, d, k) in enumerate(models):
            x = v = 0.0
            for i in range(t.size):  # semi-implicit Euler of the wrist's handle motion under the person's pull
                fa = k_h * (x_t[i, a] - x) + d_h * (v_t[i, a] - v)
                f[i, a] = fa
                v += dt * (fa - d * v - k * x) / m
                x += dt * v
        out[p] = float(np.max(f @ prof.direction[p]))
    return out, np.asarray(prof.direction, dtype=np.float64)


def predict(cfg, excursion: float, mass: float, mu: float, g: dict | None = None) -> dict:
    """Predicted outcome of one variant: ``held`` (bool), ``excursion_limit`` [m] (``e*``), ``ratio``
    (largest peak handle force / capacity over the pulses at this excursion)."""
    g = nominal_grasp(cfg) if g is None else g
    per_m, dirs = peak_handle_force(cfg, g)
    cap = handle_capacity(g, [mass], [mu], dirs)[0, 0]
    limit = float(np.min(cap / np.maximum(per_m, 1e-12))) if per_m.size else math.inf
    return {"held": bool(excursion < limit), "excursion_limit": limit,
            "ratio": float(np.max(excursion * per_m / np.maximum(cap, 1e-12))) if per_m.size else 0.0}  # fmt: skip


def boundary(cfg, masses, frictions, g: dict | None = None) -> np.ndarray:
    """``e*`` [m] (len(masses), len(frictions)): the predicted largest excursion without overload, on
    the bare impedance (:func:`peak_handle_force`; with the payload below the F/T sensor:
    :func:`wamhand_warp.margin_study.twist.payload_boundary`)."""
    g = nominal_grasp(cfg) if g is None else g
    per_m, dirs = peak_handle_force(cfg, g)
    cap = handle_capacity(g, masses, frictions, dirs)  # (M, F, P)
    return np.min(cap / np.maximum(per_m, 1e-12)[None, None], axis=2)
