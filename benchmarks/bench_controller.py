"""Cost of one controller tick (all kernels, all worlds) against one simulation step, same run.

Usage: python benchmarks/bench_controller.py [world_count] [repeats]
Prints medians over `repeats` timings of: sim.step() (engine + sensors), an arm-loop tick, and an
arm + hand tick (every 10 ms both loops fire), all at the given world count, CPU.
"""

import statistics
import sys
import time

import warp as wp

wp.config.quiet = True

from wamhand_warp.control.controller import ArmHandController, ControllerCfg, DesiredWrist  # noqa: E402
from wamhand_warp.model.scene import SimCfg  # noqa: E402
from wamhand_warp.runtime.simulation import RunCfg, Simulation  # noqa: E402


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 256
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 50
    sim = Simulation(RunCfg(sim=SimCfg(world_count=n)))
    ini = sim.engine.init
    ctl = ArmHandController(ControllerCfg(), n, "cpu", ini.arm_q, ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
    desired = DesiredWrist.hold(n, ini.palm_pose, "cpu")
    dt = sim.engine.dt
    for k in range(20):
        sim.step()
        ctl.step(sim.sensors, (k + 1) * dt, desired)
    step_t, arm_t, both_t = [], [], []
    t = 1.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step()
        step_t.append(time.perf_counter() - t0)
        t += 0.01  # both loops due
        t0 = time.perf_counter()
        ctl.step(sim.sensors, t, desired)
        both_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ctl.step(sim.sensors, t + 0.002, desired)  # arm only
        arm_t.append(time.perf_counter() - t0)
        t += 0.002
    s, a, b = (statistics.median(x) for x in (step_t, arm_t, both_t))
    print(f"N={n}, CPU, median of {repeats}")
    print(f"simulation step (engine + sensors): {1e3 * s:8.3f} ms  = {1e6 * s / n:7.2f} us/world")
    print(f"controller arm tick:                {1e3 * a:8.3f} ms  = {1e6 * a / n:7.2f} us/world ({100 * a / s:.1f} % of a step)")
    print(f"controller arm + hand tick:         {1e3 * b:8.3f} ms  = {1e6 * b / n:7.2f} us/world ({100 * b / s:.1f} % of a step)")
    print(f"per 1 ms step on average (arm every 2 ms, hand every 10 ms): {100 * (0.5 * a + 0.1 * (b - a)) / s:.1f} % of a step")


if __name__ == "__main__":
    main()
