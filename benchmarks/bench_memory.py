"""Memory estimate (wamhand_warp.io.limits.run_bytes) vs the measured peak RSS of `wamhand run`.

    python benchmarks/bench_memory.py 1x40 16x20 64x10 256x5

Each argument is WORLDSxSECONDS; each size runs `wamhand run --world-count W --duration D --no-rerun`
under `/usr/bin/time -f %M` (peak RSS of the largest process, the figure child included) and prints
one markdown row: the estimate the CLI's check uses, the measured peak, and their ratio.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import time


def estimate(worlds: int, duration: float) -> int:
    from wamhand_warp.io import limits
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    cfg = ExperimentCfg()
    cfg = dataclasses.replace(cfg, duration=duration, sim=dataclasses.replace(cfg.sim, world_count=worlds))
    from wamhand_warp.tasks.case_study.task import TASK

    return limits.check_run(cfg, available=2**62, record=TASK.record_bytes)


def measure(worlds: int, duration: float) -> tuple[int, float]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = subprocess.run(["/usr/bin/time", "-f", "%M", sys.executable, "-m", "wamhand_warp", "run", "--world-count",
                              str(worlds), "--duration", str(duration), "--no-rerun", "--out", os.path.join(tmp, "r")],
                             capture_output=True, text=True)  # fmt: skip
        wall = time.perf_counter() - t0
    if res.returncode not in (0, 1):
        raise SystemExit(res.stderr[-2000:])
    return int(res.stderr.strip().splitlines()[-1]) * 1024, wall


def main(sizes: list[str]) -> None:
    print("| worlds x duration | estimate | peak RSS | estimate / peak | wall |")
    print("|---|---|---|---|---|")
    for size in sizes:
        w, d = size.split("x")
        worlds, duration = int(w), float(d)
        est = estimate(worlds, duration)
        peak, wall = measure(worlds, duration)
        print(f"| {worlds} x {duration:g} s | {est / 1e6:,.0f} MB | {peak / 1e6:,.0f} MB | {est / peak:.2f} | {wall:.0f} s |",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:] or ["1x40", "16x20", "64x10", "256x5"])
