"""The C-free engine ``mujoco_rollout`` (``mujoco.rollout`` + the seam's MuJoCo sensors) against ``mujoco_c``.

* the sensed model is Newton's model plus sensors: every other field equal, no other size changed;
* the same worlds give the same seam as ``mujoco_c`` (the band below): a held grasp with per-world
  pushes, and the object on the table (table force = its weight);
* the warm start rebuilt from the frame-acceleration sensors is the step's ``qacc``;
* the float64 forward kinematics of the post-step state equals ``mj_kinematics`` on 64 random worlds;
* batching: perturbing world k changes only world k; the same config gives the same signals bit for
  bit, with 1 or 2 rollout threads.
"""

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wamhand_warp.engines.signals import pad_force_sums
from wamhand_warp.model.scene import SceneCfg

sys.path.insert(0, str(Path(__file__).parent))
from test_engine import _blast, _engine, _run  # noqa: E402

native = pytest.mark.skipif("not __import__('wamhand_warp.engines.mjbatch', fromlist=['x']).native_available()",
                            reason="mujoco_c's native library is not available")  # fmt: skip


def _signals(eng):
    s = eng.signals
    return {
        "arm_q": s.arm_q.numpy().copy(), "hand_q": s.hand_q.numpy().copy(), "object_pose": s.object_pose.numpy().copy(),
        "pad_pose": s.pad_pose.numpy().copy(), "object_twist": s.object_twist.numpy().copy(),
        "wrist_wrench": s.wrist_wrench.numpy().copy(), "env_force": s.env_force.numpy().copy(),
        "pad_force": pad_force_sums(s.contact_pad.numpy(), s.contact_force_n.numpy()),
        "contact_count": s.contact_count.numpy().copy(),
        # slots come hand geom by hand geom (mujoco_c: MuJoCo's contact order): compared as sorted sets
        "force_n": np.sort(s.contact_force_n.numpy(), axis=1),
        "point": np.sort(s.contact_point.numpy().reshape(s.world_count, -1), axis=1),
        "body_pose": eng.body_poses(),
    }  # fmt: skip


#: The band against mujoco_c: joints / poses [rad, m], forces [N], contact points [m].
BAND = {"arm_q": 1e-6, "hand_q": 1e-6, "object_pose": 1e-6, "pad_pose": 1e-6, "object_twist": 1e-5, "body_pose": 1e-6,
        "wrist_wrench": 1e-4, "env_force": 1e-4, "pad_force": 1e-4, "force_n": 1e-4, "point": 1e-6, "contact_count": 0}  # fmt: skip


def _assert_band(a, b):
    for k, tol in BAND.items():
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=tol, err_msg=k)


def test_seam_model_is_newtons_model_plus_sensors():
    """Every array, option and statistic of Newton's model equals the sensed model's; only sensor sizes
    differ; the sensors are 12 hand-geom contacts, 2 table / floor contacts, F/T (3), 2 per body, 1 linacc."""
    eng = _engine(solver="mujoco_rollout")
    c = eng.compiled
    m, s = c.mj_model, c.seam_model
    for name in dir(m):
        a = getattr(m, name)
        if name.startswith(("_", "name", "path", "sensor_")) or not isinstance(a, np.ndarray):
            continue
        np.testing.assert_array_equal(a, getattr(s, name), err_msg=name)
    for name in ("nq", "nv", "nbody", "ngeom", "njnt", "nsite", "neq", "nmocap", "nmesh", "nmeshvert"):
        assert getattr(m, name) == getattr(s, name), name
    assert m.opt.noslip_iterations == s.opt.noslip_iterations and m.opt.impratio == s.opt.impratio
    assert m.stat.meaninertia == s.stat.meaninertia
    role = np.asarray(c.geom_role)
    hand, env = int(((role >= 0) & (role <= 4)).sum()), int((role == 6).sum())
    assert (hand, env) == (12, 2)
    assert m.nsensor == 0 and s.nsensor == hand + env + 3 + 2 * (m.nbody - 1) + 1
    types = s.sensor_type
    assert (types == mujoco.mjtSensor.mjSENS_CONTACT).sum() == hand + env
    eng.close()


@native
def test_rollout_matches_mujoco_c_on_a_held_grasp_with_pushes():
    """300 steps (0.3 s) of two held worlds, the last 100 with a different push on each object: the
    seam within BAND of mujoco_c's (bit-identical float32 signals here; the band leaves room for the
    rebuilt warm start, ~1e-13 relative), the float64 states within 1e-12."""
    names = ("mujoco_c", "mujoco_rollout")
    engines = [_engine(world_count=2, solver=n) for n in names]
    push = np.array([[1.5, 0.0, 0.0, 0.0, 0.0, 0.05], [0.0, -1.0, 0.0, 0.0, 0.0, 0.0]], dtype=np.float32)
    out = []
    for eng in engines:
        _run(eng, 200)
        eng.inputs.handle_wrench.assign(push)
        _run(eng, 100)
        out.append(_signals(eng))
    a, b = out
    assert a["pad_force"].sum() > 1.0 and a["contact_count"].min() >= 3  # the grasp's contacts carry force
    assert not np.allclose(a["wrist_wrench"][0], a["wrist_wrench"][1], atol=1e-2)  # the pushes show
    _assert_band(a, b)
    c, r = engines[0].engine, engines[1].engine
    qpos_c = np.array([d.qpos for d in c.datas])
    np.testing.assert_allclose(r._state[:, 1 : 1 + r._nq], qpos_c, rtol=0, atol=1e-12)
    # the warm start of the next step is this step's qacc (mujoco_c: MuJoCo's own qacc_warmstart)
    warm_c = np.array([d.qacc_warmstart for d in c.datas])
    np.testing.assert_allclose(r._warm, warm_c, rtol=0, atol=1e-9 * np.abs(warm_c).max())
    assert not r.contact_overflow.numpy().any()
    for eng in engines:
        eng.close()


@native
def test_rollout_matches_mujoco_c_with_the_object_on_the_table():
    """Open hand, object resting on the table, 300 steps: the table force is the object's weight
    (0.3 kg) within 1 %, and the seam (wrist wrench of the hand's weight included) within BAND."""
    out = []
    for name in ("mujoco_c", "mujoco_rollout"):
        eng = _engine(SceneCfg(grasp=False), solver=name)
        _run(eng, 300)
        out.append(_signals(eng))
        eng.close()
    a, b = out
    assert b["env_force"][0] == pytest.approx(0.3 * 9.81, rel=0.01)
    _assert_band(a, b)


def test_kinematics_equals_mj_kinematics_on_64_random_worlds():
    """Random joints and object poses in 64 worlds: the engine's float64 body frames equal MuJoCo's
    mj_kinematics within 1e-12, and the seam's poses are their float32 roundings."""
    rng = np.random.default_rng(7)
    eng = _engine(world_count=64, solver="mujoco_rollout").engine
    lay = eng._layout
    for d in eng.datas:
        d.qpos[lay["arm_qpos"]] += rng.uniform(-0.5, 0.5, 7)
        d.qpos[lay["hand_qpos"]] = rng.uniform(0.0, 1.0, 8)
        o = lay["obj_qpos"]
        d.qpos[o : o + 3] += rng.uniform(-0.2, 0.2, 3)
        q = rng.normal(size=4)
        d.qpos[o + 3 : o + 7] = q / np.linalg.norm(q)
    eng.sync_from_datas()
    xpos, xquat = eng._xpos.numpy(), eng._xquat.numpy()
    for k, (m, d) in enumerate(zip(eng.models, eng.datas)):
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(xpos[k], d.xpos, rtol=0, atol=1e-12)
        q = xquat[k][:, [3, 0, 1, 2]]
        q *= np.sign((q * d.xquat).sum(axis=1))[:, None]  # q and -q are the same rotation
        np.testing.assert_allclose(q, d.xquat, rtol=0, atol=1e-12)
    ob, palm = lay["obj"], lay["palm"]
    pose = eng.signals.object_pose.numpy()
    np.testing.assert_array_equal(pose[:, :3], np.array([d.xpos[ob] for d in eng.datas], dtype=np.float32))
    palm_pose = eng.signals.palm_pose.numpy()
    np.testing.assert_allclose(palm_pose[:, :3], np.array([d.xpos[palm] for d in eng.datas]), rtol=0, atol=1e-7)
    eng.close()


def test_perturbing_world_k_changes_only_world_k():
    """Object mass of world 1 changed in a batch of 3: worlds 0 and 2 are bit-identical, world 1 is not."""
    base = _engine(world_count=3, solver="mujoco_rollout")
    ref = _run(base, 150)
    pert = _engine(world_count=3, solver="mujoco_rollout")
    pert.set_world_param("object_mass", [0.3, 0.6, 0.3])
    got = _run(pert, 150)
    for x, y in zip(ref, got):
        np.testing.assert_array_equal(x[[0, 2]], y[[0, 2]])
    assert not np.array_equal(ref[2][1], got[2][1])  # object pose of world 1
    base.close()
    pert.close()


def test_same_config_same_signals_with_one_or_two_threads():
    """Two engines from the same config (one and two rollout threads): every signal bit-identical after 200 steps."""
    a = _run(_engine(world_count=3, solver="mujoco_rollout", threads=1), 200)
    b = _run(_engine(world_count=3, solver="mujoco_rollout", threads=2), 200)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.slow
@native
def test_the_case_study_on_rollout_matches_mujoco_c():
    """The whole 40 s case study on both engines: the same verdict, slip and rotation within 0.1 %, the
    table press within 0.01 N (measured: 1.6485 / 1.6486 mm, 3.2893 / 3.2893 deg, 9.9651 / 9.9652 N;
    the closed loop amplifies the warm start's ~1e-13 rounding as any perturbation)."""
    from wamhand_warp.model.scene import SimCfg
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.study import CaseStudy

    out = []
    for solver in ("mujoco_c", "mujoco_rollout"):
        case = CaseStudy(ExperimentCfg(record_scene=False, sim=SimCfg(solver=solver)))
        out.append(case.run(keep="none")["summary"])
        case.engine.close()
    a, b = out
    assert a["held"] == b["held"]
    for key, rel in (("object_slip_m", 1e-3), ("object_rotation_deg", 1e-3)):
        assert b[key] == pytest.approx(a[key], rel=rel), key
    assert b["table_press_force_n"] == pytest.approx(a["table_press_force_n"], abs=0.01)


def test_a_diverged_world_is_frozen_and_the_others_go_on():
    """A wrench of 1e12 N on world 1's object of 3: world 1 is flagged diverged (object pose NaN) and
    frozen (its joints stop changing, it is not stepped again); worlds 0 and 2 are bit-identical to
    an unperturbed batch."""
    ref = _engine(world_count=3, solver="mujoco_rollout")
    ref_out = _run(ref, 60)
    eng = _engine(world_count=3, solver="mujoco_rollout")
    _run(eng, 50)
    assert _blast(eng, 1) == 1 and eng.status.numpy().tolist() == [0, 1, 0]
    frozen = eng.signals.arm_q.numpy()[1].copy()
    out = _run(eng, 9)
    assert np.isnan(eng.signals.object_pose.numpy()[1]).all()
    np.testing.assert_array_equal(eng.signals.arm_q.numpy()[1], frozen)
    for x, y in zip(ref_out, out):
        np.testing.assert_array_equal(x[[0, 2]], y[[0, 2]])
