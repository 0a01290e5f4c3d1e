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
    """env-steps/s of MuJoCo C stepping the same scene MJCF (no Newton, no sensors)."""
    import mujoco

    from wamhand_warp.scene import SceneCfg, initial_configuration, scene_mjcf

    cfg = SceneCfg()
    m = mujoco.MjModel.from_xml_string(scene_mjcf(cfg))
    m.opt.timestep = 0.001
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    m.opt.impratio = 10.0
    m.opt.noslip_iterations = 5
    d = mujoco.MjData(m)
    init = initial_configuration(cfg)
    d.qpos[:7] = init.arm_q
    d.qpos[7:15] = init.hand_q
    from wamhand_warp.mjcf import _quat_wxyz

    d.qpos[15:18] = init.object_pose[:3, 3]
    d.qpos[18:22] = _quat_wxyz(init.object_pose[:3, :3])
    mujoco.mj_forward(m, d)
    # the baseline has no servo: hold the pose with MuJoCo's own joint damping and gravity only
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
