"""``wamhand bench --sweep``: a sweep's wall time against the physics floor of its env-steps, same run.

A repeat runs the sweep as a user does (``python -m wamhand_warp sweep ...`` in a fresh process,
into a temporary folder: start-up, the build of every chunk, the closed loop, the chunk files, the
table and figures), then times ``mujoco.rollout`` on the same cores stepping ``chunk`` copies of the
project's compiled model from the bench's grasp state (sim only, one physics step per call):
``floor = variants x steps / rollout rate``. The ratio is the sweep's wall over that floor; its
median over the repeats (the two interleaved, so that a shared machine's load falls on both).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

#: The sweep: object friction x object mass, 8 x 8 = 64 variants (the issue's default sweep).
SWEEP_PARAMS = ("friction=grid(0.4,1.1,8)", "object_mass=grid(0.2,0.9,8)")


def sweep_command(out: str, duration: float, params=SWEEP_PARAMS, extra=()) -> list[str]:
    """The ``wamhand sweep`` command line a repeat runs."""
    cmd = [sys.executable, "-m", "wamhand_warp", "sweep", "--out", out, "--duration", f"{duration:g}"]
    for p in params:
        cmd += ["--param", p]
    return cmd + list(extra)


def run_sweep_bench(*, duration: float = 40.0, repeats: int = 1, threads: int = 0, steps: int = 500, extra=(),
                    echo=print) -> dict:  # fmt: skip
    """Time the sweep ``repeats`` times and the rollout floor of its env-steps after each; returns the
    walls, floors and ratios (median)."""
    from wamhand_warp.engines.mujoco_c import default_thread_count
    from wamhand_warp.tools.bench import _grasp_state, rollout_rate

    nthread = threads or default_thread_count()
    variants = 1
    for p in SWEEP_PARAMS:
        variants *= int(p.rsplit(",", 1)[1].rstrip(")"))
    chunk = 64
    for i, a in enumerate(extra):
        if a == "--chunk-size":
            chunk = int(extra[i + 1])
    eng1, m, d0, tau = _grasp_state()
    dt = m.opt.timestep
    env_steps = variants * int(round(duration / dt))
    dof = np.concatenate([eng1.compiled.arm_dof, eng1.compiled.hand_dof])
    qfrc = np.zeros(m.nv)
    qfrc[dof] = tau
    eng1.close()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    echo(f"machine: {cores} cores usable; physics threads {nthread}; sweep {' x '.join(SWEEP_PARAMS)} = {variants} "
         f"variants x {duration:g} s = {env_steps:,} env-steps; chunk {min(chunk, variants)} worlds")  # fmt: skip
    walls, floors = [], []
    for k in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            cmd = sweep_command(os.path.join(tmp, "sweep"), duration, extra=extra)
            t0 = time.perf_counter()
            res = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
        if res.returncode not in (0, 1):  # 1: the sweep ran, some variants failed their outcome
            tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
            raise RuntimeError(f"sweep exited {res.returncode}: {' | '.join(tail)}")
        rate = rollout_rate(m, d0, qfrc, min(chunk, variants), nthread, steps, 3)
        floor = env_steps / rate
        walls.append(wall)
        floors.append(floor)
        echo(f"  repeat {k + 1}: sweep {wall:7.1f} s  rollout floor {floor:6.1f} s ({rate:,.0f} env-steps/s at N = "
             f"{min(chunk, variants)})  ratio {wall / floor:.2f}")  # fmt: skip
    ratios = [w / f for w, f in zip(walls, floors)]
    out = {"variants": variants, "duration": duration, "env_steps": env_steps, "command": " ".join(sweep_command("DIR", duration, extra=extra)[1:]),
           "walls": walls, "floors": floors, "ratios": ratios, "ratio": statistics.median(ratios),
           "wall": statistics.median(walls), "floor": statistics.median(floors)}  # fmt: skip
    echo(f"sweep / rollout floor: {out['ratio']:.2f} (median of {repeats}; sweep {out['wall']:.1f} s, floor {out['floor']:.1f} s)")
    return out


__all__ = ["SWEEP_PARAMS", "run_sweep_bench", "sweep_command"]
