"""The mujoco_c engine and the one run loop: batch-place independence bit for bit, thread-count
independence, agreement with mujoco_warp, events, recorders, interruption, no host round trip."""

import dataclasses

import numpy as np
import pytest

from wamhand_warp.tasks.case_study.study import CaseStudy

from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks
from wamhand_warp.tasks.case_study.variants import batch_of_variants
from wamhand_warp.model.scene import SimCfg

KEYS = ("true_force", "tactile_force", "object_pose", "arm_q", "hand_q", "interaction_wrench", "clik_error")


def _variant(base, mass, friction):
    return dataclasses.replace(base, scene=dataclasses.replace(base.scene, object_mass=mass, friction=friction))


def _world(record, key, w):
    return np.asarray(record[key])[:, w]


def test_a_variant_alone_equals_itself_at_any_place_in_any_batch_bit_for_bit():
    """Run variant A alone, first of 3 and last of 3 (other variants around it), 1 and 2 threads:
    every recorded signal of A is bit-identical (closed loop: servos, sensors, controller)."""
    from wamhand_warp.tasks.case_study.scenario import GraspPhaseCfg, ScenarioCfg

    # the squeezed start: contacts from the first step, so the variants' physics differ at once
    base = ExperimentCfg(duration=0.3, record_scene=False, record_rate_hz=100.0, scenario=ScenarioCfg(grasp=GraspPhaseCfg(closing=False)))
    a, b, c = _variant(base, 0.25, 0.7), _variant(base, 0.5, 0.9), _variant(base, 0.4, 0.6)
    runs = []
    for variants, place, threads in (([a], 0, 1), ([a, b, c], 0, 2), ([b, c, a], 2, 2), ([c, a], 1, 1)):
        cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, threads=threads))
        keys = [{id(a): 11, id(b): 12, id(c): 13}[id(v)] for v in variants]
        vs = [dataclasses.replace(v, sim=cfg.sim) for v in variants]
        case = batch_of_variants(cfg, vs, keys=keys)
        assert case.engine.solver_name == "mujoco_c"
        rec = case.run()["record"]
        runs.append({k: _world(rec, k, place) for k in KEYS})
        case.engine.close()
    for other in runs[1:]:
        for k in KEYS:
            np.testing.assert_array_equal(runs[0][k], other[k], err_msg=k)
    # and the other variants really are different physics
    case = batch_of_variants(base, [a, b], keys=[11, 12])
    rec = case.run()["record"]
    assert not np.array_equal(_world(rec, "object_pose", 0), _world(rec, "object_pose", 1))


def test_mujoco_c_and_mujoco_warp_agree_on_a_short_case_study():
    """Run 0.6 s of the case study on both engines: held on both, per-finger normal forces within
    0.3 N (mean over the last 0.2 s), slip within 0.5 mm, tactile estimates within 0.3 N."""
    from wamhand_warp.tasks.case_study.scenario import GraspPhaseCfg, ScenarioCfg

    out = {}
    for solver in ("mujoco_c", "mujoco_warp"):
        # the squeezed start (no closing phase), so that 0.6 s of mujoco_warp on the CPU has a grasp
        cfg = ExperimentCfg(duration=0.6, record_scene=False, record_rate_hz=100.0, sim=SimCfg(solver=solver),
                            scenario=ScenarioCfg(grasp=GraspPhaseCfg(closing=False)))  # fmt: skip
        case = CaseStudy(cfg)
        res = case.run()
        rec = res["record"]
        late = rec["time"] >= 0.4
        out[solver] = {
            "held": res["summary"]["held"],
            "slip": res["summary"]["object_slip_m"],
            "force": rec["true_force"][late, 0, :3].mean(axis=0),
            "tactile": rec["tactile_force"][late, 0, :3].mean(axis=0),
        }
    c, w = out["mujoco_c"], out["mujoco_warp"]
    assert c["held"] and w["held"]
    np.testing.assert_allclose(c["force"], w["force"], atol=0.3)
    np.testing.assert_allclose(c["tactile"], w["tactile"], atol=0.3)
    assert abs(c["slip"] - w["slip"]) < 5e-4
    assert np.all(c["force"] > 1.0)  # the fingers really squeeze


def test_events_fire_once_at_their_step_and_recorders_keep_every_row():
    """Put an event at 0.0105 s: it fires once, after the step that ends at 0.011 s; a recorder every
    5 steps keeps 20 rows for 100 steps, with the right times."""
    from wamhand_warp.runtime.rollout import BlockRecorder, Event, Rollout

    case = CaseStudy(ExperimentCfg(duration=0.1, record_scene=False))
    fired = []
    ev = Event(0.0105, lambda: fired.append(float(case.engine.signals.time.numpy()[0])), "probe")
    rec = BlockRecorder({"object_pose": case.engine.signals.object_pose}, 5, block_rows=7)
    loop = Rollout(case.engine, case.sensors, case.servos, case.controller, desired=case.desired,
                   inputs=[case._trajectory()], events=[ev], recorders=[rec])  # fmt: skip
    out = loop.run(100)
    assert out["steps"] == 100 and not out["interrupted"]
    assert fired == [pytest.approx(0.011, abs=1e-6)]
    r = rec.result()
    assert r["object_pose"].shape == (20, 1, 7)
    np.testing.assert_allclose(r["time"], (np.arange(20) + 1) * 0.005)
    np.testing.assert_array_equal(r["object_pose"][-1], case.engine.signals.object_pose.numpy())


def test_an_interrupted_run_keeps_what_was_simulated():
    """Stop the case study at its first stop check (100 of 300 steps): the summary says interrupted,
    the record holds the 10 rows (100 Hz) simulated so far."""
    case = CaseStudy(ExperimentCfg(duration=0.3, record_scene=False, record_rate_hz=100.0))
    calls = []

    def stop():
        calls.append(1)
        return len(calls) >= 1

    res = case.run(should_stop=stop)
    assert res["summary"]["interrupted"] is True
    assert res["summary"]["steps"] == 100
    assert res["record"]["time"].shape == (10,)
    np.testing.assert_allclose(res["record"]["time"][-1], 0.1)


def test_controller_step_makes_no_host_round_trip(monkeypatch):
    """Once captured, ArmHandController.step replays graphs only: reading, writing or copying an array
    on the host, or a synchronize, inside it fails the test."""
    import warp as wp

    case = CaseStudy(ExperimentCfg(duration=0.05, record_scene=False))
    case.run()  # captures every part of the controller (both loops fire within 50 ms)
    ctl, sens = case.controller, case.sensors
    assert ctl.is_graphable()

    def forbidden(*args, **kwargs):
        raise AssertionError("host round trip in the controller step")

    for name in ("numpy", "assign", "fill_", "zero_"):
        monkeypatch.setattr(wp.array, name, forbidden)
    monkeypatch.setattr(wp, "copy", forbidden)
    monkeypatch.setattr(wp, "synchronize", forbidden)
    monkeypatch.setattr(wp, "synchronize_device", forbidden)
    monkeypatch.setattr(wp, "launch", forbidden)  # eager launches would mean a part was not captured
    t = 0.05
    for _ in range(12):  # arm and hand ticks included
        t += 0.001
        ctl.step(sens, t, case.desired)
    assert ctl.hand_ticks >= 6


def test_physics_thread_count_does_not_change_results():
    """Step the same 4-world sweep chunk with 1 and 2 physics threads: bit-identical metrics."""
    base = ExperimentCfg(duration=0.2, record_scene=False, record_rate_hz=100.0)
    chunk = [{"id": i, "seed": i, "params": {"object_mass": m}} for i, m in enumerate((0.2, 0.3, 0.45, 0.6))]
    rows = []
    for threads in (1, 2):
        cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, threads=threads))
        rows.append(CaseStudyChunks(cfg, len(chunk))(chunk))
    for r1, r2 in zip(*rows):
        assert r1["object_slip_m"] == r2["object_slip_m"]
        assert r1["tactile_estimate_rms_error_n"] == r2["tactile_estimate_rms_error_n"]


def test_native_engine_rejects_a_cuda_device():
    """Ask for the mujoco_c engine on CUDA: one clear error naming the solver and the device."""
    with pytest.raises(ValueError, match="solver: 'mujoco_c' runs on the CPU"):
        SimCfg(solver="mujoco_c", device="cuda:0")


def test_joint_servos_apply_the_torqueswitch_law():
    """Drive the thumb's motor past the object: below breakaway the outer joint is servoed to inner/3;
    once the inner torque reaches 1.5 N m the clutch slips (state 0) and the outer reference becomes
    4 m / 3 - m_b, so the outer torque grows while the inner one holds; world 1 (equal state, motor not
    moved) stays engaged."""
    import warp as wp

    from wamhand_warp.model import robot
    from wamhand_warp.devices.servos import JointServos
    from wamhand_warp.engines.signals import EngineSignals

    sig = EngineSignals.allocate(2, "cpu")
    hand_q = np.zeros((2, 8), dtype=np.float32)
    hand_q[:, 6] = 0.8  # thumb inner joint stopped by the object at 0.8 rad
    hand_q[:, 7] = 0.8 / 3.0
    sig.hand_q.assign(hand_q)
    ref = wp.array(hand_q, dtype=wp.float32, device="cpu")
    servos = JointServos(2, np.zeros(8), np.zeros(7), np.zeros(8), torqueswitch="servo", device="cpu")
    servos.bind(sig, hand_q_ref=ref)
    kp = robot.HAND_SERVO_KP
    m_b = 0.8 + robot.TORQUESWITCH_BREAKAWAY_TORQUE / kp  # motor position at which the inner torque reaches breakaway
    view = ref.numpy()
    for m in np.linspace(0.8, m_b + 0.05, 40):
        view[0, 6] = m
        servos.step()
        tau = servos.tau.numpy()
        eng = servos.ts_engaged.numpy()
        if m < m_b - 1e-4:
            assert eng[0, 2] == 1
            np.testing.assert_allclose(tau[0, 7 + 7], robot.OUTER_SERVO_KP * (m / 3.0 - 0.8 / 3.0), rtol=1e-4, atol=1e-6)
    assert eng[0, 2] == 0 and eng[1, 2] == 1
    mb = servos.ts_break_motor.numpy()[0, 2]
    step = (m_b + 0.05 - 0.8) / 39
    assert m_b - 1e-6 <= mb <= m_b + step + 1e-6  # the first motor position past breakaway
    m = view[0, 6]
    np.testing.assert_allclose(tau[0, 7 + 7], robot.OUTER_SERVO_KP * (4.0 / 3.0 * m - mb - 0.8 / 3.0), rtol=1e-4)
    np.testing.assert_allclose(tau[0, 7 + 6], kp * (mb - 0.8), rtol=1e-4)  # the inner link holds at m_b
    assert tau[1, 7 + 6] == 0.0 and tau[1, 7 + 7] == 0.0


def test_handover_kernel_matches_the_numpy_reference():
    """Evaluate the person's hand-over support on 64 random worlds (poses, twists, masses, share 0.37):
    the kernel equals scenario.handover_wrench to float32 rounding, and adds a push when told to."""
    import warp as wp

    from wamhand_warp.tasks.case_study import scenario as sc
    from wamhand_warp.kernels import engine_io

    rng = np.random.default_rng(5)
    w = 64
    cfg = sc.ScenarioCfg()
    t = cfg.handover.release[0] + 0.37 * (cfg.handover.release[1] - cfg.handover.release[0])
    share = float(sc.handover_weight(cfg, t))

    def poses():
        q = rng.normal(size=(w, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return np.concatenate([rng.uniform(-0.5, 0.5, (w, 3)), q], 1)

    pose, start = poses(), poses()
    twist = rng.normal(scale=0.3, size=(w, 6))
    mass = rng.uniform(0.2, 0.8, w)
    ref = sc.handover_wrench(cfg, t, pose, start, twist, mass)
    f32 = lambda a, dt=wp.float32: wp.array(a.astype(np.float32), dtype=dt, device="cpu")  # noqa: E731
    push = rng.normal(size=(w, 6)).astype(np.float32)
    # per world: each world's own let-go end (a sweep replicate's), the share of world k from its end only
    ends = rng.uniform(t + 0.1, cfg.handover.release[1] + 0.5, w)
    shares = sc.handover_weight(cfg, t, end=ends)
    ref_w = np.concatenate([sc.handover_wrench(dataclasses.replace(cfg, handover=dataclasses.replace(
        cfg.handover, release=(cfg.handover.release[0], float(e)))), t, pose[k:k + 1], start[k:k + 1], twist[k:k + 1],
        mass[k:k + 1]) for k, e in enumerate(ends)])  # fmt: skip
    assert 0.0 < shares.min() < shares.max() < 1.0
    for add in (0, 1):
        for sh, stride, want in ((np.array([share]), 0, ref), (shares, 1, ref_w)):
            out = wp.array(push, dtype=wp.float32, device="cpu")
            kp, kr = cfg.handover.stiffness
            wp.launch(engine_io.handover_wrench_kernel, w,
                      inputs=[f32(sh), f32(pose, wp.transform), f32(twist), f32(start, wp.transform),
                              f32(mass), float(kp), float(kr), 9.81, stride, add],
                      outputs=[out], device="cpu")  # fmt: skip
            expected = want + (push if add else 0.0)
            np.testing.assert_allclose(out.numpy(), expected, rtol=1e-4, atol=2e-4)


def test_summary_is_the_same_whatever_record_is_kept():
    """Run 2 worlds 0.5 s (squeezed start): keep='none' keeps no record and reports the same summary
    as keep='all' (the accumulator against a whole-record reference: tests/tasks/test_summary_metrics.py)."""
    from wamhand_warp.tasks.case_study.scenario import GraspPhaseCfg, ScenarioCfg

    cfg = ExperimentCfg(duration=0.5, record_scene=False, record_rate_hz=100.0, sim=SimCfg(world_count=2),
                        scenario=ScenarioCfg(grasp=GraspPhaseCfg(closing=False)))  # fmt: skip
    case = CaseStudy(cfg)
    res = case.run()
    assert res["record"]["time"].size == 50 and res["summary"]["worlds"][0]["held"] is True
    case2 = CaseStudy(cfg)
    res2 = case2.run(keep="none")
    assert res2["record"]["time"].size == 0
    assert res2["summary"]["worlds"] == res["summary"]["worlds"]
