"""``wamhand bench``: env-steps/s of what users run, against world count, with same-run baselines.

For each world count N, in one process and one sitting (the machine is shared and noisy: compare
numbers of one run only):

* **baseline** (once): single-core ``mj_step`` of Newton's compiled MuJoCo model of one world, from
  a grasp state (300 ms into the grasp phase), joint torques held at the grasp's servo torques;
* **rollout**: ``mujoco.rollout.Rollout(nthread=T)`` stepping N copies of that model one physics
  step per call, state fed back (sim only, the same torques), T = the engine's thread count;
* **sim**: the ``mujoco_c`` engine's step alone (N worlds, the same torques);
* **closed**: the closed loop of the case study (grasp phase: fingertips on the object, the squeezed
  start ``scenario.grasp.closing=False``; records at 100 Hz): input stages,
  joint servos, engine, sensors, controller, recorder, with the time share of each stage;
* **fallback** (mode ``fallback``): the C-free fallback engine ``mujoco_rollout`` (no native library:
  ``mujoco.rollout`` over the same threads, the seam from MuJoCo sensors and Warp kernels), sim only
  (``fallback_sim``) and closed loop (``fallback_closed``), beside the ``mujoco_c`` sim and the bare
  ``rollout`` row of the same run; the two engines' sim repeats alternate (A B A B ...) and their ratio
  is the median of the pairs (``fallback_sim_ratio``), so a shared machine's load falls on both alike.

* **run loop** (N = 1): the default run's loop (:func:`run_loop_rate`), beside the closed loop.

Each figure is the median of ``repeats`` timed runs of ``steps`` steps after a warm-up. Outside mode
``fallback`` the rows of one N take turns (rollout, sim, closed, run loop; ``repeats`` times), and
closed/rollout and run loop/closed are the medians of each turn's own ratio, so that a shared
machine's load falls on all of them alike.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np


def _grasp_phase_scenario():
    from wamhand_warp.tasks.case_study.scenario import GraspPhaseCfg, ScenarioCfg

    return ScenarioCfg(grasp=GraspPhaseCfg(closing=False))


def _median_rate(fn, n_worlds: int, steps: int, repeats: int) -> tuple[float, list[float]]:
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        rates.append(n_worlds * steps / (time.perf_counter() - t0))
    return statistics.median(rates), rates


def _grasp_state(warm_steps: int = 300):
    """A one-world engine after ``warm_steps`` of the closed loop (grasp established): its model,
    data and the servo torques of that moment."""
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.study import CaseStudy

    case = CaseStudy(ExperimentCfg(duration=warm_steps * 1e-3, record_scene=False, record_rate_hz=100.0,
                                   scenario=_grasp_phase_scenario()))  # fmt: skip
    case.run()
    eng = case.engine
    return eng, eng.models[0], eng.datas[0], case.servos.tau.numpy()[0].copy()


def _sim_engine(engine_cls, n, nthread, d0, tau):
    """An engine of N worlds at the grasp state, the grasp's servo torques bound."""
    from wamhand_warp.model.scene import SceneCfg, SimCfg

    eng = engine_cls(SceneCfg(), SimCfg(world_count=n, threads=nthread))
    for k in range(n):
        d = eng.datas[k]
        d.time = d0.time
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = d0.qpos, d0.qvel, d0.qacc_warmstart
    if hasattr(eng, "sync_from_datas"):  # mujoco_rollout steps its own state rows
        eng.sync_from_datas()
    eng.inputs.servo_torque.assign(np.tile(tau, (n, 1)).astype(np.float32))
    return eng


def _sim_rates(engine_classes, n, nthread, d0, tau, steps, repeats) -> list[list[float]]:
    """Env-steps/s of each engine's step alone (N worlds from the grasp state, the same torques): one
    list of ``repeats`` rates per engine, the engines' repeats interleaved (A B A B ...) so that the
    load of a shared machine falls on all of them alike."""
    engines = [_sim_engine(cls, n, nthread, d0, tau) for cls in engine_classes]
    for eng in engines:
        for _ in range(10):
            eng.step()
    rates = [[] for _ in engines]
    for _ in range(repeats):
        for eng, out in zip(engines, rates):
            t0 = time.perf_counter()
            for _ in range(steps):
                eng.step()
            out.append(n * steps / (time.perf_counter() - t0))
    for eng in engines:
        eng.close()
    return rates


def _closed_rates(n, nthread, steps, repeats, solver) -> dict:
    """Median env-steps/s of the case study's closed loop (grasp phase), its range and stage shares."""
    from wamhand_warp.model.scene import SimCfg
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.study import CaseStudy

    rates, shares = [], []
    for _ in range(repeats):
        cfg = ExperimentCfg(duration=(steps + 20) * 1e-3, record_scene=False, record_rate_hz=100.0,
                            sim=SimCfg(world_count=n, threads=nthread, solver=solver), scenario=_grasp_phase_scenario())  # fmt: skip
        case = CaseStudy(cfg)
        loop = case.make_rollout([case.recorder(10, False)])
        loop.run(20)  # warm-up: first-use graph capture of every stage
        out = loop.run(steps, profile=True)
        rates.append(n * steps / out["wall_time_s"])
        shares.append({k: v / out["wall_time_s"] for k, v in out["stage_s"].items()})
        case.engine.close()
    return {"closed": statistics.median(rates), "closed_range": (min(rates), max(rates)),
            "stage_share": {k: statistics.median(s[k] for s in shares) for k in shares[0]}}  # fmt: skip


def rollout_rate(m, d0, qfrc, n: int, nthread: int, steps: int, repeats: int) -> float:
    """Median env-steps/s of ``mujoco.rollout`` stepping N copies of ``m`` from ``d0``, one physics step
    per call, state fed back, joint forces ``qfrc`` (sim only), on ``min(nthread, n)`` threads."""
    import mujoco
    from mujoco import rollout as mj_rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d0, state0, spec)
    models = [m] * n
    datas = [mujoco.MjData(m) for _ in range(min(nthread, n))]
    control = np.tile(qfrc, (n, 1, 1))
    with mj_rollout.Rollout(nthread=min(nthread, n)) as r:
        st = np.tile(state0, (n, 1))

        def roll(k, st=st, r=r):
            s = st
            for _ in range(k):
                out, _ = r.rollout(models, datas, s, control, control_spec=mujoco.mjtState.mjSTATE_QFRC_APPLIED, nstep=1)
                s = out[:, -1, :]

        roll(10)
        return _median_rate(roll, n, steps, repeats)[0]


def run_loop_rate(repeats: int, duration: float | None = None, warm: bool = True) -> list[float]:
    """Env-steps/s of the default run's loop at N = 1 (``wamhand run``'s case study, its 500 Hz record
    with the scene, the summary accumulated and the time series streamed to ``timeseries.h5`` in a
    temporary folder as the run does; no output workers), one figure per repeat, after one warm-up
    (``warm``)."""
    import tempfile
    from pathlib import Path

    from wamhand_warp.io.timeseries import TimeseriesWriter
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.study import CaseStudy
    from wamhand_warp.tasks.case_study.task import TASK

    rates = []
    kw = {} if duration is None else {"duration": duration}
    for k in range(repeats + 1):
        case = CaseStudy(ExperimentCfg(**kw))
        with tempfile.TemporaryDirectory() as tmp, TimeseriesWriter(Path(tmp) / "timeseries.h5", layout=TASK.layout()) as ts:
            out = case.run(sink=ts.append_block)
        case.engine.close()
        if k > 0:  # the first: the warm-up
            rates.append(out["summary"]["env_steps_per_s"])
    return rates


def _interleaved(n, nthread, m, d0, qfrc, tau, steps, repeats, modes, native, with_run_loop) -> dict:
    """rollout, sim, closed loop (and at N = 1 the run loop), one repeat of each in turn ``repeats``
    times, so that a shared machine's load falls on all alike: medians of each, and the ratios
    closed/rollout and run loop/closed as medians of the repeats' own ratios."""
    from wamhand_warp.engines.mujoco_c import MujocoBatchEngine

    eng = None
    if "sim" in modes and native:
        eng = _sim_engine(MujocoBatchEngine, n, nthread, d0, tau)
        for _ in range(10):
            eng.step()
    if with_run_loop and "closed" in modes:
        run_loop_rate(0)  # its warm-up
    got: dict[str, list] = {"rollout": [], "sim": [], "closed": [], "run_loop": [], "shares": []}
    for _ in range(repeats):
        got["rollout"].append(rollout_rate(m, d0, qfrc, n, nthread, steps, 1))
        if eng is not None:
            t0 = time.perf_counter()
            for _ in range(steps):
                eng.step()
            got["sim"].append(n * steps / (time.perf_counter() - t0))
        if "closed" in modes:
            c = _closed_rates(n, nthread, steps, 1, "auto")
            got["closed"].append(c["closed"])
            got["shares"].append(c["stage_share"])
            if with_run_loop:
                got["run_loop"].append(run_loop_rate(1, warm=False)[0])
    if eng is not None:
        eng.close()
    med = statistics.median
    out = {"rollout": med(got["rollout"])}
    if got["sim"]:
        out["sim"] = med(got["sim"])
    if got["closed"]:
        out.update({"closed": med(got["closed"]), "closed_range": (min(got["closed"]), max(got["closed"])),
                    "stage_share": {k: med(s[k] for s in got["shares"]) for k in got["shares"][0]},
                    "closed_over_rollout": med(c / r for c, r in zip(got["closed"], got["rollout"]))})  # fmt: skip
    if got["run_loop"]:
        out["run_loop"] = med(got["run_loop"])
        out["run_loop_over_closed"] = med(r / c for r, c in zip(got["run_loop"], got["closed"]))
    return out


def run_bench(counts, *, steps: int = 500, repeats: int = 3, threads: int = 0, modes=("sim", "closed"),
              echo=print, run_loop: bool = True) -> dict:  # fmt: skip
    """Run the benchmark; returns ``{"machine", "baseline", "rows"}`` (rows: one per N)."""
    import mujoco

    from wamhand_warp.engines.mjbatch import native_available
    from wamhand_warp.engines.mujoco_c import MujocoBatchEngine, default_thread_count

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    nthread = threads or default_thread_count()
    echo(f"machine: {cores} cores usable ({os.cpu_count()} logical); physics threads {nthread}; "
         f"{steps} steps x {repeats} repeats, median")  # fmt: skip
    eng1, m, d0, tau = _grasp_state()
    dof = np.concatenate([eng1.compiled.arm_dof, eng1.compiled.hand_dof])
    qfrc = np.zeros(m.nv)
    qfrc[dof] = tau

    d = mujoco.MjData(m)

    def baseline(n):
        mujoco.mj_copyData(d, m, d0)
        d.qfrc_applied[:] = qfrc
        for _ in range(n):
            mujoco.mj_step(m, d)

    base, _ = _median_rate(baseline, 1, steps * 4, repeats)
    echo(f"baseline: mj_step, one world, one core: {base:,.0f} env-steps/s")
    rows = []
    for n in counts:
        row = {"world_count": n, "threads": min(nthread, n)}
        native = native_available()
        if "fallback" not in modes:
            row.update(_interleaved(n, nthread, m, d0, qfrc, tau, steps, repeats, modes, native, run_loop and n == 1))
        else:
            row["rollout"] = rollout_rate(m, d0, qfrc, n, nthread, steps, repeats)
        if "fallback" in modes:
            # the fallback's sim beside mujoco_c's, repeats interleaved; ratios: medians of the pairs
            from wamhand_warp.engines.mujoco_rollout import MujocoRolloutEngine

            classes = [MujocoBatchEngine, MujocoRolloutEngine] if native and "sim" in modes else [MujocoRolloutEngine]
            rates = _sim_rates(classes, n, nthread, d0, tau, steps, repeats)
            row["fallback_sim"] = statistics.median(rates[-1])
            if len(rates) == 2:
                row["sim"] = statistics.median(rates[0])
                row["fallback_sim_ratio"] = statistics.median(f / c for f, c in zip(rates[1], rates[0]))
            fb = _closed_rates(n, nthread, steps, repeats, "mujoco_rollout")
            row["fallback_closed"] = fb["closed"]
            row["fallback_closed_range"] = fb["closed_range"]
        if "fallback" in modes and "closed" in modes:
            row.update(_closed_rates(n, nthread, steps, repeats, "auto"))
        if "closed_over_rollout" not in row:
            row["closed_over_rollout"] = row.get("closed", float("nan")) / row["rollout"]
        rows.append(row)
        share = row.get("stage_share", {})
        if "fallback" in modes:
            echo(f"N={n:4d}  fallback mujoco_rollout: sim {row['fallback_sim']:9,.0f}  closed {row['fallback_closed']:9,.0f} "
                 f"env-steps/s  sim/baseline {row['fallback_sim'] / base:.2f}  sim/mujoco_c sim "
                 f"{row.get('fallback_sim_ratio', float('nan')):.2f} (median of the interleaved pairs)")  # fmt: skip
        echo(
            f"N={n:4d}  rollout {row['rollout']:9,.0f}  sim {row.get('sim', float('nan')):9,.0f}  "
            f"closed {row.get('closed', float('nan')):9,.0f} env-steps/s  closed/rollout {row['closed_over_rollout']:.2f} (paired)  "
            f"closed/baseline {row.get('closed', float('nan')) / base:.2f}  "
            + " ".join(f"{k} {100 * v:.0f}%" for k, v in share.items())
        )
        if "run_loop" in row:
            echo(f"N=   1  default run's loop {row['run_loop']:9,.0f} env-steps/s  run loop / closed {row['run_loop_over_closed']:.2f} "
                 f"(wamhand run's 40 s case study, 500 Hz record with the scene, timeseries.h5 streamed)")  # fmt: skip
    eng1.close()
    return {"machine": {"cores": cores, "threads": nthread}, "baseline": base, "rows": rows, "steps": steps, "repeats": repeats}


def write_report(result: dict, out_dir) -> list:
    """``bench.md`` (a table) and ``bench.png`` (env-steps/s against N) in ``out_dir``."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows, base = result["rows"], result["baseline"]
    lines = [
        f"Machine: {result['machine']['cores']} cores, physics threads {result['machine']['threads']}; "
        f"median of {result['repeats']} x {result['steps']} steps. Baseline single-core mj_step: {base:,.0f} env-steps/s.",
        "",
        "| N | rollout (sim only) | mujoco_c sim only | closed loop | closed / rollout | closed / baseline | stage shares of the closed loop |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        share = ", ".join(f"{k} {100 * v:.0f} %" for k, v in r.get("stage_share", {}).items())
        lines.append(
            f"| {r['world_count']} | {r['rollout']:,.0f} | {r.get('sim', float('nan')):,.0f} | {r.get('closed', float('nan')):,.0f} "
            f"| {r['closed_over_rollout']:.2f} | {r.get('closed', float('nan')) / base:.2f} | {share} |"
        )
    for r in rows:
        if "run_loop" in r:
            lines += ["", f"Default run's loop at N = 1 (`wamhand run`'s 40 s case study, 500 Hz record with the scene, "
                          f"timeseries.h5 streamed): {r['run_loop']:,.0f} env-steps/s = {r['run_loop_over_closed']:.2f} x the closed loop at N = 1."]  # fmt: skip
    if any("fallback_sim" in r for r in rows):
        lines += ["", "C-free fallback engine `mujoco_rollout` (mujoco.rollout + seam sensors, the same threads):", "",
                  "| N | fallback sim only | fallback closed loop (min-max) | sim / baseline | sim / mujoco_c sim (paired) |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for r in rows:
            if "fallback_sim" in r:
                lo, hi = r.get("fallback_closed_range", (float("nan"),) * 2)
                lines.append(f"| {r['world_count']} | {r['fallback_sim']:,.0f} | {r['fallback_closed']:,.0f} ({lo:,.0f}-{hi:,.0f}) "
                             f"| {r['fallback_sim'] / base:.2f} | {r.get('fallback_sim_ratio', float('nan')):.2f} |")  # fmt: skip
    (out / "bench.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    n = [r["world_count"] for r in rows]
    for key, label in (("rollout", "mujoco.rollout, sim only"), ("sim", "mujoco_c engine, sim only"), ("closed", "closed loop"),
                       ("fallback_sim", "mujoco_rollout fallback, sim only"), ("fallback_closed", "mujoco_rollout fallback, closed loop")):  # fmt: skip
        if not any(key in r for r in rows):
            continue
        ax.plot(n, [r.get(key, np.nan) for r in rows], "o-", label=label)
    ax.axhline(base, color="k", ls="--", lw=1, label="mj_step, 1 core")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("world count N")
    ax.set_ylabel("env-steps / s")
    ax.set_title(f"throughput ({result['machine']['cores']} cores)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "bench.png", dpi=120)
    plt.close(fig)
    return [out / "bench.md", out / "bench.png"]


__all__ = ["run_bench", "write_report"]

