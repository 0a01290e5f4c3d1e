"""The margin sweep's analytic boundary: which variants the grasp's capacity model predicts to hold.

Owns the capacity prediction (:func:`handle_capacity`, :func:`peak_handle_force`, :func:`predict`,
:func:`boundary`), the agreement count against a sweep's outcomes (:func:`agreement`), the analysis of
a finished sweep (:func:`analyze_sweep`) and the figure (:func:`plot_boundary`); the slip / twist
model behind the prediction of ``held`` is :mod:`wamhand_warp.tasks.case_study.margin_twist`.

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
   With ``payload=True`` (:func:`boundary`, what the analysis draws) the hand and object below the
   wrist's F/T sensor add to the apparent mass on x and z (the impedance acts on the F/T reading,
   whose compensation ``h_comp`` has no inertial term; :func:`~wamhand_warp.tasks.case_study.margin_twist.payload_mass`).
3. No overload iff every pulse stays under its capacity: ``e < e* = min_p F*_p / F_p(1 m)``.
4. Held (:mod:`wamhand_warp.tasks.case_study.margin_twist`): overload is not failure; the grasp
   slips while overloaded and the outcome is the twist that slip accumulates (predicted held: twist
   < 5 deg and slide < 10 mm). :func:`analyze_sweep` compares both predictions with a sweep.

The boundaries are computed from the model alone (no value is fitted to the sweep's outcomes).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["agreement", "analyze_sweep", "boundary", "handle_capacity", "held_limit", "nominal_grasp", "peak_handle_force",
           "plot_boundary", "predict"]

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
    handle = obj[:3, :3] @ np.asarray(cfg.scenario.handle_point, dtype=np.float64) + obj[:3, 3]
    return {"points": pts, "normals": normals, "force_n": np.asarray(cfg.scenario.desired_normal_forces, float),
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
        peak = np.asarray(s.push_axis_scale, dtype=np.float64)[axis] * s.push_amplitude_scale
    k_h = float(getattr(s, "person_stiffness", 300.0))
    d_h = float(getattr(s, "person_damping", 15.0))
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


def boundary(cfg, masses, frictions, g: dict | None = None, payload: bool = False) -> np.ndarray:
    """``e*`` [m] (len(masses), len(frictions)): the predicted largest excursion without overload.
    ``payload``: the peak force with the hand and object below the F/T sensor in the wrist's apparent
    mass (:func:`~wamhand_warp.tasks.case_study.margin_twist.payload_mass`), per mass; False: the bare
    impedance (:func:`peak_handle_force`)."""
    from wamhand_warp.tasks.case_study import margin_twist as mt

    g = nominal_grasp(cfg) if g is None else g
    per_m, dirs = peak_handle_force(cfg, g)
    cap = handle_capacity(g, masses, frictions, dirs)  # (M, F, P)
    if payload:
        drive = mt.pulse_drive(cfg, g)
        per_m = mt.handle_response(drive, 1.0, np.inf, payload=np.array([mt.payload_mass(cfg, m) for m in masses]))["peak"]
        return np.min(cap / np.maximum(per_m, 1e-12)[:, None], axis=2)
    return np.min(cap / np.maximum(per_m, 1e-12)[None, None], axis=2)


def agreement(rows: list[dict], limits=None, predicted=None) -> dict:
    """Count the variants the prediction classifies as the simulation does. ``rows``: dicts with
    ``friction``, ``person_excursion``, ``object_mass`` and ``held`` (bool); the prediction is either
    ``limits``, a function ``(mass, friction) -> e*`` (held iff the excursion is below it), or
    ``predicted``, a function ``row -> bool``. Returns ``{"agree", "total", "fraction", "disagree": [rows]}``."""
    if (limits is None) == (predicted is None):
        raise ValueError("agreement: give exactly one of limits, predicted")
    if predicted is None:
        predicted = lambda r: r["person_excursion"] < limits(r["object_mass"], r["friction"])  # noqa: E731
    agree, bad = 0, []
    for r in rows:
        pred = bool(predicted(r))
        if bool(r["held"]) == pred:
            agree += 1
        else:
            bad.append({**r, "predicted_held": pred})
    n = len(rows)
    return {"agree": agree, "total": n, "fraction": agree / n if n else None, "disagree": bad}


def held_limit(twist: dict) -> np.ndarray:
    """The largest excursion [m] (M, F) predicted held on ``twist``'s excursion grid (:func:`predict_twist`
    of :mod:`~wamhand_warp.tasks.case_study.margin_twist`), interpolated linearly in the twist at the
    first crossing of 5 deg (0 when the smallest is not held, the grid's end when all are)."""
    from wamhand_warp.runtime.outcomes import TWIST_DEG

    ex, tw, held = np.asarray(twist["excursions"]), twist["twist_deg"], twist["held"]
    out = np.full(held.shape[:2], ex[-1])
    for i, j in np.ndindex(*out.shape):
        bad = np.nonzero(~held[i, j])[0]
        if bad.size == 0:
            continue
        k = bad[0]
        if k == 0:
            out[i, j] = 0.0
        elif tw[i, j, k] >= TWIST_DEG > tw[i, j, k - 1]:
            out[i, j] = ex[k - 1] + (ex[k] - ex[k - 1]) * (TWIST_DEG - tw[i, j, k - 1]) / (tw[i, j, k] - tw[i, j, k - 1])
        else:  # the slide, not the twist, crossed first
            out[i, j] = ex[k - 1]
    return out


def plot_boundary(rows: list[dict], masses, frictions, limits: np.ndarray, path: str | Path,
                  held_limits: np.ndarray | None = None) -> Path:  # fmt: skip
    """Outcomes (held / not held) over the predicted capacity boundary ``e*(mu)`` and, with
    ``held_limits`` (:func:`held_limit`), the predicted limit of ``held`` (twist < 5 deg), one panel per
    mass; points are labelled "simulated / predicted twist [deg]" where rows carry them, and a last
    panel compares the two twists."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from wamhand_warp.runtime.outcomes import TWIST_DEG

    masses = list(masses)
    with_twist = any(r.get("predicted_twist_deg") is not None and r.get("twist_deg") is not None for r in rows)
    ncol = len(masses) + int(with_twist)
    fig, axes = plt.subplots(1, ncol, figsize=(4.0 * ncol, 4.2), squeeze=False)
    top = max(7.0, float(np.nanmax(100 * np.minimum(limits, 0.07))))
    for i, (ax, m) in enumerate(zip(axes[0], masses)):
        ax.plot(frictions, 100 * limits[i], color="k", linewidth=1.2, label="capacity limit e* (no overload)")
        ax.fill_between(frictions, 0, 100 * limits[i], color="tab:green", alpha=0.12)
        if held_limits is not None:
            ax.plot(frictions, 100 * held_limits[i], color="tab:blue", linestyle="--", linewidth=1.4,
                    label=f"predicted held (twist < {TWIST_DEG:g} deg)")  # fmt: skip
            ax.fill_between(frictions, 100 * limits[i], np.maximum(100 * held_limits[i], 100 * limits[i]),
                            color="tab:blue", alpha=0.08)  # fmt: skip
        sel = [r for r in rows if abs(r["object_mass"] - m) < 1e-9]
        for held, mk, col, lab in ((True, "o", "tab:green", "held (sim)"), (False, "x", "tab:red", "not held (sim)")):
            pts = [(r["friction"], 100 * r["person_excursion"]) for r in sel if bool(r["held"]) == held]
            if pts:
                ax.scatter(*zip(*pts), marker=mk, color=col, label=lab, zorder=3)
        miss = [(r["friction"], 100 * r["person_excursion"]) for r in sel
                if r.get("predicted_held") is not None and bool(r["predicted_held"]) != bool(r["held"])]  # fmt: skip
        if miss:
            ax.scatter(*zip(*miss), marker="s", s=110, facecolors="none", edgecolors="k", linewidths=1.0,
                       label="prediction disagrees", zorder=4)  # fmt: skip
        for r in sel:
            if r.get("twist_deg") is not None and r.get("predicted_twist_deg") is not None:
                ax.annotate(f"{r['twist_deg']:.1f}/{r['predicted_twist_deg']:.1f}", (r["friction"], 100 * r["person_excursion"]),
                            textcoords="offset points", xytext=(4, 3), fontsize=6.5)  # fmt: skip
        ax.set_title(f"object mass {m:g} kg", fontsize=10)
        ax.set_xlabel("friction mu")
        ax.set_ylim(0, top)
        ax.grid(True, linewidth=0.4, alpha=0.6)
    axes[0][0].set_ylabel("person excursion [cm]")
    handles = {}
    for ax in axes[0][: len(masses)]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles.keys()), loc="lower center", ncol=len(handles), fontsize=7.5,
               frameon=False)  # fmt: skip
    if with_twist:
        ax = axes[0][-1]
        sim = np.array([r["twist_deg"] for r in rows if r.get("predicted_twist_deg") is not None], float)
        pre = np.array([r["predicted_twist_deg"] for r in rows if r.get("predicted_twist_deg") is not None], float)
        held = np.array([bool(r["held"]) for r in rows if r.get("predicted_twist_deg") is not None])
        ax.scatter(pre[held], sim[held], marker="o", color="tab:green", label="held (sim)")
        ax.scatter(pre[~held], sim[~held], marker="x", color="tab:red", label="not held (sim)")
        lo, hi = 0.2, max(100.0, float(np.nanmax(np.r_[pre, sim])) * 1.2)
        ax.plot([lo, hi], [lo, hi], color="0.5", linewidth=0.8, label="sim = predicted")
        ax.axhline(TWIST_DEG, color="tab:red", linewidth=0.8, linestyle=":")
        ax.axvline(TWIST_DEG, color="tab:blue", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_xlabel("predicted twist [deg] (slip + elastic)")
        ax.set_ylabel("simulated twist (max) [deg]")
        ax.set_title("twist: simulated vs predicted", fontsize=10)
        ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
        ax.legend(fontsize=6.5, loc="upper left")
    fig.suptitle("Margin sweep: simulated outcomes over the predicted boundaries"
                 + (" (labels: simulated / predicted twist [deg])" if with_twist else ""), fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 0.94))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def analyze_sweep(out_dir: str | Path, cfg=None, figure: str | Path | None = None) -> dict:
    """Predicted vs simulated outcomes of a finished margin sweep in ``out_dir`` (rows with
    ``param.friction``, ``param.person_excursion``, ``param.object_mass`` and ``success``).

    Returns ``{"rows"`` (each with the simulated and ``predicted_twist_deg`` / ``predicted_held``),
    ``"masses", "frictions", "limits"`` (the capacity boundary e* on the sweep's grid, the payload below
    the F/T sensor included; ``"limits_bare"`` without it), ``"held_limits"`` (the predicted limit of
    held), ``"agreement"`` (the twist prediction vs the simulated held), ``"agreement_capacity"`` (the
    capacity boundary vs the simulated held), ``"agreement_live_margin"}`` (the capacity boundary vs
    the sign of the least live grasp margin, the overload it predicts; ``_bare``: the same without the
    payload) and
    draws ``figure`` (default ``out_dir/margin_boundary.png``)."""
    from wamhand_warp.sweep.storage import load_results
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.margin_twist import predict_twist

    cfg = ExperimentCfg() if cfg is None else cfg
    rows = []
    for r in load_results(out_dir):
        held = r.get("success", r.get("held"))
        rows.append({"friction": float(r["param.friction"]), "person_excursion": float(r["param.person_excursion"]),
                     "object_mass": float(r["param.object_mass"]), "held": bool(held),
                     "grasp_margin_min": r.get("grasp_margin_min"), "twist_deg": r.get("object_twist_deg_max"),
                     "slip_m": r.get("object_slip_m"), "verdict": r.get("verdict"),
                     "variant": r.get("variant_id", r.get("id", r.get("variant")))})  # fmt: skip
    masses = sorted({r["object_mass"] for r in rows})
    fr = sorted({r["friction"] for r in rows})
    ex = sorted({r["person_excursion"] for r in rows})
    fine = np.linspace(min(fr), max(fr), 19)
    g = nominal_grasp(cfg)
    lim_fine = boundary(cfg, masses, fine, g, payload=True)
    lim_grid = boundary(cfg, masses, fr, g, payload=True)
    lim_bare = boundary(cfg, masses, fr, g)
    tw = predict_twist(cfg, masses, fr, ex, g)
    ex_fine = np.linspace(0.0025, max(0.07, max(ex)), 28)
    held_fine = held_limit(predict_twist(cfg, masses, fine, ex_fine, g))
    for r in rows:
        i, j, k = masses.index(r["object_mass"]), fr.index(r["friction"]), ex.index(r["person_excursion"])
        r.update(predicted_twist_deg=float(tw["twist_deg"][i, j, k]), predicted_slide_m=float(tw["slide_m"][i, j, k]),
                 predicted_held=bool(tw["held"][i, j, k]), predicted_overloaded=bool(tw["overloaded"][i, j, k]),
                 excursion_limit=float(lim_grid[i, j]))  # fmt: skip

    def limit(m, mu):
        return float(lim_grid[masses.index(m), fr.index(mu)])

    def limit_bare(m, mu):
        return float(lim_bare[masses.index(m), fr.index(mu)])

    # the boundary predicts the onset of overload: compare it also with the sign of the live margin
    live = [{**r, "held": r["grasp_margin_min"] > 0.0} for r in rows if r.get("grasp_margin_min") is not None]
    plot_boundary(rows, masses, fine, lim_fine, figure or Path(out_dir) / "margin_boundary.png", held_limits=held_fine)
    return {"rows": rows, "masses": masses, "frictions": fr, "limits": lim_grid, "limits_bare": lim_bare, "twist": tw,
            "held_limits": held_limit(predict_twist(cfg, masses, fr, ex_fine, g)),
            "agreement": agreement(rows, predicted=lambda r: r["predicted_held"]),
            "agreement_capacity": agreement(rows, limit), "agreement_live_margin": agreement(live, limit),
            "agreement_capacity_bare": agreement(rows, limit_bare),
            "agreement_live_margin_bare": agreement(live, limit_bare)}  # fmt: skip
