"""Closing phase: fingers close until their pad detects contact, then hold; the person's support."""

import math

import numpy as np
import pytest
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.tasks.case_study import scenario as sc
from wamhand_warp.control.controller import ArmHandController, ControllerCfg
from wamhand_warp.model.scene import SceneCfg, contact_hand_q, initial_configuration


def test_open_start_is_short_of_contact_by_the_gap():
    """SceneCfg(closing_gap=0.25): inner joints 0.25 rad short of the contact angles, outer = inner/3, refs = joints."""
    ini = initial_configuration(SceneCfg(closing_gap=0.25))
    inner = ini.hand_q[list(robot.FINGER_INNER_INDEX)]
    np.testing.assert_allclose(inner, ini.contact_inner - 0.25, atol=1e-12)
    np.testing.assert_allclose(ini.hand_q[list(robot.FINGER_OUTER_INDEX)], inner / 3, atol=1e-12)
    np.testing.assert_array_equal(ini.hand_q_ref, ini.hand_q)
    np.testing.assert_allclose(contact_hand_q(ini)[list(robot.FINGER_INNER_INDEX)], ini.contact_inner, atol=1e-12)
    with pytest.raises(ValueError, match="closing_gap"):
        SceneCfg(closing_gap=-0.1)


def test_fingers_close_at_the_rate_and_latch_on_contact():
    """Close at 0.2 rad/s: references ramp from the start; finger 2 touches at 0.5 s and holds; all latched -> done."""
    ini = initial_configuration(SceneCfg(closing_gap=0.25))
    ctl = ArmHandController(ControllerCfg(), 2, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=contact_hand_q(ini))
    ctl.start_closing(1.0, ini.hand_q, rate=0.2)
    force = np.zeros((2, 4), np.float32)
    sensors = type("S", (), {})()
    sensors.tactile_force = wp.array(force, device="cpu")
    start = ini.hand_q[list(robot.FINGER_INNER_INDEX)]
    ctl.closing_step(sensors, 0.5)  # before the start: hold
    np.testing.assert_allclose(ctl.hand_q_ref.numpy()[0, list(robot.FINGER_INNER_INDEX)], start, atol=1e-6)
    ctl.closing_step(sensors, 1.5)
    ref = ctl.hand_q_ref.numpy()
    np.testing.assert_allclose(ref[:, list(robot.FINGER_INNER_INDEX)], np.tile(start + 0.1, (2, 1)), atol=1e-6)
    np.testing.assert_allclose(ref[:, list(robot.FINGER_OUTER_INDEX)], ref[:, list(robot.FINGER_INNER_INDEX)] / 3, atol=1e-6)
    force[0, 1] = 0.5  # world 0, finger 2 detects contact
    sensors.tactile_force.assign(force)
    ctl.closing_step(sensors, 1.5)
    ctl.closing_step(sensors, 2.5)
    ref = ctl.hand_q_ref.numpy()
    assert ref[0, 4] == pytest.approx(start[1] + 0.1, abs=1e-6)  # held where it touched
    assert ref[0, 1] == pytest.approx(start[0] + 0.3, abs=1e-6) and ref[1, 4] == pytest.approx(start[1] + 0.3, abs=1e-6)
    assert not ctl.closing_done()
    force[:, :3] = 1.0
    sensors.tactile_force.assign(force)
    ctl.closing_step(sensors, 2.6)
    assert ctl.closing_done()
    with pytest.raises(ValueError, match="rate"):
        ctl.start_closing(0.0, ini.hand_q, rate=0.0)


def test_handover_wrench_is_weight_plus_spring_and_ramps_out():
    """At the start pose at rest the person carries m g; a 1 cm offset adds k x; the ramp ends at 0."""
    cfg = sc.ScenarioCfg(grasp=sc.GraspPhaseCfg(closing=True), handover=sc.HandoverCfg(release=(8.0, 10.0), stiffness=(300.0, 3.0)))
    start = np.array([[0.4, 0.0, 0.9, 0.0, 0.0, 0.0, 1.0]])
    zero = np.zeros((1, 6))
    np.testing.assert_allclose(sc.handover_wrench(cfg, 1.0, start, start, zero, [0.3]), [[0, 0, 0.3 * 9.81, 0, 0, 0]], atol=1e-12)
    moved = start.copy()
    moved[0, 0] += 0.01
    np.testing.assert_allclose(sc.handover_wrench(cfg, 1.0, moved, start, zero, [0.3])[0, :3], [-3.0, 0, 0.3 * 9.81], atol=1e-12)
    turned = start.copy()
    turned[0, 3:] = [0.0, 0.0, math.sin(0.05), math.cos(0.05)]  # 0.1 rad about z
    tq = sc.handover_wrench(cfg, 1.0, turned, start, zero, [0.3])[0, 3:]
    np.testing.assert_allclose(tq, [0, 0, -3.0 * 2 * math.sin(0.05)], atol=1e-12)
    assert sc.handover_weight(cfg, 9.0) == pytest.approx(0.5)
    np.testing.assert_allclose(sc.handover_wrench(cfg, 10.0, start, start, zero, [0.3]), 0.0)
    assert not sc.handover_wrench(sc.ScenarioCfg(grasp=sc.GraspPhaseCfg(closing=False)), 1.0, start, start, zero, [0.3]).any()
