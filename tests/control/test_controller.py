"""Tests of the arm + hand controller of Fig. 1 (wamhand_warp.control.controller)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.control.clik import ClikCfg
from wamhand_warp.control.controller import ArmHandController, ControllerCfg, DesiredWrist
from wamhand_warp.control.planner import FingerPlannerCfg
from wamhand_warp.tasks.case_study.scenario import quat_to_matrix
from wamhand_warp.model.scene import SceneCfg, initial_configuration

#: Faster integral action than the planner defaults (closed-loop time constant ~0.8 s instead of ~2.5 s
#: on the scene's finger-servo contact stiffness), so the test converges in 5 s of simulated time.
FAST_PLANNER = FingerPlannerCfg()  # defaults: force-loop time constant ~0.7 s on this contact


#: Largest angle between a pad's tactile normal estimate and the engine's contact normal in the grasp [deg].
MAX_NORMAL_ERROR_DEG = 5.0  # measured 2.6, 2.9, 3.0 deg


def test_closed_loop_reaches_desired_forces_and_holds_object():
    """Close the loop on the real simulation: fingertip forces reach 5/5/10 N within 10 %, no slip."""
    from wamhand_warp.engines.signals import pad_force_sums
    from wamhand_warp.runtime.rollout import BlockRecorder
    from wamhand_warp.tasks.bare_scene import RunCfg, Simulation, object_in_palm

    duration = 5.0
    sim = Simulation(RunCfg(duration=duration))
    eng, ini = sim.engine, sim.engine.init
    ctl = ArmHandController(ControllerCfg(planner=FAST_PLANNER), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q,
                            initial_hand_q_ref=ini.hand_q_ref)  # fmt: skip
    desired = DesiredWrist.hold(1, ini.palm_pose, "cpu")
    sim.servos.bind(eng.signals, ctl.arm_q_ref, ctl.arm_qd_ref, ctl.hand_q_ref)
    s = eng.signals
    p0, _ = object_in_palm(s.palm_pose.numpy(), s.object_pose.numpy())
    rec = BlockRecorder({"palm_pose": s.palm_pose, "object_pose": s.object_pose, "contact_pad": s.contact_pad,
                         "contact_force_n": s.contact_force_n}, 100)  # fmt: skip
    steps = int(round(duration / eng.dt))
    sim.rollout(ctl, desired=desired, recorders=[rec]).run(steps)  # the production loop, captured stages
    r = rec.result()
    p, _ = object_in_palm(r["palm_pose"][:, 0], r["object_pose"][:, 0])
    slip = float(np.linalg.norm(p - p0[0], axis=-1).max())
    forces = pad_force_sums(r["contact_pad"], r["contact_force_n"])[:, 0, :3]
    assert ctl.arm_ticks == steps // 2 + 1 and ctl.hand_ticks == steps // 10 + 1  # first tick at t = dt
    final = np.mean(forces[-5:], axis=0)  # last 0.5 s
    np.testing.assert_allclose(final, [5.0, 5.0, 10.0], rtol=0.10)
    assert slip < 0.01
    # Cross-check the sensor-only contacts with the engine's truth (read here, never by the controller).
    true_pad = s.pad_pose.numpy()[0, :3]
    est_pad = ctl.pad_pose.numpy()[0]
    np.testing.assert_allclose(est_pad[:, :3], true_pad[:, :3], atol=1e-4)  # encoder FK vs engine pad frames (measured 2e-5 m)
    pad_id, normal_true = s.contact_pad.numpy()[0], s.contact_normal.numpy()[0]
    fn_true = s.contact_force_n.numpy()[0]
    for j in range(3):
        sel = (pad_id == j) & (fn_true > 0)
        n_true = (fn_true[sel, None] * normal_true[sel]).sum(axis=0)
        n_true /= np.linalg.norm(n_true)
        angle = math.degrees(math.acos(min(1.0, abs(float(n_true @ ctl.contact_normal.numpy()[0, j])))))
        assert angle < MAX_NORMAL_ERROR_DEG, (j, angle)


#: What a controller may read: sensor outputs only (no engine pose, no pose-derived tactile centroid).
SENSOR_READINGS = ("arm_q", "arm_qd", "hand_q", "hand_qd", "ft_wrench", "tactile_force", "tactile_pressure",
                   "tactile_tare", "tactile_time")  # fmt: skip


class StrictSensors(SimpleNamespace):
    """Sensor readings only: reading any other attribute (an engine pose, a world-frame centroid) fails."""

    def __getattribute__(self, name):
        if not name.startswith("__") and name not in SENSOR_READINGS:
            raise AssertionError(f"the controller read {name!r}, which is not a sensor reading")
        return super().__getattribute__(name)


def _synthetic_sensors(world_count: int, ini) -> SimpleNamespace:
    """A Sensors-like object: constant readings of the initial grasp (same in every world); each pad
    pressed uniformly on its second row of cells (flat part, normal +y of frame 3)."""
    w = world_count
    f = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float32), device="cpu")  # noqa: E731
    pressure = np.zeros((w, 4, 24))
    pressure[:, :3, 3:6] = 2.0
    return StrictSensors(
        arm_q=f(np.tile(ini.arm_q, (w, 1))),
        arm_qd=f(np.zeros((w, 7))),
        hand_q=f(np.tile(ini.hand_q, (w, 1))),
        hand_qd=f(np.zeros((w, 8))),
        ft_wrench=f(np.tile([0.1, -0.2, 6.0, 0.01, 0.0, -0.01], (w, 1))),
        tactile_force=f(np.tile([3.0, 3.5, 6.0, 0.0], (w, 1))),
        tactile_pressure=f(pressure),
        tactile_tare=f(np.zeros((w, 4, 24))),
        tactile_time=f(np.zeros(w)),
    )


def test_contacts_come_from_encoder_kinematics_and_pressure():
    """Place contacts from the measured joints: pad frames = FK (NumPy), point = row-2 centre, normal = pad +y."""
    from wamhand_warp.model import tactile

    ini = initial_configuration(SceneCfg())
    sensors = _synthetic_sensors(1, ini)
    ctl = ArmHandController(ControllerCfg(), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
    ctl.step(sensors, 1e-3, DesiredWrist.hold(1, ini.palm_pose, "cpu"))
    palm = ctl.hand_model.palm_pose.numpy()[0]
    t_w = np.eye(4)
    t_w[:3, :3] = quat_to_matrix(palm[3:])
    t_w[:3, 3] = palm[:3]
    np.testing.assert_allclose(t_w, ini.palm_pose, atol=1e-4)  # W from the arm encoders
    points, normals = ctl.contact_point.numpy()[0], ctl.contact_normal.numpy()[0]
    for j in range(3):
        q = ini.hand_q
        spread = q[robot.SPREAD_INDEX[j]] if j < 2 else 0.0
        t3 = t_w @ robot.finger_frames(j, spread, q[robot.FINGER_INNER_INDEX[j]], q[robot.FINGER_OUTER_INDEX[j]])[2]
        centre = tactile.CELL_POS[j, 3:6].mean(axis=0)
        np.testing.assert_allclose(points[j], t3[:3, :3] @ centre + t3[:3, 3], atol=2e-5)
        np.testing.assert_allclose(normals[j], t3[:3, 1], atol=2e-5)
        pose = ctl.pad_pose.numpy()[0, j]
        np.testing.assert_allclose(quat_to_matrix(pose[3:]), t3[:3, :3], atol=2e-5)


def test_controller_reads_no_engine_pose():
    """Step the controller on readings only: an access to anything else (e.g. tactile_centroid) fails."""
    ini = initial_configuration(SceneCfg())
    sensors = _synthetic_sensors(1, ini)
    with pytest.raises(AssertionError, match="not a sensor reading"):
        sensors.tactile_centroid  # noqa: B018 - the guard itself
    ctl = ArmHandController(ControllerCfg(), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
    for k in range(12):
        ctl.step(sensors, (k + 1) * 1e-3, DesiredWrist.hold(1, ini.palm_pose, "cpu"))
    assert ctl.hand_ticks == 2 and np.isfinite(ctl.arm_q_ref.numpy()).all()


def test_world_independence():
    """Perturb world 1's desired forces and gains: world 0's references stay bit for bit the same."""
    ini = initial_configuration(SceneCfg())
    desired = DesiredWrist.hold(2, ini.palm_pose, "cpu")
    sensors = _synthetic_sensors(2, ini)
    ctls = [ArmHandController(ControllerCfg(), 2, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
            for _ in range(2)]  # fmt: skip
    ctls[1].set_world_param("grasp.desired_normal_forces", [[5.0, 5.0, 10.0], [3.0, 3.0, 6.0]])
    ctls[1].set_world_param("planner.damping", [[40.0] * 3, [60.0] * 3])
    k_p = list(ControllerCfg().impedance.stiffness_p)
    ctls[1].set_world_param("impedance.stiffness_p", [k_p, [800.0] * 3])
    outs = [[], []]
    for k in range(300):
        for c, out in zip(ctls, outs):
            c.step(sensors, (k + 1) * 1e-3, desired)
            if (k + 1) % 10 == 0:
                out.append(np.concatenate([c.arm_q_ref.numpy(), c.arm_qd_ref.numpy(), c.hand_q_ref.numpy()], 1))
    a, b = np.asarray(outs[0]), np.asarray(outs[1])
    np.testing.assert_array_equal(a[:, 0], b[:, 0])
    assert np.abs(a[:, 1] - b[:, 1]).max() > 1e-6  # world 1 did change
    assert np.isfinite(a).all()


def test_hold_pose_helper():
    """Build a constant pose hold from a matrix and from [p, quat]; twist and acceleration are zero."""
    ini = initial_configuration(SceneCfg())
    d = DesiredWrist.hold(2, ini.palm_pose, "cpu")
    np.testing.assert_allclose(d.p_d.numpy(), np.tile(ini.palm_pose[:3, 3], (2, 1)), atol=1e-6)
    q = d.q_d.numpy()[0]
    np.testing.assert_allclose(np.abs(q), [1.0, 0.0, 0.0, 0.0], atol=1e-6)  # W z = world -z: 180 deg about x
    assert not d.v_d.numpy().any() and not d.a_d.numpy().any()
    d7 = DesiredWrist.hold(1, [0.5, 0.0, 0.6, 0.0, 0.0, 0.0, 2.0], "cpu")
    np.testing.assert_allclose(d7.q_d.numpy()[0], [0, 0, 0, 1])
    with pytest.raises(ValueError, match="pose"):
        DesiredWrist.hold(2, np.eye(3), "cpu")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"arm_rate_hz": 0.0}, "arm_rate_hz"),
        ({"hand_rate_hz": -1.0}, "hand_rate_hz"),
        ({"hand_rate_hz": 1000.0}, "hand_rate_hz"),
        ({"h_comp_mode": "dynamic"}, "h_comp_mode.*static.*full"),
        ({"normal_force_threshold": -0.1}, "normal_force_threshold"),
        ({"arm_rate_hz": 1000.0}, "impedance.dt"),
        ({"clik": ClikCfg(dt=0.001)}, "clik.dt"),
        ({"hand_rate_hz": 50.0}, "planner.dt"),
        ({"grasp": None}, "grasp"),
    ],
)
def test_cfg_validation(kwargs, match):
    """Reject bad ControllerCfg values with a ValueError naming the field."""
    with pytest.raises(ValueError, match=match):
        ControllerCfg(**kwargs)


def test_runtime_validation():
    """Reject bad constructor arguments and unknown parameter names."""
    ini = initial_configuration(SceneCfg())
    with pytest.raises(ValueError, match="initial_arm_q"):
        ArmHandController(ControllerCfg(), 2, device="cpu", initial_arm_q=np.zeros(6), initial_hand_q=ini.hand_q)
    with pytest.raises(ValueError, match="initial_hand_q"):
        ArmHandController(ControllerCfg(), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=None)
    with pytest.raises(ValueError, match="world_count"):
        ArmHandController(ControllerCfg(), 0, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q)
    with pytest.raises(TypeError, match="cfg"):
        ArmHandController(object(), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q)
    ctl = ArmHandController(ControllerCfg(h_comp_mode="full"), 1, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q)
    with pytest.raises(ValueError, match="name: expected one of"):
        ctl.set_world_param("planner.bogus", [1.0])
    with pytest.raises(ValueError, match="desired_normal_forces"):
        ctl.set_world_param("grasp.desired_normal_forces", [[5.0, 5.0, 5.0]])  # not internal
    ctl.set_world_param("clik.ks", [3.0])
    np.testing.assert_allclose(ctl.clik.ks.numpy(), [3.0])
