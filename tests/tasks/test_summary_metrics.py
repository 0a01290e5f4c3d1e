"""The case-study summary: the block-by-block SummaryAccumulator (the one implementation runs use)
against a whole-record reference written here, on synthetic blocks that reach every window (grasp
19-24 s, motion 24-40 s, the table contact and the steady window after it), with known values."""

import math

import numpy as np
import pytest

from wamhand_warp.tasks.case_study.figures import rotation_vector
from wamhand_warp.tasks.case_study.outcomes import FINGERS, LOST_CONTACT_N, LOST_CONTACT_S, SLID_OUT_M, TWIST_DEG
from wamhand_warp.tasks.bare_scene import object_in_palm
from wamhand_warp.tasks.case_study.cfg import GRASP_WINDOW, ExperimentCfg, grasp_established_time
from wamhand_warp.tasks.case_study.metrics import STEADY_AFTER_CONTACT_S, SummaryAccumulator
from wamhand_warp.tasks.case_study.scenario import matrix_to_quat


def reference_summary_worlds(record: dict, cfg: ExperimentCfg) -> list[dict]:
    """Whole-record reference of the accumulator's per-world metrics (plain per-world loops)."""
    t = record["time"]
    sc = cfg.scenario
    t0 = grasp_established_time(sc)
    grasp = (t >= GRASP_WINDOW[0]) & (t <= GRASP_WINDOW[1])
    carry = (t >= sc.motion.start) & (t <= sc.motion.end)
    settled = t >= min(1.0, 0.5 * cfg.run_duration)
    out = []
    for w in range(record["object_pose"].shape[1]):
        rel_p, rel_r = object_in_palm(record["palm_pose"][:, w], record["object_pose"][:, w])
        k0 = int(np.argmax(t >= t0))
        slip = np.linalg.norm(rel_p[k0:] - rel_p[k0], axis=1)
        rel = np.einsum("ji,tjk->tik", rel_r[k0], rel_r[k0:])
        rot = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
        tt = t[k0:]
        slip_t = float(tt[np.argmax(slip > SLID_OUT_M)]) if (slip > SLID_OUT_M).any() else None
        rot_t = float(tt[np.argmax(rot > TWIST_DEG)]) if (rot > TWIST_DEG).any() else None
        lost = None
        fn = record["true_force"][k0:, w, :3]
        for i, f in enumerate(FINGERS):  # streaks of low force, longest-first check in time order
            start = None
            for k in range(tt.size):
                if fn[k, i] < LOST_CONTACT_N:
                    start = tt[k] if start is None else start
                    if tt[k] - start >= LOST_CONTACT_S and (lost is None or start < lost[1]):
                        lost = (f, float(start))
                        break
                else:
                    start = None
        err = record["true_force"][:, w, :3] - record["desired_force"][:, w]
        tact = record["tactile_force"][:, w, :3] - record["true_force"][:, w, :3]
        env = record["env_force"][:, w]
        hit = np.nonzero(env > 0.5)[0]
        angle = np.degrees(np.linalg.norm(rotation_vector(record["object_pose_error"][:, w, 3:6]), axis=1))
        steady = t >= t[hit[0]] + STEADY_AFTER_CONTACT_S if hit.size else np.zeros(t.size, bool)
        pe = np.abs(record["object_pose_error"][carry, w, :3])
        out.append({
            "slip": float(slip.max()), "rot": float(rot.max()), "slip_t": slip_t, "rot_t": rot_t, "lost": lost,
            "grasp": [math.sqrt(np.mean(err[grasp, i] ** 2)) for i in range(3)],
            "carry": [math.sqrt(np.mean(err[carry, i] ** 2)) for i in range(3)],
            "tactile": [math.sqrt(np.mean(tact[settled, i] ** 2)) for i in range(3)],
            "err_max": pe.max(axis=0), "fn_min": record["true_force"][carry, w, :3].min(axis=0),
            "contact": float(t[hit[0]]) if hit.size else None,
            "press": float(np.mean(env[t >= t[-1] - 1.0])), "steady": float(np.mean(angle[steady])),
        })  # fmt: skip
    return out


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _synthetic_record():
    """3 worlds, 0-40 s at 100 Hz. World 0: held (twists 3 deg in the motion, 4 mm slip); world 1:
    twists to 8 deg from 28 s (5 deg crossed at 28 + 5/8 * 4 = 30.5 s); world 2: finger 2 unloads to 0 N
    over 30.0-30.5 s (lost contact). Finger 1's grasp-force error is 0.2 N, the thumb's 0.3 N."""
    t = np.round(np.arange(0, 4001) * 0.01, 10)
    T, W = t.size, 3
    palm = np.tile([0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], (T, W, 1))
    final = np.array([3.0, 8.0, 1.0])
    ramp = np.clip((t - 28.0) / 4.0, 0.0, 1.0)
    obj = np.zeros((T, W, 7))
    for w in range(W):
        ang = np.radians(final[w]) * ramp
        obj[:, w, 3:] = [matrix_to_quat(_rz(a)) for a in ang]
        obj[:, w, :3] = [0.4, 0.0, 0.9]
        obj[:, w, 0] += 0.004 * ramp
    obj[t < 5.0, :, 0] += 0.05  # before the grasp is established (11 s) the object moves: not counted
    des = np.tile([5.0, 5.0, 10.0], (T, W, 1))
    true = np.concatenate([des + 0.0, np.zeros((T, W, 1))], axis=2)
    true[:, :, 0] += 0.2 * ((t >= 15) & (t <= 24))[:, None]
    true[:, :, 2] -= 0.3 * ((t >= 19) & (t <= 24))[:, None]
    true[:, :, 1] += 0.5 * np.sin(t)[:, None] * (t > 24)[:, None]
    true[(t >= 30.0) & (t <= 30.5), 2, 1] = 0.0
    tact = true + 0.1 * np.cos(3 * t)[:, None, None]
    err = np.zeros((T, W, 6))
    err[:, :, 1] = 0.002 * np.sin(t)[:, None] * np.arange(1, W + 1)[None]
    err[:, :, 0] = -0.005 * ramp[:, None]
    err[:, :, 2] = 0.001
    contact = np.array([32.0, 32.5, 33.0])
    env = np.where(t[:, None] >= contact[None], 10.0 + 0.1 * np.arange(W)[None], 0.0)
    half = np.radians(1.5) / 2
    err[:, :, 3:6] = np.where((t[:, None] >= contact[None])[..., None], [0.0, math.sin(half), 0.0], 0.0)
    return {"time": t, "palm_pose": palm, "object_pose": obj, "true_force": true, "tactile_force": tact,
            "desired_force": des, "object_pose_error": err, "env_force": env}  # fmt: skip


def _accumulate(record, cfg, splits=(0, 777, 1500, 1501, 2600, 4001)):
    acc = SummaryAccumulator(cfg, record["object_pose"].shape[1])
    for a, b in zip(splits[:-1], splits[1:]):
        acc({k: v[a:b] for k, v in record.items()})
    return acc


def test_accumulator_equals_whole_record_reference_with_known_values():
    cfg = ExperimentCfg()
    rec = _synthetic_record()
    s = _accumulate(rec, cfg).summary(np.zeros(3, bool), 10.0, {})
    ref = reference_summary_worlds(rec, cfg)
    for w, (got, r) in enumerate(zip(s["worlds"], ref)):
        assert got["object_slip_m"] == pytest.approx(r["slip"], rel=1e-9)
        assert got["object_twist_deg_max"] == pytest.approx(r["rot"], rel=1e-9)
        for i, f in enumerate(FINGERS):
            assert got["grasp_force_rms_error_n"][f] == pytest.approx(r["grasp"][i], rel=1e-9)
            assert got["carry_force_rms_error_n"][f] == pytest.approx(r["carry"][i], rel=1e-9)
            assert got["tactile_estimate_rms_error_n"][f] == pytest.approx(r["tactile"][i], rel=1e-9)
            assert got["min_normal_force_motion_n"][f] == pytest.approx(r["fn_min"][i], rel=1e-9)
        for i, k in enumerate(("x", "y", "z")):
            assert got[f"{k}_error_max_m"] == pytest.approx(r["err_max"][i], rel=1e-9)
        assert got["table_contact_time_s"] == pytest.approx(r["contact"])
        assert got["table_press_force_n"] == pytest.approx(r["press"], rel=1e-9)
        assert got["steady_orientation_error_deg"] == pytest.approx(r["steady"], rel=1e-9)
        assert got["lost_contact"]["time_s"] == (r["lost"][1] if r["lost"] else None)
    w0, w1, w2 = s["worlds"]
    # known values: twist 3 / 8 / 1 deg, slip 4 mm (the 5 cm move before 11 s is not counted)
    assert [w["object_twist_deg_max"] for w in s["worlds"]] == pytest.approx([3.0, 8.0, 1.0], abs=1e-6)
    assert w0["object_slip_m"] == pytest.approx(0.004, abs=1e-9)
    assert w0["grasp_force_rms_error_n"] == pytest.approx({"finger1": 0.2, "finger2": 0.0, "thumb": 0.3}, abs=1e-12)
    assert w0["min_normal_force_motion_n"]["finger2"] == pytest.approx(5.0 - 0.5 * max(-math.sin(x) for x in np.arange(2401, 4001) * 0.01), rel=1e-9)
    assert w2["min_normal_force_motion_n"]["finger2"] == 0.0
    assert w0["table_contact_time_s"] == 32.0 and w2["table_contact_time_s"] == 33.0
    assert w0["steady_orientation_error_deg"] == pytest.approx(1.5, rel=1e-9)
    assert w0["y_error_max_m"] == pytest.approx(0.002 * max(abs(math.sin(x)) for x in np.arange(2401, 4001) * 0.01), rel=1e-9)
    # the outcomes and the verdict lines
    assert (w0["held"], w0["dropped"], w0["twisted"], w0["verdict"]) == (True, False, False, "held")
    assert (w1["held"], w1["dropped"], w1["twisted"]) == (False, False, True)
    assert w1["verdict"] == "not held: twisted: 8.0 deg > 5 deg at 30.5 s"
    assert (w2["held"], w2["dropped"], w2["twisted"]) == (False, True, False)
    assert w2["lost_contact"] == {"pad": "finger2", "time_s": 30.0}
    assert w2["verdict"].startswith("not held: dropped: finger2 lost contact") and "at 30.0 s" in w2["verdict"]
    assert (s["held"], s["dropped_count"], s["twisted_count"]) == (False, 1, 1)
    assert s["aggregate"]["held_fraction"] == pytest.approx(1 / 3)
    assert s["verdict"].startswith("not held in 2 of 3 worlds; first world 1: twisted")


def test_a_short_unload_is_not_a_drop_and_a_run_before_the_grasp_is_not_judged():
    cfg = ExperimentCfg()
    rec = _synthetic_record()
    rec["true_force"][(rec["time"] >= 30.0) & (rec["time"] <= 30.5), 2, 1] = 5.0
    rec["true_force"][(rec["time"] >= 30.0) & (rec["time"] <= 30.05), 2, 1] = 0.0  # 0.05 s < LOST_CONTACT_S
    s = _accumulate(rec, cfg).summary(np.zeros(3, bool), 1.0, {})
    assert s["worlds"][2]["held"] is True and s["worlds"][2]["lost_contact"] == {"pad": None, "time_s": None}
    short = {k: v[:101] for k, v in rec.items()}  # 0-1 s
    s = _accumulate(short, ExperimentCfg(duration=1.0), splits=(0, 50, 101)).summary(np.zeros(3, bool), 1.0, {})
    assert all(w["held"] is None for w in s["worlds"]) and s["held"] is None
    assert s["worlds"][0]["held_reason"] == "run ended at 1 s, before the grasp is established at 11 s"
    assert s["null_reasons"]["held"] == s["worlds"][0]["held_reason"]
    d = _accumulate(rec, cfg).summary(np.array([False, True, False]), 1.0, {})
    assert d["worlds"][1]["held"] is False and d["worlds"][1]["verdict"].startswith("not held: diverged")
