"""Cost of the controller against the physics, measured on the production loop, same run.

Usage: python benchmarks/bench_controller.py [world_count] [repeats] [steps]

Runs the bare scene closed by :class:`~wamhand_warp.control.controller.ArmHandController` (holding the
palm, 5/5/10 N) on :class:`~wamhand_warp.runtime.rollout.Rollout` with ``profile=True`` (the captured
stages behind timing proxies) ``repeats`` times for ``steps`` physics steps, and prints the medians of
each stage's time per step: engine, sensors, servos, controller (arm loop every 2 ms, hand loop every
10 ms, as in a run), at the given world count, CPU.
"""

import os
import statistics
import sys

import warp as wp

wp.config.quiet = True

from wamhand_warp.control.controller import ArmHandController, ControllerCfg, DesiredWrist  # noqa: E402
from wamhand_warp.model.scene import SimCfg  # noqa: E402
from wamhand_warp.tasks.bare_scene import RunCfg, Simulation  # noqa: E402


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 256
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    steps = int(sys.argv[3]) if len(sys.argv) > 3 else 500
    shares: dict[str, list[float]] = {}
    for _ in range(repeats):
        sim = Simulation(RunCfg(sim=SimCfg(world_count=n)))
        ini = sim.engine.init
        ctl = ArmHandController(ControllerCfg(), n, device="cpu", initial_arm_q=ini.arm_q, initial_hand_q=ini.hand_q, initial_hand_q_ref=ini.hand_q_ref)
        sim.servos.bind(sim.engine.signals, ctl.arm_q_ref, ctl.arm_qd_ref, ctl.hand_q_ref)
        out = sim.rollout(ctl, desired=DesiredWrist.hold(n, ini.palm_pose, "cpu")).run(steps, profile=True)
        for stage, seconds in out["stage_s"].items():
            shares.setdefault(stage, []).append(seconds / steps)
        shares.setdefault("whole loop", []).append(out["wall_time_s"] / steps)
        sim.engine.close()
    med = {k: statistics.median(v) for k, v in shares.items()}
    physics = med["engine"] + med["sensors"]
    print(f"N={n}, CPU ({os.cpu_count()} cores), median of {repeats} runs of {steps} steps, per physics step:")
    for stage in ("engine", "sensors", "servos", "controller", "whole loop"):
        print(f"  {stage:<11} {1e3 * med[stage]:8.3f} ms = {1e6 * med[stage] / n:7.2f} us/world")
    print(f"controller / (engine + sensors): {100 * med['controller'] / physics:.1f} %")
    print(f"env-steps/s (whole loop): {n / med['whole loop']:,.0f}")


if __name__ == "__main__":
    main()
