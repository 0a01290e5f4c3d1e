"""Cross-checks of the grasp margin against the simulator: breakaway torque vs the analytic capacity.

Fixture (:func:`breakaway_fixture`), run through the production loop
(:class:`~wamhand_warp.runtime.rollout.Rollout`: engine -> sensors -> controller -> servos): the bare
scene's 3-pad grasp with the :class:`~wamhand_warp.control.controller.ArmHandController` regulating
5 / 5 / 10 N, the wrist held (impedance input gated off), no pushes, gravity on. After ``settle_s``
the :class:`~wamhand_warp.control.margin.GraspMargin` block predicts, from the controller's sensed
state only, the breakaway torque about each grasp axis from the load it carries then (the object's
weight); then a slow torque ramp about that axis (world ``k`` ramps about axis ``axes[k]``, all in one
batch) is applied to the object until it slips.
The measured breakaway is the applied torque at the onset of sliding: the object's rotation in the
palm about the ramp axis (engine truth, for the measurement only) first turns faster than
``slip_rate_deg_s`` (over ``rate_window_s``); that is taken back to the last sample before it at which
the rate was below ``onset_factor`` times its pre-sliding rate (the median over ``trend_s``, ending
``trend_s`` before the detection), i.e. where the rotation left its stick trend.

Measured on the default grasp (with the spread coupling of ``robot.SPREAD_COUPLING_SOLREF``): below
the onset the object turns at a steady 0.25-0.34 deg/s about the grasp axis (from ~25 % of the
breakaway, once the thumb's torsion is used up; the finger servos' compliance), and about the normal
axis at 0.8 deg/s after one pad's torsion saturates (near 55 %). About the grasp axis the first pad to
slide is finger 1, which carries the couple plus its share of the weight (4.0 N of its 0.8 x 5.0 N
while finger 2 is at 62 % and the thumb at 18 %), at 92 % of the analytic capacity computed with the
sensed normals (86 % with the margin's opposed-faces normals, whose load is free of the normals' tilt;
the capacity assumes the best distribution among the pads, which the 1 deg turn of the breakaway task
reaches within 5 %). What follows the onset depends on impratio: at 10 the soft
friction lets finger 1 slide at 0.5-0.9 deg/s while the torque grows by another 10 % before the gross
slip, at 1000 the gross slip follows at once; the earlier detection (> 2.5 deg/s, back to < 1.2) read
that phase and gave 0.185 vs 0.173 N m (6.6 %). The onset is the same at impratio 10 / 100 / 1000 and dt
0.5 ms within 1.5 % (grasp axis 0.8 %; noslip 1e-12: 1.7 / 0.9 %). Torque holds batched over worlds (``hold_fraction`` may be an
array) confirm it: held 2 s, impratio 10 and 1000 both hold 0.167 N m with < 0.002 deg/s of creep.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from wamhand_warp.tools.checks import CheckResult, _result

def _quat_matrix(q):
    from wamhand_warp.spatial import quat_to_matrix

    return quat_to_matrix(np.asarray(q, dtype=np.float64))


__all__ = ["breakaway_fixture", "check_breakaway", "check_solver_independence"]

AXIS_LABELS = ("grasp axis", "finger-separation axis", "their normal")


class _TorqueRamp:
    """Input stage: a pure torque ``rate_k (t - t0) axis_k`` on world ``k``'s object from ``t0`` on."""

    def __init__(self, push, dt: float, t0: float):
        self.push = push
        self.view = push.numpy()  # host memory on the CPU
        self.dt, self.t0 = float(dt), float(t0)
        self.rate = np.zeros(push.shape[0])
        self.hold = np.full(push.shape[0], np.inf)  # the torque stops growing here
        self.axis = np.zeros((push.shape[0], 3))

    def begin_block(self, k0, times) -> None:
        pass

    def before_step(self, k: int, row: int) -> None:
        t = (k + 1) * self.dt
        if t <= self.t0:
            return
        tau = np.minimum(self.rate * (t - self.t0), self.hold)
        self.view[:, 3:6] = (tau[:, None] * self.axis).astype(np.float32)
        if not self.push.device.is_cpu:
            self.push.assign(self.view)


def breakaway_fixture(axes=(0, 1, 2), sign: float = 1.0, sim=None, scene=None, settle_s: float = 1.5,
                      ramp_s: float = 3.0, overshoot: float = 1.5, slip_rate_deg_s: float = 2.5,
                      rate_window_s: float = 0.02, hold_fraction=None, onset_rate_deg_s: float = 0.0,
                      onset_factor: float = 1.3, trend_s: float = 0.5) -> dict:
    """Run the fixture; world ``k`` ramps about grasp axis ``axes[k]`` (0 grasp, 1 finger separation,
    2 their normal) in direction ``sign``. ``hold_fraction``: stop the ramp at this fraction of the
    predicted breakaway and hold the torque (a creep test: ``creep_deg_s``, the rotation rate over the
    last second, is returned too).

    Returns a dict of (world_count,) arrays: ``predicted`` breakaway [N m] (GraspMargin, sensed state at
    ``settle_s``), ``measured`` [N m] (NaN if it did not slip), ``capacity`` (pure, no preload) [N m],
    ``margin`` at ``settle_s``, and ``time``, ``angle_deg`` (T, W) of the rotation in the palm.
    """

    from wamhand_warp.control.controller import ArmHandController, ControllerCfg, DesiredWrist
    from wamhand_warp.control.margin import GraspMargin
    from wamhand_warp.model.scene import SceneCfg, SimCfg
    from wamhand_warp.runtime.rollout import BlockRecorder, Event, Rollout
    from wamhand_warp.tasks.bare_scene import RunCfg, Simulation, object_in_palm

    axes = tuple(int(a) for a in axes)
    w = len(axes)
    sim_cfg = dataclasses.replace(sim or SimCfg(), world_count=w)
    scene = scene or SceneCfg()
    run = Simulation(RunCfg(scene=scene, sim=sim_cfg, duration=settle_s + ramp_s))
    eng, ini = run.engine, run.engine.init
    dev = sim_cfg.device
    ctl = ArmHandController(ControllerCfg(), w, device=dev, initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q,
                            initial_hand_q_ref=ini.hand_q_ref)
    ctl.set_world_param("impedance.selection", np.zeros((w, 6)))  # the wrist holds its pose
    desired = DesiredWrist.hold(w, ini.palm_pose, dev)
    run.servos.bind(eng.signals, ctl.arm_q_ref, ctl.arm_qd_ref, ctl.hand_q_ref)
    push = eng.inputs.handle_wrench  # the engine reads the wrench on the object from here every step
    push.zero_()
    margin = GraspMargin(w, mu=scene.friction, device=dev)
    ramp = _TorqueRamp(push, eng.dt, settle_s)
    out: dict = {}

    def start_ramp() -> None:
        margin.step(ctl)
        br = margin.step_breakaway(ctl).numpy()
        col = [2 * a + (0 if sign > 0 else 1) for a in axes]
        out["predicted"] = br[np.arange(w), col].astype(np.float64)
        out["capacity"] = margin.capacity.numpy()[np.arange(w), list(axes)].astype(np.float64)
        out["margin"] = margin.margin.numpy().astype(np.float64)
        frame = margin.frame.numpy().astype(np.float64)
        ramp.axis[:] = sign * frame[np.arange(w), :, list(axes)]
        ramp.rate[:] = overshoot * np.abs(out["predicted"]) / ramp_s
        if hold_fraction is not None:
            ramp.hold[:] = hold_fraction * np.abs(out["predicted"])

    s = eng.signals
    rec = BlockRecorder({"object_pose": s.object_pose, "palm_pose": s.palm_pose}, 2)
    loop = Rollout(eng, run.sensors, run.servos, ctl, desired=desired, inputs=[ramp],
                   events=[Event(settle_s, start_ramp, "ramp")], recorders=[rec])  # fmt: skip
    loop.run(int(round((settle_s + ramp_s) / eng.dt)))
    r = rec.result()
    t = r["time"]
    _, rot = object_in_palm(r["palm_pose"], r["object_pose"])
    k0 = int(np.searchsorted(t, settle_s))
    palm_r0 = _quat_matrix(r["palm_pose"][k0, :, 3:])
    rel = np.einsum("twij,wkj->twik", rot, rot[k0])  # rotation since t0, palm-frame components
    # rotation angle about the ramp axis (palm frame), from the skew part of the relative rotation
    vec = 0.5 * np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]], -1)
    axis_palm = np.einsum("wji,wj->wi", palm_r0, ramp.axis)
    angle = np.degrees(np.arcsin(np.clip(np.einsum("twi,wi->tw", vec, axis_palm), -1, 1)))
    torque = np.minimum(np.clip(t - settle_s, 0, None)[:, None] * ramp.rate[None], ramp.hold[None])
    last = t >= t[-1] - 1.0
    out["creep_deg_s"] = np.polyfit(t[last], angle[last], 1)[0] if last.sum() > 2 else np.full(w, np.nan)
    measured = np.full(w, np.nan)
    lag = max(1, int(round(rate_window_s / max(t[1] - t[0], 1e-9)))) if t.size > 1 else 1
    after = np.nonzero(t > settle_s)[0]
    dt_rec = max(t[1] - t[0], 1e-9) if t.size > 1 else 1.0
    trend_n = max(1, int(round(trend_s / dt_rec)))
    for k in range(w):
        idx = after[lag:]
        speed = (angle[idx, k] - angle[idx - lag, k]) / (t[idx] - t[idx - lag])
        hit = np.nonzero(speed > slip_rate_deg_s)[0]
        if hit.size:  # back to where the rotation left its pre-sliding trend
            h = hit[0]
            # the pre-sliding rate: the median over trend_s ending trend_s before the detection
            pre = speed[max(0, h - 2 * trend_n): max(1, h - trend_n)]
            level = max(onset_rate_deg_s, onset_factor * float(np.median(pre))) if onset_factor else onset_rate_deg_s
            calm = np.nonzero(speed[:h] < level)[0]
            j = calm[-1] if calm.size else h
            measured[k] = torque[idx[j] - lag // 2, k]  # the torque at the window's centre
    out.update(measured=measured, time=t, angle_deg=angle, axes=np.array(axes))
    return out


def check_breakaway(sim=None, out: dict | None = None) -> list[CheckResult]:
    """The breakaway task (:mod:`wamhand_warp.tasks.breakaway`) about the three sensed grasp axes: the
    torque at which the object has turned 1 deg in the hand vs the capacity the grasp margin computes at
    the sensed contacts, weight included (10 %; measured +4.5 / +0.7 / +7.0 %). ``out`` (optional)
    receives the task's results per axis as ``out["task"]``."""
    from wamhand_warp.model.scene import SimCfg
    from wamhand_warp.tasks.breakaway import BreakawayCfg, run_breakaway

    rows, results = [], {}
    labels = ("the grasp axis", "the finger-separation axis", "the normal to both")
    for name, label in zip(("grasp", "separation", "normal"), labels, strict=True):
        r = run_breakaway(BreakawayCfg(axis=name, sim=sim or SimCfg()))
        results[name] = r
        tau, cap, true_cap = float(r["breakaway_torque"][0]), float(r["capacity"][0]), float(r["true_capacity"][0])
        err = abs(tau / cap - 1.0) if math.isfinite(tau) and cap > 0 else math.inf
        rows.append(_result(
            f"breakaway_{name}_axis",
            f"breakaway task, torque ramp about {label}: the object turns 1 deg at {tau:.3f} N m vs the margin's "
            f"capacity {cap:.3f} N m at the sensed contacts (soft-finger cones, weight included; {true_cap:.3f} at the "
            f"engine's contacts)",
            err, 0.10, "rel"))  # fmt: skip
    if out is not None:
        out["task"] = results
    return rows


def check_solver_independence(axes=(0, 1, 2), base: dict | None = None) -> list[CheckResult]:
    """The breakaway under other solver settings: impratio 100 and 1000, dt 0.5 ms.

    Rows: (1) the largest relative change, over those settings and the three axes, of the measured
    breakaway from the base run (impratio 10, dt 1 ms), within 5 %; its text gives the worst distance
    from the analytic capacity too; (2) the change from dt 1 ms to 0.5 ms, within 5 %. Measured
    (onset detection): 1.5 % (the normal axis at impratio 100), the grasp axis <= 0.8 %; dt 0.08 %."""
    from wamhand_warp.model.scene import SimCfg

    base = breakaway_fixture(axes, sim=SimCfg()) if base is None else base
    runs = {label: breakaway_fixture(axes, sim=sim) for label, sim in (
        ("impratio 100", SimCfg(impratio=100.0)), ("impratio 1000", SimCfg(impratio=1000.0)),
        ("dt 0.5 ms", SimCfg(dt=0.0005)))}  # fmt: skip
    worst, where, cap_worst = 0.0, "", 0.0
    for label, r in runs.items():
        rel = np.abs(r["measured"] / base["measured"] - 1.0)
        rel = np.where(np.isfinite(rel), rel, np.inf)
        cap = np.abs(r["measured"] / r["predicted"] - 1.0)
        cap_worst = max(cap_worst, float(np.max(np.where(np.isfinite(cap), cap, np.inf))))
        if rel.max() >= worst:
            worst, where = float(rel.max()), label
    imp = runs["impratio 1000"]["measured"] / base["measured"] - 1.0
    dt = runs["dt 0.5 ms"]["measured"] / base["measured"] - 1.0
    dt_err = float(np.max(np.abs(dt))) if np.all(np.isfinite(dt)) else math.inf
    return [
        _result("breakaway_solver_independent",
                f"breakaway at impratio 100 / 1000 and dt 0.5 ms vs impratio 10, dt 1 ms, worst axis ({where}); "
                f"impratio 10 -> 1000 changes it by {np.round(100 * imp, 1).tolist()} %; worst distance from the "
                f"analytic capacity {100 * cap_worst:.1f} %",
                worst, 0.05, "rel"),
        _result("breakaway_dt_independent",
                f"breakaway torques {np.round(runs['dt 0.5 ms']['measured'], 3).tolist()} N m at dt 0.5 ms vs "
                f"{np.round(base['measured'], 3).tolist()} at 1 ms (largest relative change)",
                dt_err, 0.05, "rel"),
    ]  # fmt: skip


def table_phase_creep(sim=None, duration: float | None = None, push_enabled: bool = False,
                      settle_s: float = 1.0, controller=None) -> dict:
    """The case study (pushes off by default) run to its end; the in-hand rotation [deg] that builds up
    during the table phase, from the first table contact (engine table force > 0.5 N) to the end:
    ``creep_deg`` (final rotation relative to the grasp at contact), ``creep_max_deg`` (largest in the
    phase), ``press_creep_deg`` (largest rotation from ``settle_s`` after the contact on: the press
    without the contact transient), ``contact_time_s``, the decomposition ``load_following_deg`` (the
    rotation when the table force reaches 97 % of its final value, at ``loaded_time_s``) and
    ``constant_load_creep_deg`` (what it adds at constant load), ``table_force_n`` (last second) and the
    run's ``summary`` (engine truth: a measurement, not a control input). ``controller``: a
    ``ControllerCfg`` in place of the case study's."""
    from wamhand_warp.model.scene import SimCfg
    from wamhand_warp.tasks.bare_scene import object_in_palm
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.scenario import PushCfg, ScenarioCfg
    from wamhand_warp.tasks.case_study.study import CaseStudy

    extra = {} if controller is None else {"controller": controller}
    cfg = ExperimentCfg(sim=sim or SimCfg(), scenario=ScenarioCfg(push=PushCfg(enabled=push_enabled)), duration=duration,
                        record_rate_hz=50.0, record_scene=False, **extra)  # fmt: skip
    out = CaseStudy(cfg).run(keep="all")
    r = out["record"]
    t = r["time"]
    hit = np.nonzero(r["env_force"][:, 0] > 0.5)[0]
    if not hit.size:
        return {"creep_deg": math.nan, "creep_max_deg": math.nan, "contact_time_s": None, "summary": out["summary"]}
    _, rot = object_in_palm(r["palm_pose"][:, :1], r["object_pose"][:, :1])
    k0 = int(hit[0])

    def since(k):
        rel = np.einsum("ji,tjk->tik", rot[k, 0], rot[k:, 0])
        from wamhand_warp.spatial import rotation_angle

        return np.degrees(rotation_angle(rel))

    ang = since(k0)
    k1 = int(np.searchsorted(t, t[k0] + settle_s))  # the press itself, after the contact transient
    press = since(min(k1, t.size - 1))
    # load-following part (to where the table force stays within 3 % of its last-second mean) and
    # creep part (the rotation added after it, at constant load)
    force = r["env_force"][:, 0]
    steady = float(np.mean(force[t >= t[-1] - 1.0]))
    off = np.nonzero(np.abs(force[k0:] - steady) > 0.03 * steady)[0]
    ks = min(k0 + (int(off[-1]) + 1 if off.size else 0), t.size - 1)
    return {"creep_deg": float(ang[-1]), "creep_max_deg": float(ang.max()), "contact_time_s": float(t[k0]),
            "press_creep_deg": float(press.max()), "loaded_time_s": float(t[ks]),
            "load_following_deg": float(ang[ks - k0]), "constant_load_creep_deg": float(ang[-1] - ang[ks - k0]),
            "table_force_n": steady, "summary": out["summary"]}  # fmt: skip
