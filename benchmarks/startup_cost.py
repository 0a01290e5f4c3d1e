"""Start-up + output cost of `wamhand run`: wall and CPU seconds (user + sys of the command and its
children) of N short runs (``--duration`` D, default 0.05 s: no loop to speak of) of the tree at PATH.

    python benchmarks/startup_cost.py [PATH] [N] [D]     # e.g. python benchmarks/startup_cost.py . 3

CPU seconds are steadier than walls on a shared machine; compare trees in one sitting.
"""

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    tree = Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    dur = sys.argv[3] if len(sys.argv) > 3 else "0.05"
    env = {**os.environ, "PYTHONPATH": str(tree)}
    tmp = Path(tempfile.mkdtemp(prefix="startup-cost-"))
    rows = []
    for i in range(n):
        out = tmp / f"run{i}"
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "wamhand_warp", "run", "--duration", dur, "--out", str(out)], cwd=tree,
                       env=env, check=True, capture_output=True)  # fmt: skip
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        loop = json.loads((out / "summary.json").read_text())["wall_time_s"]
        rows.append((wall, cpu))
        print(f"run {i}: wall {wall:.2f} s, cpu {cpu:.2f} s, loop {loop:.2f} s, load {os.getloadavg()[0]:.1f}", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"{tree}: median wall {statistics.median(r[0] for r in rows):.2f} s, median cpu {statistics.median(r[1] for r in rows):.2f} s")


if __name__ == "__main__":
    main()
