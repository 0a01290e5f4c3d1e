"""Controller blocks as switches: hand-dynamics compensation off, force regulation off (fixed finger
torques), each one config key."""

import numpy as np
import pytest

from wamhand_warp import config
from wamhand_warp.control.controller import ArmHandController, ControllerCfg, DesiredWrist
from wamhand_warp.model import robot
from wamhand_warp.model.scene import SceneCfg, initial_configuration
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

from tests.control.test_controller import _synthetic_sensors


def _wrist_inputs(mode: str, steps: int = 40):
    ini = initial_configuration(SceneCfg())
    sensors = _synthetic_sensors(1, ini)
    ctl = ArmHandController(ControllerCfg(h_comp_mode=mode), 1, device="cpu", initial_arm_q=ini.arm_q,
                            initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)  # fmt: skip
    desired = DesiredWrist.hold(1, ini.palm_pose, "cpu")
    for k in range(steps):
        ctl.step(sensors, (k + 1) * 1e-3, desired)
    return ctl


def test_compensation_off_feeds_the_measured_wrench_to_the_wrist_filter():
    """Run the controller on constant readings with h_comp_mode off and static: off subtracts nothing
    (h_comp stays exactly zero), static subtracts the hand model's term (non-zero: the pads press), and
    the two wrist references differ; the hand model itself computes the same term either way."""
    off, static = _wrist_inputs("off"), _wrist_inputs("static")
    assert not off.h_comp.numpy().any()
    assert np.abs(static.h_comp.numpy()).max() > 1e-3
    np.testing.assert_array_equal(off.hand_model.h_comp.numpy(), static.hand_model.h_comp.numpy())
    np.testing.assert_array_equal(off.h_h.numpy(), static.h_h.numpy())
    assert np.abs(off.arm_q_ref.numpy() - static.arm_q_ref.numpy()).max() > 1e-9


def test_fixed_finger_torque_mode_of_the_servos():
    """Put the pucks in torque mode: each inner joint gets the stated torque minus the puck's velocity
    damping, the outer joint is servoed to a third of the measured inner angle, the spread unchanged."""
    import warp as wp

    from wamhand_warp.devices.servos import JointServos

    ini = initial_configuration(SceneCfg())
    w = 2
    rng = np.random.default_rng(3)
    hand_q = np.tile(ini.hand_q, (w, 1)) + rng.uniform(-0.05, 0.05, (w, 8))
    hand_qd = rng.uniform(-0.2, 0.2, (w, 8))
    sig = type("S", (), {})()
    f = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float32), device="cpu")  # noqa: E731
    sig.arm_q, sig.arm_qd = f(np.tile(ini.arm_q, (w, 1))), f(np.zeros((w, 7)))
    sig.hand_q, sig.hand_qd = f(hand_q), f(hand_qd)
    servos = JointServos(w, ini.hand_q, ini.arm_q, ini.hand_q_ref, torqueswitch="servo", device="cpu")
    servos.bind(sig)
    servos.step()
    before = servos.tau.numpy().copy()
    torque = np.array([[0.41, 0.41, 0.82], [0.2, 0.3, 0.5]])
    servos.set_fixed_torque(torque)
    servos.step()
    tau = servos.tau.numpy()
    for fi, k in enumerate((1, 4, 6)):
        q, qd = hand_q.astype(np.float32), hand_qd.astype(np.float32)
        np.testing.assert_allclose(tau[:, 7 + k], torque[:, fi] - robot.HAND_SERVO_KD * qd[:, k], rtol=1e-5, atol=1e-6)
        outer = robot.OUTER_SERVO_KP * (q[:, k] / 3.0 - q[:, k + 1]) - robot.OUTER_SERVO_KD * qd[:, k + 1]
        np.testing.assert_allclose(tau[:, 8 + k], np.clip(outer, -robot.HAND_TORQUE_LIMIT, robot.HAND_TORQUE_LIMIT), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(tau[:, 7 + 0], before[:, 7 + 0])  # spread
    np.testing.assert_array_equal(tau[:, 7 + 3], before[:, 7 + 3])
    np.testing.assert_array_equal(tau[:, :7], before[:, :7])  # arm
    servos.reset()
    servos.step()
    np.testing.assert_array_equal(servos.tau.numpy()[:, 7:], before[:, 7:])  # position mode again
    with pytest.raises(ValueError, match="fixed finger torque"):
        servos.set_fixed_torque([5.0, 0.4, 0.4])


@pytest.mark.parametrize(
    "override, check",
    [
        ("controller.h_comp_mode=off", lambda c: c.controller.h_comp_mode == "off"),
        ("controller.force_regulation=false", lambda c: c.controller.force_regulation is False),
        ("controller.fixed_finger_torque=[0.3,0.3,0.6]", lambda c: c.controller.fixed_finger_torque == (0.3, 0.3, 0.6)),
        ("controller.planner.integral_gain=[0.0,0.0,0.0]", lambda c: c.controller.planner.integral_gain == (0.0,) * 3),
        ("controller.planner.force_gain=[0.0,0.0,0.0]", lambda c: c.controller.planner.force_gain == (0.0,) * 3),
        ("controller.contact_normals=nominal", lambda c: c.controller.contact_normals == "nominal"),
    ],
)
def test_each_switch_is_one_set(override, check):
    """Set each controller switch with one --set-style override."""
    assert check(config.apply_overrides(ExperimentCfg(), [override]))


@pytest.mark.parametrize(
    "override, match",
    [
        ("controller.h_comp_mode=none", r"h_comp_mode: expected one of 'off', 'static', 'full', got 'none'"),
        ("controller.fixed_finger_torque=[0.3,0.3,5.0]", r"fixed_finger_torque\[2\]: expected a finite number >= 0 and <= 4.6 N m"),
        ("controller.force_regulation=0", r"force_regulation'?: expected bool"),
        ("controller.planner.force_gain=[-1e-4,0,0]", r"force_gain\[0\]: expected a finite number >= 0"),
    ],
)
def test_bad_switch_values_are_refused(override, match):
    """Refuse a bad switch value in one line naming the key and what is allowed."""
    with pytest.raises(ValueError, match=match):
        config.apply_overrides(ExperimentCfg(), [override])


def test_switches_are_listed_by_config_show():
    """List every switch with its type and allowed values (what `wamhand config show` prints)."""
    rows = {r["key"]: r for r in config.describe(ExperimentCfg)}
    assert rows["controller.h_comp_mode"]["allowed"] == "off | static | full"
    assert rows["controller.force_regulation"]["allowed"] == "true | false"
    assert rows["controller.fixed_finger_torque"]["unit"] == "N m"
    assert "0: the proportional term off" in rows["controller.planner.force_gain"]["doc"]
