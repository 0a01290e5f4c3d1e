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
    """A slow torque ramp on the held object starts it sliding (the onset: finger 1 slides first) below
    GraspMargin's breakaway (weight included), by at most 16 % and never above it by more than 2 %:
    measured -13.8 / -7.9 / -7.0 % with the margin's opposed-faces normals (its load free of the sensed
    normals' tilt; the best split of friction among the pads that the bound assumes is reached later:
    the breakaway task's 1 deg turn is within 5 % of it, tests/tasks/test_breakaway.py)."""
    assert np.all(np.isfinite(base["measured"]))
    ratio = base["measured"] / base["predicted"]
    assert np.all((ratio > 0.84) & (ratio < 1.02)), ratio
    # the three axes are different problems: the grasp axis (torsion + finger couple) is the weakest
    assert base["predicted"][0] < 0.5 * base["predicted"][1]


@pytest.mark.parametrize("sim", [SimCfg(impratio=1000.0), SimCfg(impratio=100.0), SimCfg(dt=0.0005)],
                         ids=["impratio1000", "impratio100", "dt0.5ms"])
def test_breakaway_does_not_depend_on_impratio_or_dt(base, sim):
    """The onset of sliding under impratio 100 / 1000 and dt 0.5 ms is within 5 % of impratio 10, dt 1 ms
    (measured 1.5 %, the normal axis at impratio 100; the grasp axis <= 0.8 %), and below the analytic
    breakaway by at most 16 % (measured up to 14.9 %, the grasp axis: see the test above)."""
    r = cg.breakaway_fixture(sim=sim)
    np.testing.assert_allclose(r["measured"], base["measured"], rtol=0.05)
    ratio = r["measured"] / r["predicted"]
    assert np.all((ratio > 0.84) & (ratio < 1.02)), ratio


def test_no_creep_below_the_bound():
    """Held at 50 % of the breakaway torque the object does not creep (< 0.01 deg/s over the last second)."""
    r = cg.breakaway_fixture(hold_fraction=0.5, ramp_s=2.5)
    assert np.all(np.abs(r["creep_deg_s"]) < 0.01), r["creep_deg_s"]


@pytest.fixture(scope="module")
def creep():
    """The default case study, pushes off: converged no-slip (the default) and the earlier 5 iterations."""
    return cg.table_phase_creep(), cg.table_phase_creep(sim=SimCfg(ls_iterations=20, noslip_iterations=5,
                                                                   noslip_tolerance=1e-6))


def test_converged_noslip_removes_the_creep_at_constant_load(creep):
    """Pushes off: while the object is pressed on the table at constant load, the no-slip post-solver run to
    convergence (up to 50 iterations, tolerance 1e-6) adds < 0.1 deg of in-hand rotation, a third or less
    of what the earlier 5 iterations add (measured 0.009 vs 0.089 deg at K_p 30 N/m, 0.061 vs 0.373 at
    40), and less rotation over the whole phase (0.90 vs 1.05 deg). The rest follows the load (finger 2
    slides while the press builds up: RESULTS.md, "the table phase")."""
    new, old = creep
    assert new["contact_time_s"] is not None and old["contact_time_s"] is not None
    assert new["constant_load_creep_deg"] < 0.1
    assert new["constant_load_creep_deg"] < 0.3 * old["constant_load_creep_deg"]
    assert new["creep_max_deg"] < old["creep_max_deg"]


def test_table_phase_creeps_less_than_one_degree(creep):
    """The table phase's target: under 1 deg of in-hand rotation during the table phase (pushes off), with the
    calibrated wrist K_p = 30 N/m (measured 0.90 deg; 1.38 at 40 N/m, where the drag and press pitch the
    palm through the wrist servo and finger 2 slides)."""
    assert creep[0]["creep_max_deg"] < 1.0
