"""TorqueSwitch breakaway: the Warp law against its NumPy twin, and a finger closing on a block."""

import math

import numpy as np
import pytest
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.devices import torqueswitch as ts


def test_warp_law_matches_numpy_reference(device):
    """Step 64 worlds x 3 fingers with random motors, torques and states: Warp equals NumPy."""
    rng = np.random.default_rng(3)
    n = 64
    motor = rng.uniform(0.0, 2.0, (n, 3)).astype(np.float32)
    torque = rng.uniform(0.0, 3.0, (n, 3)).astype(np.float32)
    engaged = rng.integers(0, 2, (n, 3)).astype(np.int32)
    mb = rng.uniform(0.0, 2.0, (n, 3)).astype(np.float32)
    sw = ts.TorqueSwitch(n, device=device)
    sw.engaged.assign(engaged)
    sw.break_motor.assign(mb)
    sw.step(wp.array(motor, device=device), wp.array(torque, device=device))
    ri, ro, re, rmb = ts.torqueswitch_reference(motor, torque, robot.TORQUESWITCH_BREAKAWAY_TORQUE, engaged, mb)
    np.testing.assert_array_equal(sw.engaged.numpy(), re)
    np.testing.assert_allclose(sw.break_motor.numpy(), rmb, atol=1e-6)
    np.testing.assert_allclose(sw.inner_ref.numpy(), ri, atol=1e-6)
    np.testing.assert_allclose(sw.outer_ref.numpy(), ro, atol=1e-5)


def test_law_by_hand():
    """Engaged: (m, m/3). At the breakaway torque: inner holds m_b, outer 4m/3 - m_b. Back below m_b: engaged."""
    tb = 1.5
    assert ts.torqueswitch_reference(0.9, 1.0, tb, 1, 0.0)[:3] == pytest.approx((0.9, 0.3, 1))
    qi, qo, e, mb = ts.torqueswitch_reference(0.9, 1.5, tb, 1, 0.0)
    assert (float(qi), float(qo), int(e), float(mb)) == pytest.approx((0.9, 0.3, 0, 0.9))
    qi, qo, e, _ = ts.torqueswitch_reference(1.2, 0.1, tb, 0, 0.9)
    assert (float(qi), float(qo), int(e)) == pytest.approx((0.9, 0.7, 0))
    qi, qo, e, _ = ts.torqueswitch_reference(0.8, 0.1, tb, 0, 0.9)
    assert (float(qi), float(qo), int(e)) == pytest.approx((0.8, 0.8 / 3, 1))
    with pytest.raises(ValueError, match="breakaway_torque"):
        ts.TorqueSwitch(1, -1.0)


@pytest.mark.parametrize("use_warp", [False, True])
def test_finger_breaks_away_and_wraps_against_a_block(use_warp):
    """Close the thumb on a block at 0.6 rad: coupled at 1/3, breakaway at 1.5 N m, then the outer link closes alone."""
    r = ts.run_finger_against_obstacle(duration=0.9, use_warp=use_warp)
    t, qi, qo = r["t"], r["q_inner"], r["q_outer"]
    before = t < 0.35  # the inner link reaches the block at ~0.4 s
    np.testing.assert_allclose(qo[before], qi[before] / 3, atol=0.005)
    assert r["break_torque"] == pytest.approx(robot.TORQUESWITCH_BREAKAWAY_TORQUE, rel=0.05)
    assert 0.40 < r["break_time"] < 0.50
    after = t > r["break_time"] + 0.05
    # the inner link stays at the block, the outer one wraps: >= 0.5 rad beyond the coupled value
    assert np.ptp(qi[after]) < 0.005
    assert abs(qi[after].mean() - ts.FIXTURE_BLOCK_ANGLE) < 0.03
    assert qo[-1] - qi[-1] / 3 > 0.5
    # outer follows 4/3 of the motor after the breakaway (servo lag < 0.02 rad)
    mb = r["motor"][t >= r["break_time"]][0]
    np.testing.assert_allclose(qo[after], 4 / 3 * r["motor"][after] - mb, atol=0.02)
    assert math.isfinite(r["break_time"])


def test_servo_variant_of_the_mjcf_has_no_coupling_equality():
    """robot_mjcf('servo') drops the three f*_coupling equalities (the servo law couples instead); both keep
    the spread coupling (one spread motor)."""
    import mujoco

    from wamhand_warp.model import mjcf

    assert mujoco.MjModel.from_xml_string(mjcf.robot_mjcf()).neq == 4
    servo = mujoco.MjModel.from_xml_string(mjcf.robot_mjcf("servo"))
    assert servo.neq == 1 and mujoco.mj_id2name(servo, mujoco.mjtObj.mjOBJ_EQUALITY, 0) == "spread_coupling"
    with pytest.raises(ValueError, match="torqueswitch"):
        mjcf.robot_mjcf("clutch")
