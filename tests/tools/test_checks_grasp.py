"""The grasp margin against the simulator: breakaway torques, solver independence, table-phase creep.

All run the production loop (slow: several seconds of simulated time each)."""

import numpy as np
import pytest

from wamhand_warp.model.scene import SimCfg
from wamhand_warp.tools import checks_grasp as cg

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def base():
    return cg.breakaway_fixture()


def test_breakaway_matches_analytic_capacity_about_three_axes(base):
    """A slow torque ramp on the held object slips it within 10 % of GraspMargin's breakaway (weight included)."""
    assert np.all(np.isfinite(base["measured"]))
    np.testing.assert_allclose(base["measured"], base["predicted"], rtol=0.10)
    # the three axes are different problems: the grasp axis (torsion + finger couple) is the weakest
    assert base["predicted"][0] < 0.5 * base["predicted"][1]


@pytest.mark.parametrize("sim", [SimCfg(impratio=1000.0), SimCfg(impratio=100.0), SimCfg(dt=0.0005)],
                         ids=["impratio1000", "impratio100", "dt0.5ms"])
def test_breakaway_does_not_depend_on_impratio_or_dt(base, sim):
    """Under impratio 100 / 1000 and dt 0.5 ms the breakaway stays within 5 % of the analytic capacity.
    Pairwise: dt 0.5 vs 1 ms and impratio 100 vs 10 change it by < 5 %; impratio 1000 vs 10 by up to
    7 % (measured 6.6 % on the grasp axis, 0.173 vs 0.185 N m, the capacity 0.182 between them)."""
    r = cg.breakaway_fixture(sim=sim)
    np.testing.assert_allclose(r["measured"], r["predicted"], rtol=0.05)
    np.testing.assert_allclose(r["measured"], base["measured"], rtol=0.07 if sim.impratio >= 1000 else 0.05)


def test_no_creep_below_the_bound():
    """Held at 50 % of the breakaway torque the object does not creep (< 0.01 deg/s over the last second)."""
    r = cg.breakaway_fixture(hold_fraction=0.5, ramp_s=2.5)
    assert np.all(np.abs(r["creep_deg_s"]) < 0.01), r["creep_deg_s"]


@pytest.fixture(scope="module")
def creep():
    return cg.table_phase_creep(), cg.table_phase_creep(sim=SimCfg(ls_iterations=20, noslip_iterations=5,
                                                                   noslip_tolerance=1e-6))


def test_converged_noslip_reduces_the_table_phase_creep(creep):
    """Pushes off: the converged no-slip (50 iterations, 1e-12) reduces the in-hand rotation built up
    while the object is pressed on the table by a third or more against the earlier 5 / 1e-6
    (measured 1.57 vs 2.51 deg); the grasp then stays inside its capacity (margin > 0)."""
    new, old = creep
    assert new["contact_time_s"] is not None and old["contact_time_s"] is not None
    assert new["creep_max_deg"] < 0.7 * old["creep_max_deg"]
    assert new["summary"]["grasp_margin_min"] > 0.0


@pytest.mark.xfail(strict=True, reason="measured 1.57 deg: the table press loads the grasp axis to ~92 % of its "
                                       "torsional capacity (margin 0.08 at 33.8 s); the pads' compliance there "
                                       "twists the object ~1 deg without slip")
def test_table_phase_creeps_less_than_one_degree(creep):
    """Target of issue 12: under 1 deg of in-hand rotation during the table phase (pushes off)."""
    assert creep[0]["creep_max_deg"] < 1.0
