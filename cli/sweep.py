"""``wamhand sweep``: batched robustness sweeps (run, resume, replay) on this process, a pool or Ray."""

from __future__ import annotations

import os
import signal
import time

import typer
from typer.core import TyperGroup
from wamhand_warp.cli.app import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    Mode,
    _build_cfg,
    _fail,
    _h,
    _quiet_warp,
    _raise_interrupt,
    _say_mujoco_log,
    _warn,
    app,
)


def _DeferSignals():  # noqa: N802 - a class, imported late (keeps `wamhand --help` instant)
    from wamhand_warp.io.run_folder import DeferSignals

    return DeferSignals()


def _sweep_memory_check(spec, base, chunk_size: int, jobs: int, desc, mod) -> int:
    from wamhand_warp.io import limits

    n = spec.variant_count
    worlds = max(1, min(chunk_size, n))
    rate = min(base.record_rate_hz, mod.SWEEP_RECORD_RATE_HZ)
    solver = base.sim.resolved_solver()
    rec = desc.record_bytes
    chunk = limits.run_bytes(worlds, base.run_duration, base.sim.dt, rate, False, keep="none", solver=solver, record=rec)
    need = limits.sweep_bytes(n, chunk_size, jobs, chunk)
    table = n * limits.SWEEP_BYTES_PER_VARIANT
    if table >= max(1, jobs) * chunk:
        field = "replicates" if spec.replicates > spec.point_count else ("samples" if spec.mode == "random" else "params")
        value = f"{n} variants" + (f" ({spec.point_count} points x {spec.replicates} replicates)" if spec.replicates > 1 else "")
    elif (limits.run_bytes(worlds, 1.0, base.sim.dt, rate, False, keep="none", solver=solver, record=rec)
          >= limits.run_bytes(1, base.run_duration, base.sim.dt, rate, False, keep="all", solver=solver, record=rec)):  # fmt: skip
        field, value = "chunk-size", f"{worlds} worlds x {max(1, jobs)} job(s)"
    else:
        field, value = "duration", f"{base.run_duration:g} s x {rate:g} Hz x {worlds} worlds x {max(1, jobs)} job(s)"
    limits.check_memory(field, value, need)
    return need


class _SweepProgress:
    """Progress of a sweep, called once per finished chunk: a rich bar (variants done, elapsed, ETA from
    the chunks run so far) on a terminal, a plain line per chunk in a log or a pipe."""

    def __init__(self, total: int, chunk_len):
        import sys

        self.total, self.chunk_len = total, chunk_len
        self.done = self.ran = 0
        self.first: tuple[float, int] | None = None
        self.t0 = time.perf_counter()
        self.bar = None
        if sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("variants"), BarColumn(), MofNCompleteColumn(), TextColumn("chunk {task.fields[chunk]}"),
                                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True))  # fmt: skip
            self.task = self.bar.add_task("sweep", total=total, chunk="-")
            self.bar.start()

    def __call__(self, index: int, count: int, ran: bool) -> None:
        n = self.chunk_len(index)
        self.done += n
        if ran:
            self.ran += n
            if self.first is None:  # after the first chunk run (its build and warm-up): the steady rate
                self.first = (time.perf_counter(), self.ran)
        if self.bar is not None:
            self.bar.update(self.task, completed=self.done, chunk=f"{index + 1}/{count}{'' if ran else ' (on disk)'}")
            return
        el = time.perf_counter() - self.t0
        left = (self.total - self.done) * el / self.ran if self.ran else None
        typer.echo(f"  chunk {index + 1}/{count}: variants {self.done}/{self.total}"
                   f"{'' if ran else ' (chunk already on disk)'}  elapsed {el:.0f} s  left ~{'?' if left is None else f'{left:.0f} s'}",
                   err=True)  # fmt: skip

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


class _SweepGroup(TyperGroup):
    """``wamhand sweep``: ``replay``, ``report`` and ``refine`` are subcommands; anything else (a spec file, options, --help) is
    the sweep itself (the ``run`` subcommand), so ``wamhand sweep spec.toml`` works as before."""

    def parse_args(self, ctx, args):
        if not args or args[0] not in self.commands:
            args = ["run", *args]
        return super().parse_args(ctx, args)


sweep_app = typer.Typer(cls=_SweepGroup, no_args_is_help=False, add_completion=False,
                        help="Robustness sweeps: run (the default: wamhand sweep SPEC / --param ...), replay, report and refine.")  # fmt: skip
app.add_typer(sweep_app, name="sweep")


@sweep_app.command("run", context_settings={"allow_interspersed_args": True})
def sweep(
    spec: str | None = typer.Argument(None, metavar="SPEC", show_default=False, help=_h("Sweep spec TOML file (e.g. examples/sweep_friction_mass.toml). Default: none (use --param).")),
    param: list[str] = typer.Option([], "--param", metavar="NAME=VALUES", show_default=False, help=_h("A parameter and its values: any dotted config key of the task or a short name (wamhand sweep params lists them, per world or per build); a list [a,b] (numbers, true/false, choices, [[tuples]]), grid(a,b,n), uniform(a,b) or loguniform(a,b), e.g. friction=grid(0.3,1,8), controller.h_comp_mode=[static,full] (repeatable). Default: none.")),
    mode: Mode | None = typer.Option(None, "--mode", metavar="grid|random|sobol", help=_h("grid (every combination), random (--samples draws) or sobol (a Saltelli design of --samples base points over each range, for Sobol indices: samples x (parameters + 2) points). Default: grid; random when a value is a distribution.")),
    samples: int | None = typer.Option(None, "--samples", metavar="N", help=_h("Number of random samples (random mode). Default: none (required in random mode).")),
    replicates: int | None = typer.Option(None, "--replicates", metavar="K", help=_h("Independent noise/randomization seeds per parameter point. Default: 1.")),
    vary: str | None = typer.Option(None, "--vary", metavar="SOURCES", help=_h("The nuisance sources replicates draw, comma-separated from noise (sensor noise), person (the person's excursion order, directions, timing, jitter), handover (when the person's let-go ends, within +- scenario.handover.release_jitter); none: no source. Replicate r uses the same seeds at every point; replicate 0 the base config's. Default: noise,person,handover.")),
    seed: int | None = typer.Option(None, "--seed", metavar="N", help=_h("Sweep seed: the random sampling, every row's seed and the replicates' nuisance seeds. Default: 0.")),
    out: str | None = typer.Option(None, "--out", metavar="DIR", help=_h("Output folder. Default: runs/sweep-<timestamp>.")),
    resume: str | None = typer.Option(None, "--resume", metavar="DIR", help=_h("Finish the sweep in this folder (only its missing chunks; spec and chunk size from its sweep.toml / sweep.json). Default: none.")),
    chunk_size: int | None = typer.Option(None, "--chunk-size", metavar="N", help=_h("Variants per batched run (worlds per chunk). Default: 64.")),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", show_default=False, help=_h("Override of the base configuration, kept in the spec (repeatable). Default: none.")),
    duration: float | None = typer.Option(None, "--duration", metavar="SECONDS", help=_h("Simulated time per variant [s] (kept in the spec). Default: 40 (the case study).")),
    jobs: int = typer.Option(1, "--jobs", metavar="N", show_default=False, help=_h("Local worker processes (a stdlib process pool; Warp runs a CPU kernel on one core). Default: 1 (this process).")),
    yes: bool = typer.Option(False, "--yes", "-y", show_default=False, help=_h("Start a sweep estimated at more than an hour at once (without it, such a sweep prints its size and waits 5 s: Ctrl-C then stops it, nothing written). Default: off.")),
    ray: str | None = typer.Option(None, "--ray", metavar="ADDRESS", help=_h("Run the chunks as Ray tasks: local (a Ray instance on this machine), auto (the cluster of `ray start` on this machine), HOST:PORT (the head of `ray start --head`) or ray://HOST:10001 (Ray client). Needs .[ray]. Default: none (no Ray).")),
    task: str | None = typer.Option(None, "--task", metavar="NAME", help=_h("The task swept (wamhand tasks lists them; a --resume keeps its sweep's). Default: case_study.")),
) -> None:
    """Run many variants of the case study as batched worlds; write results.parquet and a failure table.

    `wamhand sweep replay DIR VARIANT` reruns one row as a run folder (see `wamhand sweep replay --help`).
    Ctrl-C or SIGTERM stops the sweep: only whole chunks are on disk (a chunk cut short is never
    written), manifest.json says "interrupted", the resume command is printed, exit 130.
    """
    from wamhand_warp import phases
    from wamhand_warp import sweep as sw
    from wamhand_warp.io import limits

    phases.enter("config")
    try:
        import importlib

        from wamhand_warp.tasks.registry import use_task

        if resume is not None:  # the task the sweep was made with
            task = sw.read_meta(limits.check_dir(resume, "resume")).get("task", task)
        desc = use_task(task)
        mod = importlib.import_module(desc.sweep)
        if jobs < 1:
            raise ValueError(f"jobs: expected an integer >= 1, got {jobs}")
        if chunk_size is not None and chunk_size < 1:
            raise ValueError(f"chunk-size: expected an integer >= 1, got {chunk_size}")
        if duration is not None:
            limits.finite_positive("duration", duration)
        overrides = list(set_) + ([f"duration={float(duration)!r}"] if duration is not None else [])
        from wamhand_warp.io.folder_lock import lock_folder

        if resume is not None:
            out_dir = limits.check_dir(resume, "resume")
            meta = sw.read_meta(out_dir)
            spec_path = limits.check_text_file(out_dir / "sweep.toml", "resume")
            spec_obj = sw.SweepSpec.from_toml(spec_path)
            from wamhand_warp.sweep.runner import check_resumable

            check_resumable(out_dir, meta, spec_obj)  # sweep.json, sweep.toml, every chunk on disk
            limits.check_out_dir(out_dir, "resume", must_be_empty=False)  # writable (probe), before any work
            lock_folder(out_dir, "resume", say=_warn)  # one writer per folder: before anything is written
            given = {"spec": spec, "--param": param or None, "--mode": mode, "--samples": samples, "--seed": seed,
                     "--replicates": replicates, "--vary": vary, "--set": set_ or None, "--duration": duration,
                     "--out": out}  # fmt: skip
            for name, value in given.items():
                if value is not None:
                    _warn(f"{name} ignored: --resume continues the sweep as {out_dir}/sweep.toml defines it")
            stored = int(meta["chunk_size"])
            if chunk_size is not None and chunk_size != stored:
                _warn(f"--chunk-size {chunk_size} ignored: the sweep in {out_dir} was made with chunks of {stored}")
            chunk_size = stored
        else:
            if spec is not None:
                spec_obj = sw.SweepSpec.from_toml(limits.check_text_file(spec, "spec"))
                import dataclasses

                for name, value in {"--param": param or None, "--mode": mode, "--samples": samples, "--seed": seed,
                                    "--replicates": replicates, "--vary": vary}.items():  # fmt: skip
                    if value is not None:
                        _warn(f"{name} ignored: the spec file {spec} defines it")
                if overrides:
                    spec_obj = dataclasses.replace(spec_obj, overrides=tuple(spec_obj.overrides) + tuple(overrides))
            elif param:
                spec_obj = sw.SweepSpec.from_cli(list(param), mode=mode, samples=samples or 0, seed=seed or 0,
                                                 overrides=overrides, replicates=1 if replicates is None else replicates,
                                                 vary=vary)  # fmt: skip
                if samples is not None and spec_obj.mode == "grid":
                    raise ValueError(f"samples: --samples {samples} applies to random mode only; this sweep is a grid "
                                     f"(--mode random, or give a distribution: name=uniform(a,b))")  # fmt: skip
            else:
                raise ValueError("sweep: expected a spec file or at least one --param name=values")
            chunk_size = 64 if chunk_size is None else chunk_size
        base = _build_cfg(None, list(spec_obj.overrides), task=desc.name)
        if hasattr(mod, "check_base"):
            mod.check_base(base)
        for line in getattr(mod, "sweep_changes", lambda b: ())(base):
            _warn(line)
        need = _sweep_memory_check(spec_obj, base, chunk_size, jobs, desc, mod)
        phases.enter("device check")
        desc.preflight(base)  # device, set-up IK: before any build and before the folder
        variants = sw.variants(spec_obj)  # made lazily: a variant's dict when its chunk runs
        # every value of every parameter applies to the base config before anything is written (the
        # values that bound each parameter: each listed value, the least and greatest draw)
        for j, name in enumerate(spec_obj.names):
            for value in variants.values_to_check(j):
                sw.apply_variant(base, {name: value})
        from wamhand_warp.sweep.executors import make_executor

        executor = make_executor(jobs, ray)
        if ray is not None:
            executor.connect()  # a bad or unreachable address: one line, before the folder is made
        phases.enter("folder")
        if resume is None:
            if out is not None:
                out_dir = limits.check_out_dir(out)
            else:
                from wamhand_warp.io.run_folder import new_run_dir, os_error_line

                try:
                    out_dir = limits.check_out_dir(new_run_dir("runs", "sweep-"), must_be_empty=False)
                except OSError as exc:
                    raise limits.LimitError(os_error_line(exc, "out")) from None
            phases.on_interrupt(lambda phase, d=out_dir: limits.remove_if_empty(d))  # until its chunks start
            lock_folder(out_dir, "out", say=_warn)
        _announce(spec_obj, base, chunk_size, need, out_dir if resume else None, yes)  # every input checked: the size
    except ValueError as exc:
        _fail(str(exc))
    limits.ensure_caches(warn=_warn)
    from wamhand_warp.engines.mujoco_c import NativeBuildError
    from wamhand_warp.io.run_folder import os_error_line
    from wamhand_warp.sweep.executors import ChunkFailed

    success_title, write_sweep_manifest = mod.success_title, mod.write_sweep_manifest

    try:
        from wamhand_warp.api import sweep_runner

        # the task's chunk runner (MuJoCo's warnings of every process that runs a chunk: in the sweep folder)
        _, run_chunk, extra = sweep_runner(desc, spec_obj, base, chunk_size, out_dir)
        if run_chunk.solver == "mujoco_c":  # compiled (or found in its cache) before the first chunk
            from wamhand_warp.engines.mujoco_c import native_library

            native_library()
    except (ValueError, NativeBuildError) as exc:
        if resume is None:
            limits.remove_if_empty(out_dir)
        _fail(str(exc))
    chunk_count = -(-len(variants) // chunk_size)
    where = {"serial": "this process", "processes": f"{jobs} processes", "ray": f"Ray ({ray})"}[executor.name]
    typer.echo(f"{len(variants)} variants in {chunk_count} chunks of {chunk_size} ({run_chunk.solver}, {where}) -> {out_dir}", err=True)
    from wamhand_warp.sweep.runner import Chunks

    run_chunk_variants = Chunks(variants, chunk_size)
    per_build = [p.name for p in (sw.registry_param(n) for n in spec_obj.names) if not sw.keys.active().per_world(p)]
    if per_build:
        builds = mod.count_builds(run_chunk.base, run_chunk_variants)
        typer.echo(f"{builds} builds (one per distinct value of {', '.join(per_build)} in each chunk; "
                   f"the other parameters vary per world within a build)", err=True)  # fmt: skip
    line = mod.note(base)
    if line:
        typer.echo(line, err=True)
    progress = _SweepProgress(len(variants), lambda index: len(run_chunk_variants[index]))

    t0 = time.perf_counter()

    def manifest(status: str, **more) -> OSError | None:
        """Write the manifest; the OSError of a full disk is returned (None: written)."""
        try:
            write_sweep_manifest(out_dir, spec_obj, base, wall_time_s=time.perf_counter() - t0, executor=executor.name,
                                 status=status, **more)  # fmt: skip
        except OSError as exc:  # a full disk: the one line says enough where it is not the last write
            return exc
        except ValueError:  # sweep.json not written yet
            pass
        return None

    def stopped(status: str) -> int:
        """Chunks on disk, after the manifest says ``status``; further signals wait until it is written."""
        with _DeferSignals():
            sw.remove_partial_writes(os.path.join(out_dir, "chunks"))  # a chunk whose write the signal cut
            done = len(sw.chunk_files_done(out_dir, chunk_count))
            manifest(status, interrupted=status == "interrupted")
        return done

    # SIGINT too is set here, not left to Python's default: a process started in the background of a
    # non-interactive shell (nohup, `cmd &` in a script, some CI runners) inherits SIGINT ignored, and
    # the sweep would run to its end past a Ctrl-C / kill -INT (as `wamhand run` never does)
    old_int = signal.signal(signal.SIGINT, _raise_interrupt)
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    swept = False
    try:
        if executor.name == "serial":
            _quiet_warp()
        rows = sw.run_sweep(spec_obj, out_dir, run_chunk, chunk_size, resume=resume is not None, progress=progress,
                            executor=executor, extra_meta=extra, started=lambda: _raise_if(manifest("running")))  # fmt: skip
        swept = True
    except KeyboardInterrupt:
        done = stopped("interrupted")
        import shlex

        typer.echo(f"interrupted ({phases.signal_name()}) during {phases.signal_phase()}: {done}/{chunk_count} chunks are "
                   f"on disk in {out_dir} (a chunk cut short is not kept); resume with: wamhand sweep --resume "
                   f"{shlex.quote(str(out_dir))}", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
    except ChunkFailed as exc:
        done = stopped("failed")
        typer.echo(f"error: {exc}; {done}/{chunk_count} chunks are on disk; after a fix: wamhand sweep --resume {out_dir}", err=True)
        raise typer.Exit(code=EXIT_FAILED) from None
    except NativeBuildError as exc:
        stopped("failed")
        _fail(str(exc))
    except OSError as exc:
        if resume is None and not (out_dir / "sweep.json").exists():  # the folder was never a sweep: nothing kept
            (out_dir / "sweep.toml").unlink(missing_ok=True)
            sw.remove_partial_writes(out_dir)
            limits.remove_if_empty(out_dir / "chunks")
            limits.remove_if_empty(out_dir)
            _fail(f"{os_error_line(exc, 'sweep')}; nothing written")
        done = stopped("failed")
        typer.echo(f"error: {os_error_line(exc, 'sweep')}; {done}/{chunk_count} chunks are on disk; "
                   f"after a fix: wamhand sweep --resume {out_dir}", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_BAD_INPUT) from None
    except ValueError as exc:
        if resume is None and not (out_dir / "sweep.json").exists():
            limits.remove_if_empty(out_dir / "chunks")
            limits.remove_if_empty(out_dir)
        _fail(str(exc))
    finally:
        progress.close()
        if (progress.first is not None and progress.ran > progress.first[1]  # the next sweep's estimate, from
                and chunk_size * base.run_duration >= 10.0):  # chunks long enough that their build is not the rate
            from wamhand_warp.sweep.size import remember_rate  # the chunks after the first, their wall time

            remember_rate(run_chunk.solver, (progress.ran - progress.first[1]) * base.run_duration,
                          time.perf_counter() - progress.first[0], chunk_size * base.run_duration)  # fmt: skip
        from wamhand_warp.engines import mujoco_log

        mujoco_log.restore()  # a serial sweep's chunks routed this process's MuJoCo log
        late = None
        if swept:  # from here on a signal is recorded, not raised: the executor shuts down, the figures and
            # the manifest are finished, then the command exits 130 (no gap between the two handlers)
            late = _DeferSignals().__enter__()
            late._old.update({signal.SIGINT: old_int, signal.SIGTERM: old_term})
        else:
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGTERM, old_term)
        if hasattr(executor, "shutdown"):
            executor.shutdown()
    try:
        phases.enter("outputs")
        _report_of_sweep(rows, spec_obj, base, out_dir, success_title)
        lost = manifest("interrupted" if late.signal else "completed", interrupted=bool(late.signal))
    finally:
        late.__exit__(None, None, None)
    if lost is not None:
        typer.echo(f"error: {os_error_line(lost, 'manifest', out_dir)}; the results in {sw.results_path(out_dir)} are "
                   f"whole, but manifest.json still says \"running\"", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_BAD_INPUT)
    typer.echo(f"results in {sw.results_path(out_dir)}  (Python: wamhand_warp.load_sweep({str(out_dir)!r}))")
    _say_mujoco_log(out_dir)
    if late.signal:
        typer.echo(f"interrupted ({signal.Signals(late.signal).name}) while drawing the figures: the results are complete", err=True)
        raise typer.Exit(code=EXIT_INTERRUPTED)


def _announce(spec, base, chunk_size: int, need: int, folder, yes: bool) -> None:
    """The size line (variants, chunks, estimated time, memory) before anything is built; over an hour
    of estimate, without --yes, a wait of 5 s that Ctrl-C ends with nothing written."""
    from wamhand_warp import phases
    from wamhand_warp.sweep import size

    n = spec.variant_count
    seconds, source = size.estimate(n, base.run_duration, base.sim.resolved_solver(), chunk_size, folder or None)
    typer.echo(size.size_line(n, chunk_size, base.run_duration, seconds, source, need), err=True)
    phases.enter("size line")
    if size.is_big(seconds) and not yes:
        typer.echo(f"this sweep is estimated at more than {size.BIG_SWEEP_S / 3600:g} h: it starts in {size.WAIT_S:g} s "
                   f"(Ctrl-C stops it, nothing written; --yes skips this wait)", err=True)  # fmt: skip
        phases.enter("size wait")
        time.sleep(size.WAIT_S)


def _raise_if(exc: BaseException | None) -> None:
    """A manifest saying "running" that cannot be written stops the sweep before its first chunk."""
    if exc is not None:
        raise exc


def _report_of_sweep(rows, spec_obj, base, out_dir, success_title) -> None:
    """The failure table and one success figure per parameter. The results are on disk already: a
    table or figure that fails is a warning naming it (the sweep still ends as completed)."""
    from wamhand_warp import sweep as sw

    try:
        typer.echo(sw.failure_table(rows, sort_by="object_slip_m" if rows and "object_slip_m" in rows[0] else None))
    except Exception as exc:  # noqa: BLE001 - any failure of the summary: the results stay whole
        _warn(f"failure table not printed ({type(exc).__name__}: {' '.join(str(exc).split())[:160]}); "
              f"the results are in {sw.results_path(out_dir)}")  # fmt: skip
    for name in spec_obj.names:
        path = out_dir / "figures" / f"success_vs_{name}.png"
        try:
            from wamhand_warp.io.figures import plot_sweep

            plot_sweep(rows, name, path, title=success_title(base, name))
        except Exception as exc:  # noqa: BLE001 - a figure is a view of the results, never their end
            _warn(f"figure {path} not drawn ({type(exc).__name__}: {' '.join(str(exc).split())[:160]}); "
                  f"the results are complete")  # fmt: skip


@sweep_app.command("params")
def params(
    grep: str | None = typer.Argument(None, help=_h("Only keys containing this text, e.g. friction or controller.")),
    task: str | None = typer.Option(None, "--task", metavar="NAME", help=_h("The task whose keys to list (wamhand tasks). Default: case_study.")),
) -> None:
    """Every parameter a sweep may vary (``--param NAME=VALUES``): the task's short names, then every
    config key whose values are numbers, booleans, strings of a closed set or tuples; with its unit,
    range or choices, and whether it varies per world (one batch) or per build (one build per value)."""
    from wamhand_warp.sweep import keys
    from wamhand_warp.tasks.registry import use_task

    try:
        use_task(task)
    except ValueError as exc:
        _fail(str(exc))
    cat = keys.active()
    rows = [p for p in cat.keys() if grep is None or grep in p.name or any(grep in q for q in p.paths)]
    if not rows:
        _fail(f"sweep params: no parameter contains {grep!r}")
    typer.echo(f"{len(rows)} sweep parameters of the task {cat.task} (--param NAME=VALUES; short names first)")
    for p in rows:
        if p.kind == "choice":
            allowed = " | ".join(map(str, p.choices))
        elif p.kind == "bool":
            allowed = "true | false"
        else:
            lo = "-inf" if p.low == -float("inf") else f"{p.low:g}"
            hi = "inf" if p.high == float("inf") else f"{p.high:g}"
            allowed = f"[{lo}, {hi}]" + (f" x{p.length}" if p.kind == "tuple" else "") + (" integer" if p.kind == "integer" else "")
        how = "per world" if cat.per_world(p) else "per build"
        alias = f" -> {', '.join(p.paths)}" + (f" ({p.apply})" if p.apply != "set" else "") if p.name in cat.aliases else ""
        typer.echo(f"  {p.name}{alias}  {allowed} {p.unit}  {how}".rstrip() + (f"  {p.doc}" if p.doc else ""))


@sweep_app.command("replay", context_settings={"ignore_unknown_options": True})  # `replay DIR -1` reaches the id check
def replay(
    folder: str | None = typer.Argument(None, metavar="DIR", show_default=False, help=_h("The sweep folder (it has sweep.json).")),
    variant: str | None = typer.Argument(None, metavar="VARIANT", show_default=False, help=_h("The row's id (the id column of results.parquet).")),
    out: str | None = typer.Option(None, "--out", metavar="DIR", help=_h("Output folder of the replayed run. Default: <DIR>/replay-<VARIANT>.")),
    alone: bool = typer.Option(False, "--alone", show_default=False, help=_h("Run the variant as a batch of one world instead of rerunning its chunk (exact only where the engine does not depend on the batch size). Default: off (its chunk).")),
    rerun: bool = typer.Option(True, "--rerun/--no-rerun", show_default=False, help=_h("Write recording.rrd when the chunk recorded the scene (<= 4 worlds). Default: --rerun.")),
) -> None:
    """Rerun one row of a sweep as a run folder (config, summary, time series, figures) and say
    whether its metrics equal the row's bit for bit."""
    args = [a for a in (folder, variant) if a is not None]
    _replay(args, out, alone, rerun)


def _replay_manifest(dest, meta: dict, status: str, **extra) -> OSError | None:
    """The replay folder's manifest.json (``running`` first; ``interrupted`` / ``failed``; the replay's
    own outputs write ``completed``); the OSError when it cannot be written (None: written)."""
    from wamhand_warp.io.manifest import write_manifest

    try:
        write_manifest(dest, cfg_hash=str(meta.get("base_cfg_hash", "")), seed=0, device=str(meta.get("device", "")),
                       wall_time_s=0.0, status=status, extra={"kind": "replay", **extra})  # fmt: skip
        return None
    except OSError as exc:
        return exc


def _replay_stopped(dest, meta: dict, phase: str) -> str:
    """After an interrupt: nothing but the manifest (and MuJoCo's log) in ``dest`` -> removed; else the
    manifest says "interrupted". Returns what was left, for the one line."""
    from wamhand_warp.engines.mujoco_log import LOG_NAME
    from wamhand_warp.io import limits

    kept = [p for p in dest.iterdir() if p.name not in ("manifest.json", LOG_NAME) and not p.name.endswith(".tmp")]
    if not kept:
        for name in ("manifest.json", LOG_NAME):
            (dest / name).unlink(missing_ok=True)
        for tmp in dest.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)
        limits.remove_if_empty(dest)
        return f"nothing written (no folder {dest})"
    for tmp in dest.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
    if _replay_manifest(dest, meta, "interrupted", interrupted_while=phase) is None:
        return f"the replay in {dest} is incomplete (its files are whole; manifest.json says \"interrupted\")"
    return f"the replay in {dest} is incomplete (its files are whole; manifest.json could not be rewritten)"


def _replay(args: list[str], out: str | None, alone: bool, rerun: bool) -> None:
    from wamhand_warp import phases
    from wamhand_warp.io import limits

    phases.enter("config")
    try:
        if len(args) != 2:
            raise ValueError(f"replay: expected DIR VARIANT, got {' '.join(args) or 'nothing'}")
        folder = limits.check_dir(args[0], "replay")
        limits.check_file(folder / "sweep.json", "replay")
        try:
            vid = int(args[1])
        except ValueError:
            raise ValueError(f"variant: expected an integer id, got {args[1]!r}") from None
        from wamhand_warp import sweep as sw
        from wamhand_warp.sweep.runner import check_meta

        meta = sw.read_meta(folder)
        check_meta(folder, meta)
        from wamhand_warp.tasks.registry import use_task

        use_task(meta.get("task"))  # the sweep's names resolve through its task's keys
        limits.check_text_file(folder / "sweep.toml", "replay")
        if not 0 <= vid < int(meta["variant_count"]) and (vid < 0 or not sw.refine.locate(
                sw.SweepSpec.from_toml(folder / "sweep.toml"), folder, int(meta["chunk_size"]), vid)):
            raise ValueError(f"variant: expected an id in [0, {int(meta['variant_count']) - 1}] or one "
                             f"`wamhand sweep refine` added, got {vid}")  # fmt: skip
        chunk_path = folder / "chunks" / sw.chunk_name(vid // int(meta["chunk_size"]))
        if chunk_path.is_file() and chunk_path.suffix == ".parquet":  # a damaged chunk: its name and the fix
            from wamhand_warp.io.readers import read_parquet_rows

            read_parquet_rows(chunk_path, f"delete it and resume: rm {chunk_path} && wamhand sweep --resume {folder}")
        phases.enter("folder")
        dest = limits.check_out_dir(out if out is not None else folder / f"replay-{vid}")
        from wamhand_warp.io.folder_lock import lock_folder

        lock_folder(dest, "out", say=_warn)
    except ValueError as exc:
        _fail(str(exc))
    token = phases.on_interrupt(lambda phase: _replay_stopped(dest, meta, phase))
    failed = _replay_manifest(dest, meta, "running", variant=vid)
    if failed is not None:  # the errno's own words (a full disk, an I/O error, a read-only folder)
        from wamhand_warp.io.run_folder import os_error_line

        limits.remove_if_empty(dest)
        _fail(os_error_line(failed, "replay", dest))
    _quiet_warp()
    import importlib

    from wamhand_warp.tasks.registry import use_task

    replay = importlib.import_module(use_task(meta.get("task")).sweep).replay

    typer.echo(f"replaying variant {vid} of {folder} ({'alone' if alone else 'its chunk'}) -> {dest}", err=True)
    from wamhand_warp.engines.mujoco_c import NativeBuildError
    from wamhand_warp.io.run_folder import os_error_line

    limits.ensure_caches(warn=_warn)
    from wamhand_warp.engines import mujoco_log

    try:
        mujoco_log.keep_in(dest)  # MuJoCo's warnings into the replay's folder, as a run's
        row, metrics, diff = replay(folder, vid, dest, alone=alone, rerun=rerun)
    except (ValueError, NativeBuildError) as exc:
        phases.done(token)
        (dest / "manifest.json").unlink(missing_ok=True)
        limits.remove_if_empty(dest)
        _fail(str(exc))
    except KeyboardInterrupt:
        phases.done(token)
        with _DeferSignals():
            left = _replay_stopped(dest, meta, phases.current())
        typer.echo(f"interrupted ({phases.signal_name()}) during {phases.current()}: {left}", err=True)
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
    except Exception as exc:  # noqa: BLE001 - a fault of the machine (full disk: h5py says RuntimeError too)
        phases.done(token)
        line = os_error_line(exc, "replay", dest)
        for tmp in dest.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)
        kept = _replay_manifest(dest, meta, "failed", error=line) is None
        typer.echo(f"error: {line}; the replay in {dest} is incomplete (every file in it is whole; manifest.json says "
                   f"\"{'failed' if kept else 'running'}\")", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_BAD_INPUT) from None
    finally:
        mujoco_log.restore()
    phases.done(token)
    _say_mujoco_log(dest)
    if diff:
        typer.echo(f"metrics differ from the row in {len(diff)} column(s), first: {diff[0][0]} row={diff[0][1]!r} replay={diff[0][2]!r}")
    else:
        from wamhand_warp.sweep import ID_COLUMNS

        n = sum(1 for k in row if k not in ID_COLUMNS and not k.startswith("param."))
        typer.echo(f"metrics equal the row bit for bit ({n} metric columns compared); outputs in {dest}")


# -------------------------------------------------------------------------------------------- bench
