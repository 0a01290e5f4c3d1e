"""``wamhand run``: the case study, with a progress bar and a summary table."""

from __future__ import annotations

import signal
import sys
from typing import get_args

import typer
from wamhand_warp.cli.app import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    Solver,
    _build_cfg,
    _fail,
    _h,
    _quiet_warp,
    _say_mujoco_log,
    _stamp,
    _StopFlag,
    _warn,
    app,
)


@app.command()
def run(
    out: str | None = typer.Option(None, "--out", metavar="DIR", help=_h("Output folder, created and checked writable first. Default: runs/<timestamp>.")),
    config: str | None = typer.Option(None, "--config", metavar="FILE", help=_h("TOML file of any scene, sim, sensors, controller or scenario value (keys: wamhand config show). Default: none (the built-in case study).")),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", show_default=False, help=_h("Override one config value, e.g. --set scene.object_mass=0.5 (repeatable; applied after --config). Default: none.")),
    seed: int | None = typer.Option(None, "--seed", metavar="N", help=_h("Seed of the sensor noise and the randomized variants. Default: 0 (sim.seed).")),
    device: str | None = typer.Option(None, "--device", metavar="DEVICE", help=_h('Warp device, "cpu" or "cuda:0". Default: cpu (sim.device).')),
    world_count: int | None = typer.Option(None, "--world-count", metavar="N", help=_h("Number of worlds simulated in one batch (randomized copies if scenario.randomize.enabled). Default: 1.")),
    duration: float | None = typer.Option(None, "--duration", metavar="SECONDS", help=_h("Simulated time [s]. Default: 40 (the case study).")),
    solver: Solver | None = typer.Option(None, "--solver", metavar="ENGINE", help=_h(f"Engine: {' | '.join(get_args(Solver))}. Default: auto (mujoco_c on the CPU, or its C-free fallback mujoco_rollout where the native library is missing; mujoco_warp on CUDA).")),
    rerun: bool = typer.Option(True, "--rerun/--no-rerun", show_default=False, help=_h("Write recording.rrd (rerun viewer). Default: --rerun.")),
    strict: bool = typer.Option(False, "--strict", show_default=False, help=_h("Exit 1 when the object is not held, or a world diverged, in any world (for scripts). Default: off (exit 0, verdict on stderr).")),
    verbose: bool = typer.Option(False, "--verbose", "-v", show_default=False, help=_h("Show Warp's start-up messages (e.g. its CUDA driver warning on a CPU-only machine). Default: off.")),
    task: str | None = typer.Option(None, "--task", metavar="NAME", help=_h("The task to run (wamhand tasks lists them). Default: case_study.")),
) -> None:
    """Run the paper's case study (grasp 0-24 s, motion with pushes 24-40 s, table press) and write its outputs.

    Ctrl-C or SIGTERM stops the run and writes what was simulated (summary marked interrupted), exit 130;
    one during the writing of the outputs finishes the files being written, then exits 130.
    """
    from wamhand_warp import phases
    from wamhand_warp.io import limits
    from wamhand_warp.io.output_pool import IdleProbe
    from wamhand_warp.io.run_folder import RunFolder, new_run_dir, os_error_line

    phases.enter("config")
    _stamp("run: start")
    idle = IdleProbe()  # is a core free beside this start-up (for the output workers)?
    try:
        from wamhand_warp.tasks.registry import get_task

        desc = get_task(task)
        cfg = _build_cfg(config, set_, task=desc.name, **{"sim.seed": seed, "sim.device": device, "sim.world_count": world_count,
                                         "sim.solver": solver, "duration": duration})  # fmt: skip
        _stamp("config built")
        limits.check_run(cfg, record=desc.record_bytes)
        phases.enter("device check")
        desc.preflight(cfg)  # device, set-up IK: before any build and before the folder
        phases.enter("folder")
        if out is not None:
            out = limits.check_out_dir(out)
        else:  # runs/<timestamp>, made exclusively: two runs started in the same second get two folders
            try:
                out = limits.check_out_dir(new_run_dir("runs"), must_be_empty=False)
            except OSError as exc:
                raise limits.LimitError(os_error_line(exc, "out")) from None
        phases.on_interrupt(lambda phase, out=out: limits.remove_if_empty(out))  # until the folder is started
        from wamhand_warp.io.folder_lock import lock_folder

        lock_folder(out, "out", say=_warn)  # one writer per folder
    except ValueError as exc:
        _fail(str(exc))
    _stamp("preflight done")
    limits.ensure_caches(warn=_warn)
    _quiet_warp(verbose)
    _stamp("warp initialized")
    from wamhand_warp.engines.mujoco_c import NativeBuildError

    try:  # the native engine is compiled (or found in its cache) before anything is written
        if cfg.sim.resolved_solver() == "mujoco_c":
            from wamhand_warp.engines.mujoco_c import native_library

            native_library()
    except NativeBuildError as exc:
        limits.remove_if_empty(out)
        _fail(str(exc))
    _stamp("native engine loaded")
    folder = RunFolder(out)
    extra = {"kind": "run", "task": desc.name, "solver": cfg.sim.resolved_solver(), "world_count": cfg.sim.world_count}
    try:  # config.toml and a manifest saying "running" before anything is built or simulated
        folder.start(cfg, extra=extra)
    except OSError as exc:
        folder.discard()
        _fail(os_error_line(exc, "out"))
    from wamhand_warp.engines import mujoco_log

    mujoco_log.keep_in(out)  # MuJoCo's warnings (the build's, a world blowing up) into the run folder
    typer.echo(f"building {cfg.sim.world_count} world(s) on {cfg.sim.device} ({cfg.sim.resolved_solver()}) ...", err=True)
    _stamp("folder started")
    try:
        phases.enter("build")
        case = desc.build(cfg)
    except (ValueError, NativeBuildError) as exc:
        folder.discard()
        _fail(str(exc))
    except OSError as exc:
        folder.discard()
        _fail(os_error_line(exc, "build"))
    except KeyboardInterrupt:
        folder.discard()
        limits.remove_if_empty(out)
        typer.echo(f"interrupted ({phases.signal_name()}) during {phases.current()}, before the simulation started: "
                   f"nothing written (no folder {out})", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
    _stamp("task built")
    from wamhand_warp.io.run_folder import DeferSignals

    def failed(exc: BaseException, what: str) -> None:
        line = os_error_line(exc, what, out)
        kept = folder.finish("failed", extra={"error": line}) is not None
        typer.echo(f"error: {line}; the run in {out} is incomplete (every file in it is whole; manifest.json says "
                   f"\"{'failed' if kept else 'running'}\")", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_BAD_INPUT)

    from wamhand_warp.io.output_pool import use_output_workers
    from wamhand_warp.model.scene import scene_mjcf

    mjcf_text = scene_mjcf(case.scene_cfg)
    pool, spawn = None, use_output_workers()
    if spawn:  # the figures' and the recording's workers warm up while the run simulates, on a free core
        from wamhand_warp.io.output_pool import OutputPool, warm_up_ahead

        if warm_up_ahead(idle, cfg.run_duration):
            want_rrd = rerun and cfg.record_scene and cfg.sim.world_count <= 4
            from wamhand_warp.io.figure_worker import figures_module

            pool = OutputPool(figures=desc.figures, rerun=want_rrd, mjcf_text=mjcf_text).start()

            # world 0's rows go to the workers as they are recorded: the recording is written during the
            # run, and the figures need nothing sent once it is over
            pool.begin_stream(figures_module(desc.figures).FIGURE_KEYS, desc.recording_keys if want_rrd else None,
                              body_names=case.body_names(),
                              events=bool(case.phases()))  # fmt: skip
            _stamp("output workers started")
        else:  # no free core: the outputs after the loop, in this process (the least CPU in all)
            spawn = False
    stop = _StopFlag().__enter__()  # SIGINT / SIGTERM: stop at the next check (a second one: at once)
    phases.enter("loop")
    late = None
    try:
        # the time series go to disk as they are made (block by block): a crash keeps what was flushed
        from wamhand_warp.api import stream_run

        try:
            result = stream_run(case, cfg, desc, out, also=None if pool is None else pool.stream,
                                run=lambda sink: _run_with_progress(case.run, cfg.run_duration, cfg.sim.dt,
                                                                    should_stop=stop, sink=sink))  # fmt: skip
        except (OSError, RuntimeError) as exc:  # h5py reports a full disk as either
            failed(exc, "timeseries")
        _stamp(f"loop done (wall_time_s {result['summary']['wall_time_s']:.3f})")
        interrupted = bool(result["summary"].get("interrupted"))
        # writing the outputs: a signal now is recorded, the files being written are finished, then exit
        # 130 (also one that came after the loop's last stop check: the run is complete, the signal kept);
        # these handlers replace the stop flag's with no gap between them
        late = DeferSignals(stop.signal).__enter__()
        if stop.signal is not None and not interrupted:
            late.count += 1
        _finish_run(out, cfg, mjcf_text, result, folder, late, stop, interrupted, rerun, strict, failed, pool, spawn,
                    desc)
    finally:
        if pool is not None:
            pool.close()
        if late is not None:
            late.__exit__(None, None, None)
        stop.__exit__(None, None, None)
        mujoco_log.restore()


def _finish_run(out, cfg, mjcf_text, result, folder, late, stop, interrupted, rerun, strict, failed, pool, spawn,
                desc) -> None:  # fmt: skip
    """Write the outputs (signals deferred), the final manifest, the summary table and the verdict."""
    from wamhand_warp import phases

    phases.enter("outputs")
    typer.echo("writing outputs ...", err=True)
    try:
        desc.write_outputs(out, cfg, result, rerun=rerun, mjcf_text=mjcf_text, timeseries_written=True, manifest=False,
                      stop=(lambda: late.count > 0), pool=pool, spawn=spawn)  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - a fault of the machine (full disk, ...): one line, not a traceback
        failed(exc, "outputs")
    _stamp("outputs written")
    s = result["summary"]
    cut_late = late.count > 0 and not interrupted
    status = "interrupted" if (interrupted or cut_late) else "completed"
    from wamhand_warp.engines import mujoco_log

    if folder.finish(status, wall_time_s=float(s["wall_time_s"]),
                     extra={"diverged_count": int((s.get("aggregate") or {}).get("diverged_count") or 0),
                            "mujoco_log_lines": len(mujoco_log.read(out)),
                            **({"interrupted_while": phases.signal_phase()} if cut_late else {})}) is None:  # fmt: skip
        from wamhand_warp.io.run_folder import os_error_line

        typer.echo(f"error: {os_error_line(folder.error, 'manifest', out)}; the outputs in {out} are whole, but "
                   f"manifest.json still says \"running\"", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_BAD_INPUT)
    sys.modules["wamhand_warp.cli.app"].FAST_EXIT = True  # every file of the run is closed: no teardown at exit
    _print_summary(result["summary"], desc)
    _stamp("summary printed")
    _verdict(out, cfg, result, late, stop, interrupted, cut_late, strict)


def _verdict(out, cfg, result, late, stop, interrupted, cut_late, strict) -> None:
    s = result["summary"]
    _say_mujoco_log(out)
    if interrupted or cut_late:
        sig = late.signal if late.signal else stop.signal
        name = signal.Signals(sig).name if sig else "signal"
        if interrupted:
            typer.echo(f"interrupted ({name}) at {result['summary']['duration_s']:.2f} s of {cfg.run_duration:g} s simulated: "
                       f"partial outputs (summary.json says \"interrupted\": true) in {out}", err=True)  # fmt: skip
        else:
            from wamhand_warp import phases

            when = "while writing the outputs" if phases.signal_phase() == "outputs" else f"during {phases.signal_phase()}"
            typer.echo(f"interrupted ({name}) {when}: the simulation finished, the files begun were "
                       f"finished (manifest.json says \"interrupted\") in {out}", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_INTERRUPTED)
    typer.echo(f"outputs in {out}")
    agg = result["summary"].get("aggregate") or {}
    held = agg.get("held_fraction")
    diverged = int(agg.get("diverged_count") or 0)
    if diverged:
        typer.echo(f"DIVERGED in {diverged} of {s['world_count']} world(s): the simulation blew up (non-finite or exploded "
                   f"object state); their metrics are masked (summary.json \"diverged\")", err=True)  # fmt: skip
    if held is not None and held != 1.0:  # None: no world judged (a short run); the verdict line said why
        from wamhand_warp.cli.show import verdict_line

        typer.echo(f"the object was not held in {100 * (1 - held):.0f} % of the judged worlds ({verdict_line(result['summary'])}; "
                   f"summary.json has the metrics)", err=True)  # fmt: skip
    if strict and (held != 1.0 or diverged):
        if held is None and not diverged:
            typer.echo("--strict: no world's outcome was judged (the verdict says why): exit 1", err=True)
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


def _print_summary(s: dict, desc=None) -> None:
    """The task's terminal form of the summary, else the per-world table (fits 80 columns) and the
    verdict line; see :mod:`wamhand_warp.cli.show`."""
    if desc is not None and desc.summary_lines is not None:
        for line in desc.summary_lines(s):
            typer.echo(line)
        return
    from wamhand_warp.cli.show import print_run_summary

    print_run_summary(s, desc=desc)
