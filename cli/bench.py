"""``wamhand bench``: env-steps/s against world count with same-run baselines."""

from __future__ import annotations

from pathlib import Path

import typer
from wamhand_warp.cli.app import (
    BenchMode,
    _fail,
    _h,
    _quiet_warp,
    app,
)


@app.command()
def bench(
    world_counts: str = typer.Option("1,16,64,256", "--world-counts", help=_h("Comma-separated world counts (--compare: the largest is its N).")),
    steps: int = typer.Option(500, "--steps", help=_h("Timed physics steps per repeat.")),
    repeats: int = typer.Option(3, "--repeats", help=_h("Repeats (the median is reported).")),
    threads: int = typer.Option(0, "--threads", help=_h("Physics threads of the mujoco_c engine (0: all cores).")),
    mode: BenchMode = typer.Option("both", "--mode", help=_h("sim (physics only), closed (closed loop), both, fallback (the C-free mujoco_rollout engine, sim and closed loop, beside the mujoco_c sim) or all. Default: both.")),
    out: str | None = typer.Option(None, "--out", metavar="DIR", help=_h("Folder for bench.md (table), bench.png (plot), bench.json. Default: none (the table is printed only).")),
    compare: bool = typer.Option(False, "--compare", help=_h("Instead: mj_step of one world, mujoco.rollout of N worlds on every core, a plain per-env MuJoCo C + NumPy controller script (1 process, one per core), the project's closed loop and the default run's loop, with ratios (N: the largest --world-counts; 64 when that is the default).")),
    sweep: bool = typer.Option(False, "--sweep", help=_h("Instead: time the default wamhand sweep of 64 variants (friction x object mass) and, after each repeat, the mujoco.rollout floor of its env-steps; print the ratio.")),
    sweep_duration: float = typer.Option(40.0, "--sweep-duration", metavar="SECONDS", help=_h("--sweep: simulated time per variant [s].")),
) -> None:
    """env-steps/s against N: mujoco.rollout, the mujoco_c engine and the closed loop, with baselines.

    mujoco.rollout and the mujoco_c engine step the physics only; the closed loop runs every stage
    (each one's share is printed). The same-run single-core mj_step baseline comes first; at N = 1 the default run's loop is printed beside the closed loop. --compare and --sweep run the comparison and the sweep benchmark instead."""
    from wamhand_warp.io import limits

    try:
        counts = [int(c) for c in world_counts.split(",") if c.strip()]
    except ValueError:
        _fail(f"world-counts: expected comma-separated integers, got {world_counts!r}")
    if not counts or min(counts) < 1 or max(counts) > 4096:
        _fail(f"world-counts: expected integers 1..4096, got {world_counts!r}")
    if not (1 <= steps <= 100_000) or not (1 <= repeats <= 100):
        _fail(f"steps/repeats: expected 1..100000 steps and 1..100 repeats, got {steps}/{repeats}")
    if not 0 <= threads <= 1024:
        _fail(f"threads: expected 0..1024, got {threads}")
    modes = {"sim": ("sim",), "closed": ("closed",), "both": ("sim", "closed"), "fallback": ("sim", "fallback"),
             "all": ("sim", "closed", "fallback")}[mode]
    try:
        limits.check_memory("world-counts", max(counts), limits.bench_bytes(max(counts)))
        if out is not None:
            out = limits.check_out_dir(out, "out", must_be_empty=False)
    except ValueError as exc:
        _fail(str(exc))
    if compare and sweep:
        _fail("compare/sweep: give one of --compare and --sweep")
    if not 0.01 <= sweep_duration <= 3600:
        _fail(f"sweep-duration: expected 0.01..3600 s, got {sweep_duration!r}")
    _quiet_warp()
    import json

    if compare or sweep:
        if compare:
            from wamhand_warp.tools.bench_compare import run_compare

            n = 64 if world_counts == "1,16,64,256" else max(counts)
            result = run_compare(n, steps=steps, repeats=repeats, threads=threads, echo=typer.echo)
        else:
            from wamhand_warp.tools.bench_sweep import run_sweep_bench

            result = run_sweep_bench(duration=sweep_duration, repeats=repeats, threads=threads, echo=typer.echo)
        if out is not None:
            name = "compare.json" if compare else "sweep.json"
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / name).write_text(json.dumps(result, indent=2, default=float))
            typer.echo(f"wrote {Path(out) / name}")
        return
    from wamhand_warp.tools.bench import run_bench, write_report

    result = run_bench(counts, steps=steps, repeats=repeats, threads=threads, modes=modes, echo=typer.echo)
    if out is not None:
        paths = write_report(result, out)
        (Path(out) / "bench.json").write_text(json.dumps(result, indent=2, default=float))
        typer.echo(f"wrote {', '.join(str(p) for p in paths)}")
