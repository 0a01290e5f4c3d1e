"""The margin sweep's prediction of the outcome ``held``: how far the grasp slips and twists while overloaded.

Owns the slip model (:func:`handle_response`, :func:`slip_kinematics`, :func:`predict_twist`); the
capacity and the nominal grasp are :mod:`wamhand_warp.margin_study.capacity`'s. No simulation,
no value fitted to a sweep's outcomes: every parameter is the configuration's (the person's stiffness
``K_h`` and damping ``D_h``, the seeded pulses, the wrist impedance, the hand's and object's masses),
the analytic capacity, or the one ESTIMATE :data:`PAD_COMPLIANCE_DEG_PER_NM`.

Model, per pulse ``p`` of the person (direction ``d_p``, the seeded timing, excursion ``e``):

1. **The handle chain** (as :func:`~wamhand_warp.margin_study.capacity.peak_handle_force`):
   the hand target ``x_t(t) = e b_p(t) d_p`` pulls the handle ``x_h`` through ``K_h``, ``D_h``,
   ``f = K_h (x_t - x_h) + D_h (v_t - v_h)``; the wrist carries ``f`` through its impedance per base
   axis, ``(M + m_p) x_w'' + D x_w' + K x_w = f``, with ``m_p`` (:func:`payload_mass`, x and z) the hand
   and object below the F/T sensor: the impedance acts on the F/T reading, whose compensation
   ``h_comp`` has no inertial term, so their inertial force reads as load.
2. **The grasp as a friction (rigid-plastic) element** between the handle and the wrist:
   ``x_h = x_w + s d_p``. It sticks (``s' = 0``) while ``f . d_p <= F*_p`` (the capacity along
   ``d_p`` with the weight's preload) and slides (``s' >= 0``) so that ``f . d_p = F*_p`` once the pull
   exceeds it; likewise back (``s' <= 0``) once the wrist's rebound pushes against ``d_p`` beyond the
   capacity in that direction ``F*_-p``. Slip relieves the pull through the person's spring in series with the wrist: in the
   quasi-static limit (a slow pulse) ``s = (F_p - F*_p) / k_s``, ``k_s = K_h K_w / (K_h + K_w)``,
   ``F_p`` the peak pull without slip and ``K_w`` the wrist's stiffness along ``d_p``; zero below the
   capacity and linear in the excess. The pulse's fast dynamics (the wrist's mass and damping) are
   integrated (semi-implicit Euler, the update of ``s`` implicit so the constraint holds exactly).
3. **Slip kinematics** (:func:`slip_kinematics`): the object slides in the hand along the normal of
   the friction set at the load where it breaks away (maximum dissipation): the twist
   ``xi = -grad u(w*)`` (``u`` the gauge of :mod:`wamhand_warp.control.margin`, ``w* = w_weight + F*_p e_p``,
   by central differences of the batched kernel). The handle moves ``delta_p = (v + omega x (h - c)) . d_p``
   per unit twist, so a handle slip ``s`` turns the object by ``s omega / delta_p`` (a rotation
   vector; about the grasp axis and ``|omega| / delta_p ~ 1 / 0.085 m`` for the vertical pulses) and
   moves its origin by ``s (v + omega x (o - c)) / delta_p``.
4. **Accumulation**: slips add as vectors over the pulses in time order (a pull up and a push down
   slip in opposite senses about the grasp axis); the twist is the largest norm of the running sum at
   each pulse's peak (before any back slip), rebound and end, plus the pads' elastic twist under the pulse's grasp-axis torque (``pad_compliance``, ESTIMATE:
   the breakaway fixture's elastic slope, ~5.5 deg per N m, benchmarks/RESULTS.md; 0 turns it off).
   Predicted held: twist < :data:`~wamhand_warp.tasks.case_study.outcomes.TWIST_DEG` and slide <
   :data:`~wamhand_warp.tasks.case_study.outcomes.SLID_OUT_M` (``dropped`` by lost contact is not modelled).

Not modelled: the object's own inertia in the chain (only as payload of the wrist), the change of the normal forces while sliding, the coupling of
the pulse's off-axis force components to the slip, the table phase's press, geometric stops (the
box edge on a finger link, ~14 deg), lost contact.
"""

from __future__ import annotations

import math

import numpy as np

from wamhand_warp.tasks.case_study.outcomes import SLID_OUT_M, TWIST_DEG

__all__ = ["PAD_COMPLIANCE_DEG_PER_NM", "handle_response", "payload_boundary", "payload_mass", "predict_twist",
           "pulse_drive", "series_stiffness", "slip_kinematics"]  # fmt: skip

#: Elastic twist of the grasp about its axis per N m of torque [deg / (N m)]: ESTIMATE, the breakaway
#: fixture's elastic slope (benchmarks/RESULTS.md, "the pads' compliance alone twists the object").
PAD_COMPLIANCE_DEG_PER_NM = 5.5


def series_stiffness(k_a: float, k_b: float) -> float:
    """Two springs in series [N/m]: ``k_a k_b / (k_a + k_b)``."""
    return k_a * k_b / (k_a + k_b)


def pulse_drive(cfg, g: dict, dt: float = 1e-3) -> dict:
    """The pulses of ``cfg``'s person per metre of excursion on a common time grid (zero outside each
    pulse: the person lets go), with the wrist's per-axis (mass, damping, stiffness) at the handle."""
    from wamhand_warp.margin_study import capacity as ms
    from wamhand_warp.tasks.case_study import scenario as sc

    s = cfg.scenario
    prof = sc.push_profile(s, unit=True)
    peak = np.asarray(prof.peak_force, dtype=np.float64)
    dur = np.asarray(prof.duration, dtype=np.float64)
    t = np.arange(0.0, (dur.max() if dur.size else 0.0) + 1e-9, dt)
    u = t[None, :] / dur[:, None]  # (P, T)
    b = peak[:, None] * ms._bump(u, prof.shape)
    x_t = b[..., None] * prof.direction[:, None, :]  # (P, T, 3) per metre
    v_t = np.gradient(x_t, dt, axis=1)
    inside = (u >= 0.0) & (u <= 1.0)
    return {"t": t, "dt": dt, "x_t": x_t, "v_t": v_t, "inside": inside, "direction": np.asarray(prof.direction, float),
            "start": np.asarray(prof.start, float), "models": np.asarray(ms._axis_models(cfg, g), dtype=np.float64),
            "k_h": float(s.person.stiffness), "d_h": float(s.person.damping)}  # fmt: skip


def handle_response(drive: dict, excursion, capacity, capacity_back=np.inf, payload=0.0,
                    history: list | None = None) -> dict:  # fmt: skip
    """The handle chain with the grasp as a two-sided friction element, every variant and pulse in one
    vectorised integration (module docstring, items 1-2). Inputs broadcast to a variant shape ``V``
    (+ (P,) for the pulses): ``excursion`` [m] (V,), ``capacity`` ``F*`` [N] along each pulse's
    direction and ``capacity_back`` against it (V + (P,); ``inf``: no slip, the rigid grasp of
    :func:`~wamhand_warp.margin_study.capacity.peak_handle_force`), ``payload`` [kg] (V,): the
    mass below the wrist's F/T sensor, added to the wrist's apparent mass on x and z.

    Returns arrays V + (P,): ``peak`` (largest pull along ``d``), ``rebound`` (largest push against it,
    the wrist springing back), ``slip_forward`` / ``slip_back`` (the slip along / against ``d`` [m],
    both >= 0), ``slip_at_rebound`` (the forward slip when the first backward slip starts, else its
    final value) and ``slip`` (net, forward - back). ``history``: a list that gets ``(f . d, net slip,
    x_w . d)`` per time step (to check the time course)."""
    e = np.asarray(excursion, dtype=np.float64)[..., None]
    cap, cap_b = np.asarray(capacity, dtype=np.float64), np.asarray(capacity_back, dtype=np.float64)
    pay = np.asarray(payload, dtype=np.float64)[..., None]
    d = drive["direction"]  # (P, 3)
    shape = np.broadcast_shapes(e.shape, cap.shape, cap_b.shape, pay.shape, d.shape[:1])
    e, cap, cap_b = (np.broadcast_to(a, shape) for a in (e, cap, cap_b))
    m, c, k = (drive["models"][:, i] for i in range(3))  # (3,) per base axis
    m = m + pay[..., None] * np.array([1.0, 0.0, 1.0])  # the payload below the F/T sensor on x, z
    k_h, d_h, dt = drive["k_h"], drive["d_h"], drive["dt"]
    stiff = k_h + d_h / dt  # d f.d / d s of the implicit slip update
    x = np.zeros(shape + (3,))
    v = np.zeros_like(x)
    s_f, s_b = np.zeros(shape), np.zeros(shape)
    s_at = np.full(shape, np.nan)
    peak, rebound = np.zeros(shape), np.zeros(shape)
    for i in range(drive["t"].size):
        xt, vt = e[..., None] * drive["x_t"][:, i], e[..., None] * drive["v_t"][:, i]
        on = drive["inside"][:, i]
        f = k_h * (xt - x - (s_f - s_b)[..., None] * d) + d_h * (vt - v)  # the handle sticking this step
        fd = np.sum(f * d, axis=-1)
        # sliding: the implicit slip that holds f . d = F* (or -F*_back), handle velocity v + s' d
        ds_f = np.where(on & (fd > cap), (fd - cap) / stiff, 0.0)
        ds_b = np.where(on & (fd < -cap_b), (-cap_b - fd) / stiff, 0.0)
        s_at = np.where(np.isnan(s_at) & (ds_b > 0.0), s_f, s_at)
        s_f, s_b = s_f + ds_f, s_b + ds_b
        f = f - (stiff * (ds_f - ds_b))[..., None] * d
        f = np.where(on[..., None], f, 0.0)
        fd = np.sum(f * d, axis=-1)
        peak, rebound = np.maximum(peak, fd), np.maximum(rebound, -fd)
        v = v + dt * (f - c * v - k * x) / m
        x = x + dt * v
        if history is not None:
            history.append((fd, s_f - s_b, np.sum(x * d, axis=-1)))
    return {"peak": peak, "rebound": rebound, "slip_forward": s_f, "slip_back": s_b,
            "slip_at_rebound": np.where(np.isnan(s_at), s_f, s_at), "slip": s_f - s_b}  # fmt: skip


def payload_boundary(cfg, masses, frictions, g: dict | None = None) -> np.ndarray:
    """``e*`` [m] (len(masses), len(frictions)) of :func:`~wamhand_warp.margin_study.capacity.boundary`
    with the payload below the F/T sensor (:func:`payload_mass`, per mass) in the wrist's apparent mass."""
    from wamhand_warp.margin_study import capacity as ms

    g = ms.nominal_grasp(cfg) if g is None else g
    drive = pulse_drive(cfg, g)
    cap = ms.handle_capacity(g, masses, frictions, drive["direction"])  # (M, F, P)
    per_m = handle_response(drive, 1.0, np.inf, payload=np.array([payload_mass(cfg, m) for m in masses]))["peak"]
    return np.min(cap / np.maximum(per_m, 1e-12)[:, None], axis=2)


def payload_mass(cfg, mass=None) -> float:
    """Mass below the wrist's F/T sensor [kg]: the hand (at its contact configuration) and the object
    (``mass`` or ``cfg.scene.object_mass``, plus its handle). The impedance acts on the F/T reading
    ``h_h - h_comp`` and ``h_comp`` has no inertial term (zero finger accelerations, the base's not
    compensated), so the wrist moves as ``(M + m_payload) x'' + D x' + K x = f``."""
    from wamhand_warp.model import robot
    from wamhand_warp.model.scene import contact_hand_q, initial_configuration
    from wamhand_warp.tasks.case_study import scenario as sc

    scene = sc.scene_for_scenario(cfg.scenario, cfg.scene)
    hand, _ = robot.hand_mass_properties(contact_hand_q(initial_configuration(scene)))
    obj = float(cfg.scene.object_mass if mass is None else mass) + float(getattr(cfg.scene, "handle_mass", 0.0))
    return float(hand) + obj


def _usage(g: dict, wrenches: np.ndarray, mu) -> np.ndarray:
    """The gauge ``u`` of (N, 6) grasp-frame wrenches at friction ``mu`` (scalar or (N,)), one launch."""
    import warp as wp

    from wamhand_warp.control.margin import DEFAULT_ITERATIONS
    from wamhand_warp.kernels import margin as km
    from wamhand_warp.margin_study import capacity as ms

    _, _, pts, nrm = ms._grasp_problem(g)
    n = wrenches.shape[0]
    mu = np.broadcast_to(np.asarray(mu, dtype=np.float64), (n,))
    cap, usage = wp.zeros((n, 6), dtype=wp.float32, device="cpu"), wp.zeros(n, dtype=wp.float32, device="cpu")
    tile = lambda x: wp.array(np.broadcast_to(x.astype(np.float32), (n, *x.shape)).copy(), dtype=wp.vec3, device="cpu")  # noqa: E731
    wp.launch(km.grasp_capacity_kernel, dim=n,
              inputs=[tile(pts), tile(nrm), wp.array(np.tile(g["force_n"], (n, 1)).astype(np.float32), device="cpu"),
                      wp.array(wrenches.astype(np.float32), device="cpu"), wp.array(mu.astype(np.float32), device="cpu"),
                      wp.array((mu * ms._mu_t_per_mu()).astype(np.float32), device="cpu"), DEFAULT_ITERATIONS],
              outputs=[cap, usage], device="cpu")  # fmt: skip
    return usage.numpy().astype(np.float64)


def slip_kinematics(g: dict, masses, frictions, directions: np.ndarray, capacity: np.ndarray,
                    step: float = 0.02) -> dict:  # fmt: skip
    """Per (mass, friction, pulse): the object's rotation vector per metre of handle slip ``rot``
    [rad/m] (M, F, P, 3, world frame), its origin's displacement per metre ``slide`` [m/m] and the
    grasp-axis torque per N of handle force ``torque`` [N m/N] (M, F, P) (module docstring, item 3).
    ``capacity``: ``F*`` (M, F, P) of :func:`~wamhand_warp.margin_study.capacity.handle_capacity`."""
    from wamhand_warp.margin_study import capacity as ms

    c, r, _, _ = ms._grasp_problem(g)
    masses, frictions = list(masses), list(frictions)
    nm, nf, npl = len(masses), len(frictions), len(directions)
    e = np.stack([-ms._wrench(r, c, g["handle"], dd / np.linalg.norm(dd)) for dd in directions])  # (P, 6)
    w0 = np.stack([-ms._wrench(r, c, g["centre_of_mass"], np.array([0.0, 0.0, -m * ms.GRAVITY])) for m in masses])
    w = w0[:, None, None, :] + capacity[..., None] * e[None, None]  # (M, F, P, 6) at breakaway
    h = step * np.linalg.norm(w, axis=-1, keepdims=True)
    eye = np.eye(6)
    probes = np.concatenate([w[..., None, :] + h[..., None] * eye, w[..., None, :] - h[..., None] * eye], axis=-2)
    mu = np.broadcast_to(np.asarray(frictions, float)[None, :, None, None], (nm, nf, npl, 12))
    u = _usage(g, probes.reshape(-1, 6), mu.reshape(-1)).reshape(nm, nf, npl, 12)
    grad = (u[..., :6] - u[..., 6:]) / (2.0 * h)
    xi = -grad  # the object's slip twist [omega; v] in the grasp frame (friction opposes it)
    omega, vel = xi[..., :3] @ r.T, xi[..., 3:] @ r.T
    at_handle = vel + np.cross(omega, g["handle"] - c)
    delta = np.sum(at_handle * np.asarray(directions, float)[None, None], axis=-1)
    delta = np.where(delta > 1e-9, delta, np.nan)  # a slip that does not move the handle along d relieves nothing
    rot = omega / delta[..., None]
    slide = (vel + np.cross(omega, g["centre_of_mass"] - c)) / delta[..., None]
    return {"rot": rot, "slide": slide, "torque": e[:, 0][None, None].repeat(nm, 0).repeat(nf, 1),
            "axis": r[:, 0], "delta": delta}  # fmt: skip


def _elastic(pad_compliance: float, force, m1, axis) -> np.ndarray:
    """The pads' elastic rotation vector [rad] under a handle force ``force`` [N] along a direction
    whose moment about the grasp axis is ``m1`` [m] (the object turns the way the pull turns it)."""
    return math.radians(pad_compliance) * (force * m1)[..., None] * axis


def predict_twist(cfg, masses, frictions, excursions, g: dict | None = None,
                  pad_compliance: float = PAD_COMPLIANCE_DEG_PER_NM, payload: bool = True,
                  two_sided: bool = True) -> dict:  # fmt: skip
    """Predicted slip and twist of every (mass, friction, excursion) variant (module docstring).
    ``payload``: the hand and object below the F/T sensor add to the wrist's apparent mass
    (:func:`payload_mass`; False: the bare impedance, as the capacity boundary's peak force).
    ``two_sided``: the grasp also slips back under the rebound (False: it only slips along the pull).

    Returns arrays (M, F, E): ``twist_deg`` (largest in-hand rotation, slip + elastic), ``slip_twist_deg``
    (slip only), ``slide_m`` (largest displacement of the object's origin), ``held`` (bool),
    ``overloaded`` (a pulse slipped); (M, F, E, P): ``slip_m`` (net, per pulse, at the handle),
    ``peak_n`` / ``rebound_n`` (largest pull along / against each pulse with the slip); and the
    capacities ``capacity`` / ``capacity_back`` (M, F, P)."""
    from wamhand_warp.margin_study import capacity as ms

    g = ms.nominal_grasp(cfg) if g is None else g
    drive = pulse_drive(cfg, g)
    dirs = drive["direction"]
    masses, frictions, ex = list(masses), list(frictions), np.asarray(list(excursions), dtype=np.float64)
    cap = ms.handle_capacity(g, masses, frictions, dirs)  # (M, F, P)
    cap_b = ms.handle_capacity(g, masses, frictions, -dirs) if two_sided else np.full_like(cap, np.inf)
    kin_f = slip_kinematics(g, masses, frictions, dirs, cap)
    kin_b = slip_kinematics(g, masses, frictions, -dirs, cap_b if two_sided else cap)
    pay = np.array([payload_mass(cfg, m) if payload else 0.0 for m in masses])[:, None, None]
    r = handle_response(drive, ex[None, None, :], cap[:, :, None, :], cap_b[:, :, None, :], pay)  # (M, F, E, P)
    order = np.argsort(drive["start"])
    rot_f, rot_b = (np.nan_to_num(k["rot"])[:, :, None] for k in (kin_f, kin_b))  # (M, F, 1, P, 3)
    mov_f, mov_b = (np.nan_to_num(k["slide"])[:, :, None] for k in (kin_f, kin_b))
    step = r["slip_forward"][..., None] * rot_f + r["slip_back"][..., None] * rot_b  # each pulse's rotation
    before = np.cumsum(step[..., order, :], axis=-2) - step[..., order, :]  # the rotation before each pulse
    m1 = -kin_f["torque"][:, :, None][..., order]  # moment of a unit pull along d about the grasp axis
    axis = kin_f["axis"]
    at_peak = (before + (r["slip_at_rebound"][..., None] * rot_f)[..., order, :]
               + _elastic(pad_compliance, np.minimum(r["peak"], cap[:, :, None])[..., order], m1, axis))
    at_rebound = (before + step[..., order, :]
                  - _elastic(pad_compliance, np.minimum(r["rebound"], cap_b[:, :, None])[..., order], m1, axis))
    after = before + step[..., order, :]
    cand = np.stack([at_peak, at_rebound, after], axis=-2)  # (M, F, E, P, 3 instants, 3)
    twist = np.degrees(np.max(np.linalg.norm(cand, axis=-1), axis=(-1, -2)))
    slip_twist = np.degrees(np.max(np.linalg.norm(np.stack([before + (r["slip_at_rebound"][..., None] * rot_f)[..., order, :],
                                                             after], -2), axis=-1), axis=(-1, -2)))  # fmt: skip
    mstep = r["slip_forward"][..., None] * mov_f + r["slip_back"][..., None] * mov_b
    moved = np.cumsum(mstep[..., order, :], axis=-2)
    moved_peak = moved - mstep[..., order, :] + (r["slip_at_rebound"][..., None] * mov_f)[..., order, :]
    slide = np.max(np.linalg.norm(np.stack([moved, moved_peak], -2), axis=-1), axis=(-1, -2))
    return {"twist_deg": twist, "slip_twist_deg": slip_twist, "slide_m": slide, "slip_m": r["slip"],
            "peak_n": r["peak"], "rebound_n": r["rebound"], "held": (twist < TWIST_DEG) & (slide < SLID_OUT_M),
            "overloaded": np.any((r["slip_forward"] > 0.0) | (r["slip_back"] > 0.0), axis=-1), "capacity": cap,
            "capacity_back": cap_b, "payload_kg": pay[:, 0, 0], "masses": masses, "frictions": frictions,
            "excursions": ex.tolist()}  # fmt: skip
