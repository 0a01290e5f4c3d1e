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
    world_counts: str = typer.Option("1,16,64,256", "--world-counts", help=_h("Comma-separated world counts.")),
    steps: int = typer.Option(500, "--steps", help=_h("Timed physics steps per repeat.")),
    repeats: int = typer.Option(3, "--repeats", help=_h("Repeats (the median is reported).")),
    threads: int = typer.Option(0, "--threads", help=_h("Physics threads of the mujoco_c engine (0: all cores).")),
    mode: BenchMode = typer.Option("both", "--mode", help=_h("sim (physics only), closed (closed loop), both, fallback (the C-free mujoco_rollout engine, sim and closed loop, beside the mujoco_c sim) or all. Default: both.")),
    out: str | None = typer.Option(None, "--out", metavar="DIR", help=_h("Folder for bench.md (table), bench.png (plot), bench.json. Default: none (the table is printed only).")),
) -> None:
    """env-steps/s against N: mujoco.rollout, the mujoco_c engine and the closed loop, with baselines.

    mujoco.rollout and the mujoco_c engine step the physics only; the closed loop runs every stage
    (each one's share is printed). The same-run single-core mj_step baseline comes first."""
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
    _quiet_warp()
    import json

    from wamhand_warp.tools.bench import run_bench, write_report

    result = run_bench(counts, steps=steps, repeats=repeats, threads=threads, modes=modes, echo=typer.echo)
    if out is not None:
        paths = write_report(result, out)
        (Path(out) / "bench.json").write_text(json.dumps(result, indent=2, default=float))
        typer.echo(f"wrote {', '.join(str(p) for p in paths)}")
