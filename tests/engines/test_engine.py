"""The Newton scene behind the engine seam: grasp at rest, wrist wrench, batching, determinism."""

import numpy as np
import pytest

from wamhand_warp.engines.base import EngineInputs
from wamhand_warp.model import robot
from wamhand_warp.tasks.case_study.scenario import quat_to_matrix as _quat_to_matrix
from wamhand_warp.model.scene import SceneCfg, SimCfg


class _Held:
    """An engine whose joint servos hold the initial pose (the servos are a stage of their own)."""

    def __init__(self, engine):
        from wamhand_warp.devices.servos import JointServos

        self.engine = engine
        ini = engine.init
        self.servos = JointServos(engine.world_count, ini.hand_q, ini.arm_q, ini.hand_q_ref,
                                  torqueswitch=engine.scene_cfg.torqueswitch, device=engine.device)
        self.servos.bind(engine.signals)
        engine.bind(EngineInputs(servo_torque=self.servos.tau, handle_wrench=engine.inputs.handle_wrench))

    def step(self):
        self.servos.step()
        self.engine.step()

    def reset(self, arm_q=None, object_pose=None):
        self.engine.reset(arm_q=arm_q, object_pose=object_pose)
        if arm_q is not None:
            self.servos.arm_q_hold.assign(np.asarray(arm_q, dtype=np.float32))

    def __getattr__(self, name):
        return getattr(self.engine, name)


def _engine(scene=None, **sim):
    from wamhand_warp.engines.factory import make_engine

    return _Held(make_engine(scene or SceneCfg(), SimCfg(**sim)))


def _blast(eng, world: int) -> int:
    """One step with a 1e12 N wrench on ``world``'s object (the others untouched); the step's count
    of worlds flagged diverged."""
    push = np.zeros((eng.world_count, 6), dtype=np.float32)
    push[world, :3] = 1e12
    eng.inputs.handle_wrench.assign(push)
    eng.servos.step()
    bad = eng.engine.step()
    eng.inputs.handle_wrench.zero_()
    return bad


def hand_mass_and_com(palm_pose: np.ndarray, hand_q: np.ndarray) -> tuple[float, np.ndarray]:
    """Mass and world COM of the hand (palm + fingers) from the published mass properties."""
    mass, com = robot.hand_mass_properties(hand_q)
    return mass, palm_pose[:3, :3] @ com + palm_pose[:3, 3]


def _pose_matrix(pose7):
    t = np.eye(4)
    t[:3, 3] = pose7[:3]
    t[:3, :3] = _quat_to_matrix(pose7[3:])
    return t


def test_wrist_wrench_is_hand_weight_in_every_orientation():
    """Read the hand's weight and the moment of its COM, in the sensor frame, at 4 wrist orientations."""
    eng = _engine(SceneCfg(grasp=False))
    rng = np.random.default_rng(3)
    for _ in range(4):
        q = eng.init.arm_q.copy()
        q[4:7] += rng.uniform(-1.0, 1.0, 3)
        eng.reset(arm_q=q[None])
        for _ in range(2000):
            eng.step()
        s = eng.signals
        palm = _pose_matrix(s.palm_pose.numpy()[0])
        sensor = _pose_matrix(s.sensor_pose.numpy()[0])
        mass, com = hand_mass_and_com(palm, s.hand_q.numpy()[0].astype(np.float64))
        f = np.array([0.0, 0.0, -9.81 * mass])
        m = np.cross(com - sensor[:3, 3], f)
        r = sensor[:3, :3]
        expected = np.concatenate([r.T @ f, r.T @ m])
        w = s.wrist_wrench.numpy()[0].astype(np.float64)
        measured = np.concatenate([r.T @ w[:3], r.T @ w[3:]])
        # within the Barrett FTS resolution (50/50/80 mN, 1.5 mN m)
        assert np.all(np.abs(measured - expected) < robot.FT_RESOLUTION), (measured, expected)


def test_grasp_holds_at_rest_one_world():
    """Hold the object in a 3-finger fingertip grasp for 2 s after 0.5 s of settling: slip under 0.5 mm."""
    eng = _engine()
    s = eng.signals
    for _ in range(500):  # the squeeze finds its equilibrium (the object shifts ~2 mm toward the thumb)
        eng.step()
    rel0 = np.linalg.inv(_pose_matrix(s.palm_pose.numpy()[0])) @ _pose_matrix(s.object_pose.numpy()[0])
    for _ in range(2000):
        eng.step()
    rel = np.linalg.inv(_pose_matrix(s.palm_pose.numpy()[0])) @ _pose_matrix(s.object_pose.numpy()[0])
    assert np.linalg.norm(rel[:3, 3] - rel0[:3, 3]) < 5e-4
    pads = set(s.contact_pad.numpy()[0, : s.contact_count.numpy()[0]].tolist())
    assert {0, 1, 2} <= pads
    fn = s.contact_force_n.numpy()[0]
    per_pad = [fn[s.contact_pad.numpy()[0] == p].sum() for p in range(3)]
    # the thumb balances fingers 1 and 2 along the grasp axis
    assert per_pad[2] == pytest.approx(per_pad[0] + per_pad[1], rel=0.05)
    # at rest the F/T sensor carries hand + object
    assert s.wrist_wrench.numpy()[0, 2] == pytest.approx(-9.81 * (1.202157 + 0.3), rel=0.01)


@pytest.mark.slow
def test_grasp_holds_10_s_in_every_world():
    """Hold the grasp for 10 s at rest in each of 4 batched worlds with different object masses."""
    eng = _engine(world_count=4)
    eng.set_world_param("object_mass", [0.2, 0.3, 0.4, 0.5])
    s = eng.signals
    for _ in range(500):
        eng.step()
    rel0 = [np.linalg.inv(_pose_matrix(p)) @ _pose_matrix(o) for p, o in zip(s.palm_pose.numpy(), s.object_pose.numpy())]
    for _ in range(10000):
        eng.step()
    for w in range(4):
        rel = np.linalg.inv(_pose_matrix(s.palm_pose.numpy()[w])) @ _pose_matrix(s.object_pose.numpy()[w])
        assert np.linalg.norm(rel[:3, 3] - rel0[w][:3, 3]) < 2e-3, w


def _run(eng, steps):
    out = []
    s = eng.signals
    for _ in range(steps):
        eng.step()
    for name in ("arm_q", "hand_q", "object_pose", "wrist_wrench", "contact_force_n", "contact_point"):
        out.append(getattr(s, name).numpy().copy())
    return out


def test_same_config_same_signals_bit_for_bit():
    """Step two engines built from the same config: every signal is bit-identical after 300 steps."""
    a = _run(_engine(), 300)
    b = _run(_engine(), 300)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_perturbing_world_k_changes_only_world_k():
    """Change world 1's object mass in a batch of 3: worlds 0 and 2 are bit-identical, world 1 is not."""
    base = _engine(world_count=3)
    ref = _run(base, 150)
    pert = _engine(world_count=3)
    pert.set_world_param("object_mass", [0.3, 0.6, 0.3])
    got = _run(pert, 150)
    for x, y in zip(ref, got):
        np.testing.assert_array_equal(x[0], y[0])
        np.testing.assert_array_equal(x[2], y[2])
    assert not np.array_equal(ref[2][1], got[2][1])  # object pose of world 1 differs


def test_single_world_and_batch_agree():
    """Run one variant on MuJoCo C alone and on mujoco_warp in a batch: same physics to 0.5 mm / 0.3 N."""
    single = _run(_engine(solver="mujoco_cpu"), 500)
    batch = _run(_engine(world_count=2, solver="mujoco_warp"), 500)
    np.testing.assert_allclose(single[2][0, :3], batch[2][1, :3], atol=5e-4)
    np.testing.assert_allclose(np.sort(single[4][0])[-3:].sum(), np.sort(batch[4][1])[-3:].sum(), atol=0.3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"world_count": 0}, "world_count"),
        ({"device": "tpu"}, "device"),
        ({"solver": "featherstone"}, "solver"),
        ({"dt": -0.001}, "dt"),
        ({"solver": "mujoco_cpu", "world_count": 2}, "solver"),
    ],
)
def test_sim_cfg_rejects_bad_values(kwargs, match):
    """Raise ValueError naming the field for out-of-range simulation settings."""
    with pytest.raises(ValueError, match=match):
        SimCfg(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"object_mass": -0.3}, "object_mass"),
        ({"object_size": (0.1, 0.0, 0.1)}, r"object_size\[1\]"),
        ({"friction": 0.0}, "friction"),
        ({"table_height": -1.0}, "table_height"),
        ({"palm_position": (0.5, 0.0)}, "palm_position"),
    ],
)
def test_scene_cfg_rejects_bad_values(kwargs, match):
    """Raise ValueError naming the field for out-of-range scene parameters."""
    with pytest.raises(ValueError, match=match):
        SceneCfg(**kwargs)


def test_set_world_param_validates():
    """Reject unknown parameters, wrong lengths and non-positive values with the field's name."""
    eng = _engine()
    with pytest.raises(ValueError, match="world parameter"):
        eng.set_world_param("gravity", [1.0])
    with pytest.raises(ValueError, match="object_mass: expected 1 values"):
        eng.set_world_param("object_mass", [0.3, 0.3])
    with pytest.raises(ValueError, match="friction: expected finite values > 0"):
        eng.set_world_param("friction", [-1.0])


def test_per_world_friction_changes_the_physics():
    """Lower world 1's pad friction to 0.05: its object slides out of the grasp, world 0 keeps it."""
    eng = _engine(world_count=2)
    eng.set_world_param("friction", [0.8, 0.05])
    s = eng.signals
    z0 = s.object_pose.numpy()[:, 2].copy()
    for _ in range(600):
        eng.step()
    drop = z0 - s.object_pose.numpy()[:, 2]
    assert drop[0] < 2e-3
    assert drop[1] > 2e-2


def test_mujoco_c_engine_matches_newton_solver_step():
    """Step one world 1 s through Newton's SolverMuJoCo.step and on the mujoco_c engine (the same
    compiled model, one MjData kept in float64): same signals to float32 rounding."""
    a = _run(_engine(solver="mujoco_cpu"), 1000)
    b = _run(_engine(solver="mujoco_c"), 1000)
    # arm_q, hand_q, object_pose, wrist_wrench, contact_force_n, contact_point
    np.testing.assert_allclose(a[0], b[0], atol=1e-5)
    np.testing.assert_allclose(a[1], b[1], atol=1e-5)
    np.testing.assert_allclose(a[2], b[2], atol=1e-5)
    np.testing.assert_allclose(a[3], b[3], atol=2e-3)
    np.testing.assert_allclose(np.sort(a[4], axis=1), np.sort(b[4], axis=1), atol=2e-3)
