"""Stage shares of the closed loop over a whole case study (default 40 s), any world count.

    python benchmarks/bench_case_study.py [world_count] [duration_s]

Prints wall time, env-steps/s and the share of each loop stage (inputs, servos, engine, sensors,
controller, record), timed with Rollout.run(profile=True) (events included), and the same-run
single-core mj_step baseline of the same model (grasp state, as ``wamhand bench``).
"""

import sys
import time

from wamhand_warp.tasks.case_study.study import CaseStudy

from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.model.scene import SimCfg


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    duration = float(sys.argv[2]) if len(sys.argv) > 2 else 40.0
    cfg = ExperimentCfg(duration=duration, record_scene=n <= 4, record_rate_hz=500.0 if n == 1 else 100.0,
                        sim=SimCfg(world_count=n))  # fmt: skip
    t0 = time.perf_counter()
    case = CaseStudy(cfg)
    build = time.perf_counter() - t0
    every = max(1, round(1.0 / (cfg.record_rate_hz * cfg.sim.dt)))
    loop = case.make_rollout([case.recorder(every, cfg.record_scene and n <= 4)])
    steps = round(duration / cfg.sim.dt)
    out = loop.run(steps, profile=True)
    wall = out["wall_time_s"]
    print(f"N={n} duration {duration} s: build {build:.1f} s, loop {wall:.2f} s, {n * steps / wall:,.0f} env-steps/s")
    for k, v in out["stage_s"].items():
        print(f"  {k:10s} {v:7.3f} s  {100 * v / wall:5.1f} %")
    import mujoco
    import numpy as np

    from wamhand_warp.tools.bench import _grasp_state

    eng1, m, d0, tau = _grasp_state()
    dof = np.concatenate([eng1.compiled.arm_dof, eng1.compiled.hand_dof])
    d = mujoco.MjData(m)
    rates = []
    for _ in range(3):
        mujoco.mj_copyData(d, m, d0)
        d.qfrc_applied[dof] = tau
        t0 = time.perf_counter()
        for _ in range(2000):
            mujoco.mj_step(m, d)
        rates.append(2000 / (time.perf_counter() - t0))
    base = sorted(rates)[1]
    print(f"same-run baseline mj_step, one world, one core: {base:,.0f} env-steps/s; "
          f"closed loop / baseline = {n * steps / wall / base:.2f}")


if __name__ == "__main__":
    main()
