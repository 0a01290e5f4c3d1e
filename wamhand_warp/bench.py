"""Throughput benchmark of the bare scene (grasp at rest): env-steps per second per world count.

Each configuration is built once, warmed up, then timed ``repeats`` times over ``steps`` steps; the
median is reported with the spread. A plain MuJoCo C ``mj_step`` loop on the same MJCF runs in the
same process as a baseline, so numbers from a shared, noisy machine can be compared run to run.
"""

from __future__ import annotations

import os
import statistics
import time


def _time_steps(fn, steps: int, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        out.append(time.perf_counter() - t0)
    return out


def mujoco_baseline(steps: int, repeats: int) -> float:
    """env-steps/s of plain ``mj_step`` on the MuJoCo model Newton compiled for one world (same MJCF,
    options, contacts and no-slip as the engine; no Newton, no servos, no sensors)."""
    import mujoco

    from wamhand_warp.engine import NewtonEngine
    from wamhand_warp.scene import SceneCfg, SimCfg

    engine = NewtonEngine(SceneCfg(), SimCfg())
    m = engine.solver.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = engine.solver.mj_data.qpos
    mujoco.mj_forward(m, d)
    # no servo: the arm sags under gravity, damped by the joints; the grasp is held by the initial squeeze
    times = _time_steps(lambda: mujoco.mj_step(m, d), steps, repeats)
    return steps / statistics.median(times)


def run_bench(counts, *, steps: int, repeats: int, device: str, solver: str, echo=print) -> list[dict]:
    from wamhand_warp.scene import SceneCfg, SimCfg
    from wamhand_warp.simulation import RunCfg, Simulation

    echo(f"machine: {os.cpu_count()} logical cores; device {device}; {steps} steps x {repeats} repeats, median")
    base = mujoco_baseline(steps * 5, repeats)
    echo(f"baseline MuJoCo C mj_step, same scene, 1 world: {base:,.0f} env-steps/s")
    rows = []
    for n in counts:
        cfg = RunCfg(scene=SceneCfg(), sim=SimCfg(world_count=n, device=device, solver=solver))
        t0 = time.perf_counter()
        sim = Simulation(cfg)
        build = time.perf_counter() - t0
        for _ in range(20):
            sim.step()
        times = _time_steps(sim.step, steps, repeats)
        med = statistics.median(times)
        rate = n * steps / med
        spread = (n * steps / max(times), n * steps / min(times))
        row = {"world_count": n, "solver": cfg.sim.resolved_solver(), "build_s": build, "env_steps_per_s": rate}
        rows.append(row)
        echo(
            f"N={n:5d}  {row['solver']:12s} build {build:6.1f} s   {rate:9,.0f} env-steps/s "
            f"(range {spread[0]:,.0f}-{spread[1]:,.0f})   {1000 * med / steps:7.2f} ms/step"
        )
    return rows
