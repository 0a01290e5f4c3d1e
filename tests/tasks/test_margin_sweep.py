"""The margin sweep's analytic boundary and the grasp-margin summary metrics."""

import math

import numpy as np
import pytest

from wamhand_warp.control import margin as cm
from wamhand_warp.model.contact_model import torsional_coefficient
from wamhand_warp.tasks.case_study import margin_sweep as ms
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


def test_agreement_counts():
    rows = [dict(friction=1.0, person_excursion=0.01, object_mass=0.3, held=True),
            dict(friction=1.0, person_excursion=0.05, object_mass=0.3, held=False),
            dict(friction=1.0, person_excursion=0.03, object_mass=0.3, held=True)]
    out = ms.agreement(rows, lambda m, mu: 0.02)
    assert out["agree"] == 2 and out["total"] == 3 and len(out["disagree"]) == 1


def test_margin_metrics_least_margin_time_and_axis():
    """The least finite margin after the hand-over, its time and worst axis; None without any sample."""
    cfg = ExperimentCfg()
    acc = MarginMetrics(cfg, 2)
    t = np.array([5.0, 12.0, 13.0, 14.0])
    m = np.array([[-3.0, np.nan], [0.5, np.nan], [0.2, np.nan], [0.4, np.nan]])
    axis = np.array([[1, -1], [0, -1], [2, -1], [0, -1]])
    acc({"time": t[:2], "grasp_margin": m[:2], "grasp_worst_axis": axis[:2]})
    acc({"time": t[2:], "grasp_margin": m[2:], "grasp_worst_axis": axis[2:]})
    w0, w1 = acc.world_metrics(0), acc.world_metrics(1)
    assert 5.0 < acc.t_from <= 12.0  # -3 at 5 s is during the person's hand-over: not the grasp's
    assert w0 == {"grasp_margin_min": 0.2, "grasp_margin_min_time_s": 13.0, "grasp_margin_worst_axis": cm.AXIS_NAMES[2]}
    assert w1["grasp_margin_min"] is None
    agg = aggregate_margin([{"world": 0, **w0}, {"world": 1, **w1}])
    assert agg["grasp_margin_min"] == 0.2 and agg["grasp_margin_min_world"] == 0
    assert not math.isnan(agg["grasp_margin_min_time_s"])


def test_boundary_figure_is_drawn(tmp_path):
    rows = [dict(friction=mu, person_excursion=e, object_mass=m, held=e < 0.02 * mu)
            for mu in (0.6, 1.0) for e in (0.01, 0.03) for m in (0.2, 0.4)]
    lim = np.array([[0.012, 0.02], [0.01, 0.018]])
    p = ms.plot_boundary(rows, [0.2, 0.4], [0.6, 1.0], lim, tmp_path / "b.png")
    assert p.is_file() and p.stat().st_size > 10_000
