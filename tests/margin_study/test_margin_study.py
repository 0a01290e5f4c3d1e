"""The margin sweep's analytic boundary and the grasp-margin summary metrics."""

import math

import numpy as np
import pytest

from wamhand_warp.control import margin as cm
from wamhand_warp.model.contact_model import torsional_coefficient
from wamhand_warp.margin_study import analysis as ma
from wamhand_warp.margin_study import capacity as ms
from wamhand_warp.margin_study import twist as mt
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.margin_metrics import MarginMetrics, aggregate_margin


@pytest.fixture(scope="module")
def grasp():
    return ms.nominal_grasp(ExperimentCfg())


def test_handle_capacity_matches_the_reference_breakaway(grasp):
    """F* of a vertical handle force (batched kernel, level crossing of u at mu = 1) equals the NumPy
    reference's breakaway along that handle wrench from the weight preload, at two frictions."""
    c, r, pts, nrm = ms._grasp_problem(grasp)
    for mu in (0.6, 1.2):
        a = cm.friction_matrix(pts, nrm, grasp["force_n"], mu, torsional_coefficient(mu))
        w0 = -ms._wrench(r, c, grasp["centre_of_mass"], np.array([0.0, 0.0, -0.3 * ms.GRAVITY]))
        for d in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]):
            e = -ms._wrench(r, c, grasp["handle"], np.asarray(d))
            ref = cm.breakaway_reference(a, w0, e)
            got = ms.handle_capacity(grasp, [0.3], [mu], np.array([d]))[0, 0, 0]
            assert got == pytest.approx(ref, rel=5e-3)


def test_vertical_handle_capacity_is_affine_in_friction(grasp):
    """Capacity scales with mu; the weight's share makes F*(mu) affine: F* = a mu - b with b >= 0
    pushing down (the weight adds) and the slopes a few N per unit mu at the 0.085 m handle."""
    mus = np.array([0.6, 0.8, 1.0, 1.5])
    cap = ms.handle_capacity(grasp, [0.3], mus, np.array([[0, 0, 1.0], [0, 0, -1.0]]))[0]
    for k in range(2):
        slope, icpt = np.polyfit(mus, cap[:, k], 1)
        assert np.max(np.abs(slope * mus + icpt - cap[:, k])) < 0.05 * cap[:, k].max()
        assert 2.0 < slope < 4.0
    assert cap[:, 1].max() < cap[:, 0].max()  # pushing down is weaker than pulling up


def test_heavier_object_lowers_the_predicted_limit():
    cfg = ExperimentCfg()
    e = ms.boundary(cfg, [0.2, 0.6], [0.8, 1.2])
    assert np.all(e[0] > e[1]) and np.all(e[:, 1] > e[:, 0]) and np.all(e > 0)


def test_payload_below_the_sensor_lowers_the_capacity_boundary():
    """The heavier apparent wrist (hand + object on the F/T sensor) pulls harder at the same excursion:
    e* drops, more for the heavier object, by 5-20 % here (measured 10-13 %)."""
    cfg = ExperimentCfg()
    bare = ms.boundary(cfg, [0.2, 0.6], [0.8, 1.2])
    pay = mt.payload_boundary(cfg, [0.2, 0.6], [0.8, 1.2])
    ratio = pay / bare
    assert np.all((ratio > 0.8) & (ratio < 0.95)) and np.all(ratio[1] < ratio[0])


def test_agreement_counts():
    rows = [dict(friction=1.0, person_excursion=0.01, object_mass=0.3, held=True),
            dict(friction=1.0, person_excursion=0.05, object_mass=0.3, held=False),
            dict(friction=1.0, person_excursion=0.03, object_mass=0.3, held=True)]
    out = ma.agreement(rows, lambda m, mu: 0.02)
    assert out["agree"] == 2 and out["total"] == 3 and len(out["disagree"]) == 1


def test_margin_metrics_least_margin_time_and_axis():
    """The least finite margin after the hand-over, its time and worst axis; None without any sample."""
    cfg = ExperimentCfg()
    acc = MarginMetrics(cfg, 2)
    t = np.array([5.0, 12.0, 13.0, 14.0])
    m = np.array([[-3.0, np.nan], [0.5, np.nan], [0.2, np.nan], [0.4, np.nan]])
    axis = np.array([[1, -1], [0, -1], [2, -1], [0, -1]])
    tm = np.array([[-1.0, 0.3], [0.6, 0.1], [0.25, np.nan], [0.7, 0.2]])
    pu = np.full((4, 2, 3), np.nan)
    pu[:, 0] = [[1.0, 1.0, 1.0], [0.2, 0.5, 0.1], [0.3, 0.2, 0.995], [0.1, 0.1, 0.1]]
    for sl in (slice(0, 2), slice(2, 4)):
        acc({"time": t[sl], "grasp_margin": m[sl], "grasp_worst_axis": axis[sl], "true_grasp_margin": tm[sl],
             "true_pad_friction_usage": pu[sl]})
    w0, w1 = acc.world_metrics(0), acc.world_metrics(1)
    assert 5.0 < acc.t_from <= 12.0  # -3 at 5 s is during the person's hand-over: not the grasp's
    assert w0 == {"grasp_margin_min": 0.2, "grasp_margin_min_time_s": 13.0, "grasp_margin_worst_axis": cm.AXIS_NAMES[2],
                  "grasp_margin_deficit_s": 0.0, "true_grasp_margin_min": 0.25, "pad_friction_usage_max": 0.995,
                  "pad_friction_usage_worst_pad": "thumb", "pad_saturated_s": 1.0}  # 13 -> 14 s at the cone
    assert w1["grasp_margin_min"] is None and w1["true_grasp_margin_min"] == 0.1
    assert w1["pad_friction_usage_max"] is None and w1["pad_friction_usage_worst_pad"] is None
    agg = aggregate_margin([{"world": 0, **w0}, {"world": 1, **w1}])
    assert agg["grasp_margin_min"] == 0.2 and agg["grasp_margin_min_world"] == 0
    assert agg["true_grasp_margin_min"] == 0.1 and agg["pad_friction_usage_max"] == 0.995
    # the deficit: the integral of the overload over the window (each sample weighs the step before it)
    acc = MarginMetrics(cfg, 1)
    acc({"time": np.array([12.0, 13.0, 14.0]), "grasp_margin": np.array([[0.1], [-0.2], [-0.4]]),
         "grasp_worst_axis": np.zeros((3, 1), int)})
    acc({"time": np.array([14.5]), "grasp_margin": np.array([[-1.0]]), "grasp_worst_axis": np.zeros((1, 1), int)})
    assert acc.world_metrics(0)["grasp_margin_deficit_s"] == pytest.approx(0.2 + 0.4 + 0.5)
    assert not math.isnan(agg["grasp_margin_min_time_s"])


def test_boundary_figure_is_drawn(tmp_path):
    rows = [dict(friction=mu, person_excursion=e, object_mass=m, held=e < 0.02 * mu)
            for mu in (0.6, 1.0) for e in (0.01, 0.03) for m in (0.2, 0.4)]
    lim = np.array([[0.012, 0.02], [0.01, 0.018]])
    p = ma.plot_boundary(rows, [0.2, 0.4], [0.6, 1.0], lim, tmp_path / "b.png")
    assert p.is_file() and p.stat().st_size > 10_000


# ------------------------------------------------------------------ the slip / twist model (margin_study.twist)


def _slow_drive(k_w: float, duration: float = 60.0, dt: float = 5e-3, k_h: float = 300.0, d_h: float = 15.0):
    """One slow raised-cosine pulse of the hand target along base x (1 m per unit excursion) against a
    wrist of stiffness ``k_w`` [N/m] on every axis (mass 4 kg, damping 25 N s/m)."""
    t = np.arange(0.0, duration + 1e-9, dt)
    b = ms._bump(t / duration, "raised_cosine")
    x_t = np.zeros((1, t.size, 3))
    x_t[0, :, 0] = b
    return {"t": t, "dt": dt, "x_t": x_t, "v_t": np.gradient(x_t, dt, axis=1), "inside": np.ones((1, t.size), bool),
            "direction": np.array([[1.0, 0.0, 0.0]]), "start": np.zeros(1),
            "models": np.array([[4.0, 25.0, k_w]] * 3), "k_h": k_h, "d_h": d_h}  # fmt: skip


def test_slip_is_zero_below_capacity_and_the_rigid_grasp_is_peak_handle_force():
    """With F* above the pull the grasp never slips and the pull is peak_handle_force's; with an infinite
    capacity handle_response reproduces it exactly."""
    cfg = ExperimentCfg()
    g = ms.nominal_grasp(cfg)
    per_m, _ = ms.peak_handle_force(cfg, g)
    drive = mt.pulse_drive(cfg, g)
    rigid = mt.handle_response(drive, 0.02, np.inf)
    np.testing.assert_allclose(rigid["peak"], 0.02 * per_m, rtol=1e-12)
    assert np.all(rigid["slip_forward"] == 0.0) and np.all(rigid["slip_back"] == 0.0)
    assert np.all(rigid["rebound"] > 0.0)  # the wrist springs back against the person at the end of a pulse
    both = mt.handle_response(drive, 0.02, 0.02 * per_m * 1.001, rigid["rebound"] * 1.001)
    np.testing.assert_allclose(both["peak"], rigid["peak"], rtol=1e-12)
    np.testing.assert_allclose(both["rebound"], rigid["rebound"], rtol=1e-12)
    assert np.all(both["slip_forward"] == 0.0) and np.all(both["slip_back"] == 0.0)
    # at a capacity below the pull, the pull is held at the capacity and every pulse slips
    cap = 0.5 * 0.02 * per_m
    over = mt.handle_response(drive, 0.02, cap)
    np.testing.assert_allclose(over["peak"], cap, rtol=1e-9)
    assert np.all(over["slip_forward"] > 1e-4) and np.all(over["slip_back"] == 0.0)
    # a two-sided grasp also slips back under the rebound once it exceeds the capacity against d
    back = mt.handle_response(drive, 0.02, cap, 0.5 * over["rebound"])
    np.testing.assert_allclose(back["rebound"], 0.5 * over["rebound"], rtol=1e-9)
    assert np.all(back["slip_back"] > 0.0) and np.all(back["slip_at_rebound"] <= back["slip_forward"])
    np.testing.assert_allclose(back["slip"], back["slip_forward"] - back["slip_back"])


def test_payload_below_the_sensor_slows_the_wrist():
    """The hand and object below the F/T sensor add to the wrist's apparent mass: a rigid grasp then
    sees a larger pull on the compliant axes (x, z), the same on y (the rotation's inertia), and the
    payload is the hand's 1.2 kg (BH8-280, facts file) plus the object."""
    cfg = ExperimentCfg()
    g = ms.nominal_grasp(cfg)
    drive = mt.pulse_drive(cfg, g)
    bare = mt.handle_response(drive, 0.02, np.inf)["peak"]
    pay = mt.payload_mass(cfg, 0.4)
    assert pay == pytest.approx(1.202 + 0.4, abs=0.01)
    heavy = mt.handle_response(drive, 0.02, np.inf, payload=pay)["peak"]
    axis = np.argmax(np.abs(drive["direction"]), axis=1)
    assert np.all(heavy[axis != 1] > bare[axis != 1] * 1.02)
    np.testing.assert_allclose(heavy[axis == 1], bare[axis == 1], rtol=0.02)


def test_quasi_static_slip_is_the_excess_over_the_series_stiffness():
    """A slow pulse: slip = (F_peak - F*) / k_s with k_s = K_h K_w / (K_h + K_w) (the person's spring in
    series with the wrist), zero below F*, linear in the excess (slope 1 / k_s in the peak force)."""
    k_h, k_w = 300.0, 40.0
    k_s = mt.series_stiffness(k_h, k_w)
    assert k_s == pytest.approx(300.0 * 40.0 / 340.0)
    drive = _slow_drive(k_w, k_h=k_h)
    e = np.array([0.01, 0.02, 0.04, 0.06])
    cap = 0.8  # N
    peak_rigid = mt.handle_response(drive, e, np.inf)["peak"]
    np.testing.assert_allclose(peak_rigid[:, 0], k_s * e, rtol=2e-3)  # quasi-static series spring
    slip = mt.handle_response(drive, e, cap)["slip"]
    expect = np.maximum(k_s * e - cap, 0.0) / k_s
    np.testing.assert_allclose(slip[:, 0], expect, rtol=5e-3, atol=2e-5)
    assert slip[0, 0] == 0.0 and slip[1, 0] == 0.0 and slip[2, 0] > 0.0  # k_s e = 0.35, 0.71 < 0.8 N < 1.41 N
    # stiffer wrist -> stiffer chain -> less slip for the same excess force
    d2 = _slow_drive(400.0, k_h=k_h)
    k2 = mt.series_stiffness(k_h, 400.0)
    slip_b = mt.handle_response(d2, e, cap)["slip"]
    np.testing.assert_allclose(slip_b[:, 0], np.maximum(k2 * e - cap, 0.0) / k2, rtol=5e-3, atol=2e-5)


def test_slip_is_positively_homogeneous_in_excursion_and_capacity():
    """The chain is linear and the friction element rigid-plastic: scaling the excursion and the
    capacity by lambda scales the slip and the pull by lambda (the real pulses and wrist)."""
    cfg = ExperimentCfg()
    g = ms.nominal_grasp(cfg)
    drive = mt.pulse_drive(cfg, g)
    cap = np.array([3.0, 2.0, 1.5, 4.0, 1.2, 2.5])
    r1 = mt.handle_response(drive, 0.03, cap, 0.8 * cap, payload=1.6)
    r2 = mt.handle_response(drive, 0.06, 2.0 * cap, 1.6 * cap, payload=1.6)
    for key in ("slip_forward", "slip_back", "slip_at_rebound", "peak", "rebound"):
        np.testing.assert_allclose(r2[key], 2.0 * r1[key], rtol=1e-9, atol=1e-12)
    assert np.any(r1["slip_back"] > 0.0) and np.any(r1["slip_forward"] > 0.0)


def test_slip_kinematics_turn_about_the_grasp_axis_for_vertical_pulls(grasp):
    """A vertical pull at the 0.085 m handle breaks the grasp about its axis: the slip's rotation is
    within 25 deg of the grasp axis, ~1 / r per metre of handle slip (r the handle's distance from the
    axis), the handle moves along the pull (delta > 0), and the kernel's gradient matches the NumPy
    reference gauge's central differences."""
    dirs = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    cap = ms.handle_capacity(grasp, [0.4], [1.0], dirs)
    kin = mt.slip_kinematics(grasp, [0.4], [1.0], dirs, cap)
    c, r, pts, nrm = ms._grasp_problem(grasp)
    a1 = r[:, 0]
    arm = grasp["handle"] - c
    r_perp = np.linalg.norm(np.cross(a1, arm)[2])  # vertical motion of the handle per rad about a1
    for k in range(2):
        rot = kin["rot"][0, 0, k]
        cosang = abs(rot @ a1) / np.linalg.norm(rot)
        assert cosang > math.cos(math.radians(25.0))
        assert 0.6 / r_perp < np.linalg.norm(rot) < 1.4 / r_perp
        assert kin["delta"][0, 0, k] > 0
    # a pull up and a push down slip in opposite senses about the axis (their slips cancel when summed),
    # and the pads' elastic deflection under each pull turns the object the way it then slips
    assert (kin["rot"][0, 0, 0] @ a1) * (kin["rot"][0, 0, 1] @ a1) < 0
    m1 = -kin["torque"][0, 0]
    for k in range(2):
        el = mt._elastic(5.5, 2.0, m1[k], kin["axis"])
        assert el @ kin["rot"][0, 0, k] > 0
        assert np.linalg.norm(el) == pytest.approx(math.radians(5.5) * 2.0 * abs(m1[k]))
    # kernel gradient vs the float64 reference at the breakaway of the pull-up
    a = cm.friction_matrix(pts, nrm, grasp["force_n"], 1.0, torsional_coefficient(1.0))
    w0 = -ms._wrench(r, c, grasp["centre_of_mass"], np.array([0.0, 0.0, -0.4 * ms.GRAVITY]))
    w = w0 + cap[0, 0, 0] * -ms._wrench(r, c, grasp["handle"], dirs[0])
    h = 0.02 * np.linalg.norm(w)
    grad = np.array([(cm.gauge_reference(a, w + h * np.eye(6)[i]) - cm.gauge_reference(a, w - h * np.eye(6)[i])) / (2 * h)
                     for i in (0, 1, 2)])  # fmt: skip
    omega = r @ -grad
    got = kin["rot"][0, 0, 0] * kin["delta"][0, 0, 0]  # omega
    np.testing.assert_allclose(got, omega, atol=0.03 * np.linalg.norm(omega))


def test_predicted_twist_elastic_only_below_capacity_and_growing_with_the_excursion():
    """Below the capacity the predicted twist is the pads' elastic twist alone (0 with no compliance):
    held. It grows with the excursion and falls with friction."""
    cfg = ExperimentCfg()
    out = mt.predict_twist(cfg, [0.2], [1.5], [0.005, 0.02, 0.04, 0.06])
    assert not out["overloaded"][0, 0, 0] and out["slip_twist_deg"][0, 0, 0] == 0.0
    tau = np.max(np.abs(np.r_[out["peak_n"][0, 0, 0], out["rebound_n"][0, 0, 0]] * 0.086))  # grasp-axis torque bound
    assert 0.0 < out["twist_deg"][0, 0, 0] <= mt.PAD_COMPLIANCE_DEG_PER_NM * tau * 1.05
    assert out["held"][0, 0, 0]
    assert np.all(np.diff(out["twist_deg"][0, 0]) > 0)
    no_el = mt.predict_twist(cfg, [0.2], [1.5], [0.005], pad_compliance=0.0)
    assert no_el["twist_deg"][0, 0, 0] == 0.0
    lo_mu = mt.predict_twist(cfg, [0.2], [0.6, 1.5], [0.04])
    assert lo_mu["twist_deg"][0, 0, 0] > lo_mu["twist_deg"][0, 1, 0]


def test_held_limit_interpolates_the_twist_crossing():
    tw = {"excursions": [0.01, 0.02, 0.03], "twist_deg": np.array([[[1.0, 3.0, 7.0]]]),
          "held": np.array([[[True, True, False]]])}  # fmt: skip
    assert ma.held_limit(tw)[0, 0] == pytest.approx(0.025)


@pytest.mark.slow
def test_predicted_twist_matches_a_short_simulation():
    """Cross-check on the simulator (32 s: the pushes, before the table): one variant that the sweep
    holds after brief overloads (m 0.4, mu 1.0, 2 cm) and one that twists (m 0.4, mu 1.5, 4 cm, a push
    down slips the grasp). The predicted push-phase twist is within 40 % of the simulated one and on
    the same side of the 5 deg threshold (measured: 2.4 vs 2.0 and 7.2 vs 6.9 deg on the 40 s sweep)."""
    import dataclasses

    from wamhand_warp.tasks.case_study.outcomes import TWIST_DEG
    from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks

    base = ExperimentCfg()
    base = dataclasses.replace(base, duration=32.0)
    params = [{"friction": 1.0, "person_excursion": 0.02, "object_mass": 0.4},
              {"friction": 1.5, "person_excursion": 0.04, "object_mass": 0.4}]  # fmt: skip
    rows = CaseStudyChunks(base, len(params))([{"id": i, "seed": i, "params": p} for i, p in enumerate(params)])
    for p, row in zip(params, rows):
        pred = mt.predict_twist(base, [p["object_mass"]], [p["friction"]], [p["person_excursion"]])["twist_deg"][0, 0, 0]
        sim = row["object_twist_deg_max"]
        assert pred == pytest.approx(sim, rel=0.4), (p, pred, sim)
        assert (pred < TWIST_DEG) == (sim < TWIST_DEG)
