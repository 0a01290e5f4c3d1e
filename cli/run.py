"""``wamhand run``: the case study, with a progress bar and a summary table."""

from __future__ import annotations

import signal
import sys
from datetime import datetime
from pathlib import Path

import typer
from wamhand_warp.cli.app import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    Solver,
    _build_cfg,
    _fail,
    _h,
    _quiet_warp,
    _StopFlag,
    app,
)


@app.command()
def run(
    out: str | None = typer.Option(None, "--out", metavar="DIR", help=_h("Output folder, created and checked writable first. Default: runs/<timestamp>.")),
    config: str | None = typer.Option(None, "--config", metavar="FILE", help=_h("TOML file of any scene/sim/sensors/controller/scenario value (keys: wamhand config show). Default: none (the built-in case study).")),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", show_default=False, help=_h("Override one config value, e.g. --set scene.object_mass=0.5 (repeatable; applied after --config). Default: none.")),
    seed: int | None = typer.Option(None, "--seed", metavar="N", help=_h("Seed of the sensor noise and the randomized variants. Default: 0 (sim.seed).")),
    device: str | None = typer.Option(None, "--device", metavar="DEVICE", help=_h('Warp device, "cpu" or "cuda:0". Default: cpu (sim.device).')),
    world_count: int | None = typer.Option(None, "--world-count", metavar="N", help=_h("Number of worlds simulated in one batch (randomized copies if scenario.randomize). Default: 1.")),
    duration: float | None = typer.Option(None, "--duration", metavar="SECONDS", help=_h("Simulated time [s]. Default: 40 (the case study).")),
    solver: Solver | None = typer.Option(None, "--solver", help=_h("Engine. Default: auto (mujoco_c on the CPU, mujoco_warp on CUDA).")),
    rerun: bool = typer.Option(True, "--rerun/--no-rerun", show_default=False, help=_h("Write recording.rrd (rerun viewer). Default: --rerun.")),
    strict: bool = typer.Option(False, "--strict", show_default=False, help=_h("Exit 1 when the object is not held in every world (for scripts). Default: off (exit 0, verdict on stderr).")),
    verbose: bool = typer.Option(False, "--verbose", "-v", show_default=False, help=_h("Show Warp's start-up messages (e.g. its CUDA driver warning on a CPU-only machine). Default: off.")),
) -> None:
    """Run the paper's case study (grasp 0-24 s, motion with pushes 24-40 s, table press) and write its outputs.

    Ctrl-C or SIGTERM stops the run and writes what was simulated (summary marked interrupted), exit 130.
    """
    from wamhand_warp.io import limits

    try:
        cfg = _build_cfg(config, set_, **{"sim.seed": seed, "sim.device": device, "sim.world_count": world_count,
                                         "sim.solver": solver, "duration": duration})  # fmt: skip
        limits.check_run(cfg)
        from wamhand_warp.tasks.case_study.preflight import check_before_build

        check_before_build(cfg)  # device, set-up IK: before any build and before the folder
        out = limits.check_out_dir(out if out is not None else Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    except ValueError as exc:
        _fail(str(exc))
    _quiet_warp(verbose)
    from wamhand_warp.model.scene import scene_mjcf
    from wamhand_warp.tasks.case_study.outputs import write_outputs
    from wamhand_warp.tasks.case_study.study import CaseStudy

    typer.echo(f"building {cfg.sim.world_count} world(s) on {cfg.sim.device} ({cfg.sim.resolved_solver()}) ...", err=True)
    try:
        case = CaseStudy(cfg)
    except ValueError as exc:
        limits.remove_if_empty(out)
        _fail(str(exc))
    except KeyboardInterrupt:
        limits.remove_if_empty(out)
        typer.echo("interrupted before the simulation started; nothing written", err=True)
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
    from wamhand_warp.config import config_hash
    from wamhand_warp.io.timeseries import TimeseriesWriter

    with _StopFlag() as stop:
        # the time series go to disk as they are made (chunk by chunk): a crash keeps what was flushed
        with TimeseriesWriter(out / "timeseries.h5", attrs={"cfg_hash": config_hash(cfg), "record_rate_hz": cfg.record_rate_hz}) as ts:
            result = _run_with_progress(case.run, cfg.run_duration, cfg.sim.dt, should_stop=stop, sink=ts.append_block)
            if "body_names" in result["record"]:
                ts.add_static("body_names", result["record"]["body_names"], dims=("body",))
        interrupted = bool(result["summary"].get("interrupted"))
        typer.echo("writing outputs ...", err=True)
        write_outputs(out, cfg, result, rerun=rerun, mjcf_text=scene_mjcf(case.scene_cfg), timeseries_written=True)
    _print_summary(result["summary"])
    if interrupted:
        name = signal.Signals(stop.signal).name if stop.signal else "signal"
        typer.echo(f"interrupted ({name}) at {result['summary']['duration_s']:.2f} s of {cfg.run_duration:g} s simulated: "
                   f"partial outputs (summary.json says \"interrupted\": true) in {out}", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_INTERRUPTED)
    typer.echo(f"outputs in {out}")
    held = result["summary"]["aggregate"]["held_fraction"]
    if held != 1.0:
        from wamhand_warp.cli.show import verdict_line

        typer.echo(f"the object was not held in {100 * (1 - (held or 0.0)):.0f} % of the worlds ({verdict_line(result['summary'])}; "
                   f"held = slip < 1 cm and rotation < 5 deg; summary.json has the metrics)", err=True)  # fmt: skip
        if strict:
            raise typer.Exit(code=EXIT_FAILED)


def _run_with_progress(fn, duration: float, dt: float, should_stop=None, sink=None):
    if not sys.stdout.isatty():  # a log or a pipe: plain lines (a progress bar would print nothing until the end)
        state = {"next": 0.0}
        step_s = max(0.5, duration / 20)

        def plain(done: int, total: int, wall: float, diverged: int = 0) -> None:
            t = done * dt
            if t + 1e-9 >= state["next"] or done == total:
                state["next"] = t + step_s
                typer.echo(f"sim {t:.2f} / {duration:g} s  RTF {t / max(wall, 1e-9):.2f}  diverged {diverged}", err=True)

        return fn(progress=plain, should_stop=should_stop, sink=sink)
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (TextColumn("sim {task.fields[sim]:6.2f} / {task.fields[total_s]:.1f} s"), BarColumn(),
               TextColumn("RTF {task.fields[rtf]:.2f}  diverged {task.fields[bad]}"), TimeRemainingColumn())  # fmt: skip
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task("run", total=int(round(duration / dt)), sim=0.0, rtf=0.0, bad=0, total_s=duration)

        def progress(done: int, total: int, wall: float, diverged: int = 0) -> None:
            if done % 100 == 0 or done == total:
                t = done * dt
                bar.update(task, completed=done, sim=t, rtf=t / max(wall, 1e-9), bad=diverged)

        return fn(progress=progress, should_stop=should_stop, sink=sink)


def _print_summary(s: dict) -> None:
    """The per-world table (fits 80 columns) and the verdict line; see :mod:`wamhand_warp.cli.show`."""
    from wamhand_warp.cli.show import print_run_summary

    print_run_summary(s)
