"""Start-up + output cost of `wamhand run`: what a run costs besides its loop.

Two measurements:

``--full`` (the start-up goal): the full default ``wamhand run`` (40 s simulated), ``--repeats``
times per tree after one warm-up run each, the trees interleaved (A, B, A, B, ...: a shared machine's
load hits them alike). Per run: the whole command's wall time, the loop's (summary.json
``wall_time_s``, from Rollout.run), the overhead (their difference), the CPU seconds of the command
and its children, the 1-min load average, and, where the tree prints them (``WAMHAND_TIMING=1``), the
time before the loop and after it. The first tree's numbers go to ``--out`` (default
``benchmarks/case_study/timing.json``, the file ``benchmarks/readme_numbers.py`` quotes in the README),
every tree's under ``"trees"``::

    python benchmarks/startup_cost.py --full                       # this tree, 3 runs -> timing.json
    python benchmarks/startup_cost.py --full --tree . --tree /work/main --out /tmp/ab.json   # A/B

Short runs (the default; ``--duration`` D, default 0.05 s: no loop to speak of), N per tree::

    python benchmarks/startup_cost.py [PATH] [N] [D]     # e.g. python benchmarks/startup_cost.py . 3

CPU seconds are steadier than walls on a shared machine; compare trees in one sitting.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMING_JSON = ROOT / "benchmarks" / "case_study" / "timing.json"


def run_once(tree: Path, out: Path, args: list[str]) -> dict:
    """One ``wamhand run`` of ``tree`` into ``out``: wall, CPU, loop, and the phases it stamps."""
    env = {**os.environ, "PYTHONPATH": str(tree), "WAMHAND_TIMING": "1"}
    load0 = os.getloadavg()[0]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "wamhand_warp", "run", *args, "--out", str(out)], cwd=tree, env=env,
                         capture_output=True, text=True)  # fmt: skip
    t1 = time.perf_counter()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"{tree}: wamhand run exited {res.returncode}:\n{res.stderr[-2000:]}")
    loop = json.loads((out / "summary.json").read_text())["wall_time_s"]
    row = {"total_s": round(t1 - t0, 3), "loop_s": round(loop, 3), "overhead_s": round(t1 - t0 - loop, 3),
           "cpu_s": round((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), 2),
           "load_average_1min": round(max(load0, os.getloadavg()[0]), 2)}  # fmt: skip
    # perf_counter is CLOCK_MONOTONIC, the same clock in the child: its stamps place the loop in the wall
    workers = []
    for line in res.stderr.splitlines():
        m = re.match(r"timing: .* loop done .*\(cpu ([0-9.]+) s, perf_counter ([0-9.]+)\)", line)
        if m:
            end = float(m.group(2))
            row["before_loop_s"] = round(end - loop - t0, 3)
            row["after_loop_s"] = round(t1 - end, 3)
        m = re.match(r"timing: output worker cpu ([0-9.]+) s", line)
        if m:
            workers.append(float(m.group(1)))
        if "idle cores over the start-up" in line:
            row["idle_cores_at_start"] = line.split("start-up: ", 1)[1].split()[0]
    if workers:
        row["output_workers_cpu_s"] = [round(w, 2) for w in workers]
    return row


def _summary(rows: list[dict]) -> dict:
    med = {f"median_{k}": round(statistics.median(r[k] for r in rows), 3)
           for k in ("total_s", "loop_s", "overhead_s", "cpu_s", "before_loop_s", "after_loop_s") if all(k in r for r in rows)}  # fmt: skip
    return {"runs": rows, **med}


def full(trees: list[Path], repeats: int, out_json: Path, labels: list[str]) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="startup-full-"))
    rows: dict[str, list[dict]] = {lab: [] for lab in labels}
    try:
        for tree, lab in zip(trees, labels, strict=True):  # warm-up: kernel, scene and start-up caches filled
            run_once(tree, tmp / f"warm-{lab}", ["--duration", "0.5", "--no-rerun"])
        for i in range(repeats):
            for tree, lab in zip(trees, labels, strict=True):
                row = run_once(tree, tmp / f"{lab}-{i}", [])
                rows[lab].append(row)
                extra = "".join(f", {k.replace('_s', '')} {row[k]:.2f} s" for k in ("before_loop_s", "after_loop_s") if k in row)
                print(f"{lab} run {i}: total {row['total_s']:.2f} s, loop {row['loop_s']:.2f} s, overhead "
                      f"{row['overhead_s']:.2f} s{extra}, cpu {row['cpu_s']:.1f} s, load {row['load_average_1min']:.1f}", flush=True)  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    first = _summary(rows[labels[0]])
    loads = [r["load_average_1min"] for rs in rows.values() for r in rs]
    doc = {**first, "tree": str(trees[0]), "cpu_count": os.cpu_count(),
           "load_average_1min_range": [min(loads), max(loads)],
           "date": datetime.now(timezone.utc).strftime("%Y-%m-%d"),
           "goal": "median total_s <= median loop_s + 5 s",
           "command": "python benchmarks/startup_cost.py --full " + " ".join(f"--tree {t}" for t in trees)}  # fmt: skip
    if len(trees) > 1:
        doc["trees"] = {lab: {"tree": str(t), **_summary(rows[lab])} for t, lab in zip(trees, labels, strict=True)}
    out_json.parent.mkdir(parents=True, exist_ok=True)
    out_json.write_text(json.dumps(doc, indent=2) + "\n")
    for lab in labels:
        s = _summary(rows[lab])
        print(f"{lab}: median total {s['median_total_s']:.2f} s, loop {s['median_loop_s']:.2f} s, overhead "
              f"{s['median_overhead_s']:.2f} s (goal <= 5 s), cpu {s['median_cpu_s']:.1f} s")  # fmt: skip
    print(f"wrote {out_json}")
    return doc


def short(tree: Path, n: int, dur: str) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="startup-cost-"))
    rows = []
    try:
        for i in range(n):
            row = run_once(tree, tmp / f"run{i}", ["--duration", dur])
            rows.append(row)
            print(f"run {i}: wall {row['total_s']:.2f} s, cpu {row['cpu_s']:.2f} s, loop {row['loop_s']:.2f} s, "
                  f"load {row['load_average_1min']:.1f}", flush=True)  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{tree}: median wall {statistics.median(r['total_s'] for r in rows):.2f} s, "
          f"median cpu {statistics.median(r['cpu_s'] for r in rows):.2f} s")  # fmt: skip


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("path", nargs="?", default=".", help="tree of the short runs (default: .)")
    ap.add_argument("n", nargs="?", type=int, default=3, help="short runs (default 3)")
    ap.add_argument("duration", nargs="?", default="0.05", help="simulated seconds of a short run (default 0.05)")
    ap.add_argument("--full", action="store_true", help="full default runs, interleaved over --tree (the start-up goal)")
    ap.add_argument("--tree", action="append", default=None, metavar="PATH", help="a tree to measure (repeatable; default: this one)")
    ap.add_argument("--label", action="append", default=None, help="a label per --tree (default: the folder names)")
    ap.add_argument("--repeats", type=int, default=3, help="full runs per tree (default 3)")
    ap.add_argument("--out", type=Path, default=TIMING_JSON, help=f"results of --full (default {TIMING_JSON.relative_to(ROOT)})")
    a = ap.parse_args(argv)
    if a.full:
        trees = [Path(t).resolve() for t in (a.tree or [str(ROOT)])]
        labels = a.label or [t.name for t in trees]
        if len(labels) != len(trees) or len(set(labels)) != len(labels):
            raise SystemExit("--label: one distinct label per --tree")
        full(trees, a.repeats, a.out, labels)
    else:
        short(Path(a.path).resolve(), a.n, a.duration)


if __name__ == "__main__":
    main()
