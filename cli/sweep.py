"""``wamhand sweep``: batched robustness sweeps (run, resume, replay) on this process, a pool or Ray."""

from __future__ import annotations

import signal
import time
from datetime import datetime
from pathlib import Path

import typer
from wamhand_warp.cli.app import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    Mode,
    _build_cfg,
    _fail,
    _h,
    _quiet_warp,
    _raise_interrupt,
    _warn,
    app,
)


def _sweep_memory_check(spec, base, chunk_size: int, jobs: int) -> None:
    from wamhand_warp.io import limits
    from wamhand_warp.tasks.case_study.sweep_chunks import SWEEP_RECORD_RATE_HZ

    n = spec.variant_count
    worlds = max(1, min(chunk_size, n))
    rate = min(base.record_rate_hz, SWEEP_RECORD_RATE_HZ)
    chunk = limits.run_bytes(worlds, base.run_duration, base.sim.dt, rate, False)
    need = limits.sweep_bytes(n, chunk_size, jobs, chunk)
    table = n * limits.SWEEP_BYTES_PER_VARIANT
    if table >= max(1, jobs) * chunk:
        field = "replicates" if spec.replicates > spec.point_count else ("samples" if spec.mode == "random" else "params")
        value = f"{n} variants" + (f" ({spec.point_count} points x {spec.replicates} replicates)" if spec.replicates > 1 else "")
    elif limits.run_bytes(worlds, 1.0, base.sim.dt, rate, False) >= limits.run_bytes(1, base.run_duration, base.sim.dt, rate, False):
        field, value = "chunk-size", f"{worlds} worlds x {max(1, jobs)} job(s)"
    else:
        field, value = "duration", f"{base.run_duration:g} s x {rate:g} Hz x {worlds} worlds x {max(1, jobs)} job(s)"
    limits.check_memory(field, value, need)


@app.command(context_settings={"allow_interspersed_args": True})
def sweep(
    spec: str | None = typer.Argument(None, help=_h("Sweep spec TOML (or use --param); or 'replay' DIR VARIANT.")),
    replay_args: list[str] | None = typer.Argument(None, help=_h("With replay: the sweep folder and the variant id."), show_default=False),
    param: list[str] = typer.Option([], "--param", help=_h("name=values, e.g. object_mass=[0.2,0.5] or friction=grid(0.3,1,8).")),
    mode: Mode | None = typer.Option(None, "--mode", help=_h("grid or random (default: grid, random if a distribution).")),
    samples: int | None = typer.Option(None, "--samples", help=_h("Number of random samples (random mode).")),
    replicates: int | None = typer.Option(None, "--replicates", help=_h("Independent noise/randomization seeds per parameter point (default 1).")),
    seed: int | None = typer.Option(None, "--seed", help=_h("Sweep seed: random sampling and every row's seed (default 0).")),
    out: str | None = typer.Option(None, "--out", help=_h("Output folder (default: runs/sweep-<timestamp>; with replay: <DIR>/replay-<id>).")),
    resume: str | None = typer.Option(None, "--resume", help=_h("Finish the sweep in this folder (only missing chunks; chunk size etc. from its sweep.json).")),
    chunk_size: int | None = typer.Option(None, "--chunk-size", help=_h("Variants per batched run (worlds per chunk; default 64).")),
    set_: list[str] = typer.Option([], "--set", help=_h("Override of the base configuration, kept in the spec (repeatable).")),
    duration: float | None = typer.Option(None, "--duration", help=_h("Simulated time per variant [s] (kept in the spec).")),
    jobs: int = typer.Option(1, "--jobs", help=_h("Local worker processes (a stdlib process pool; Warp runs a CPU kernel on one core).")),
    ray: str | None = typer.Option(None, "--ray", help=_h("Run the chunks as Ray tasks: auto (a running cluster), local, or an address (ray://host:10001). Needs .[ray].")),
    alone: bool = typer.Option(False, "--alone", help=_h("With replay: run the variant as a batch of one world instead of rerunning its chunk.")),
    rerun: bool = typer.Option(True, "--rerun/--no-rerun", help=_h("With replay: write recording.rrd when the scene was recorded.")),
) -> None:
    """Run many variants of the case study as batched worlds; write results.parquet and a failure table.

    `wamhand sweep replay DIR VARIANT` reruns one row as a run folder and compares its metrics.
    Ctrl-C stops after the finished chunks (they are on disk) and prints the resume command, exit 130.
    """
    from wamhand_warp import sweep as sw
    from wamhand_warp.io import limits

    if spec == "replay":
        _replay(replay_args or [], out, alone, rerun)
        return
    try:
        if replay_args:
            raise ValueError(f"sweep: unexpected extra argument(s) {' '.join(replay_args)!r} (replay takes DIR VARIANT)")
        if jobs < 1:
            raise ValueError(f"jobs: expected an integer >= 1, got {jobs}")
        if chunk_size is not None and chunk_size < 1:
            raise ValueError(f"chunk-size: expected an integer >= 1, got {chunk_size}")
        if duration is not None:
            limits.finite_positive("duration", duration)
        overrides = list(set_) + ([f"duration={float(duration)!r}"] if duration is not None else [])
        if resume is not None:
            out_dir = limits.check_dir(resume, "resume")
            meta = sw.read_meta(out_dir)
            spec_path = limits.check_file(out_dir / "sweep.toml", "resume")
            limits.check_out_dir(out_dir, "resume", must_be_empty=False)  # writable (probe), before any work
            spec_obj = sw.SweepSpec.from_toml(spec_path)
            given = {"spec": spec, "--param": param or None, "--mode": mode, "--samples": samples, "--seed": seed,
                     "--replicates": replicates, "--set": set_ or None, "--duration": duration, "--out": out}  # fmt: skip
            for name, value in given.items():
                if value is not None:
                    _warn(f"{name} ignored: --resume continues the sweep as {out_dir}/sweep.toml defines it")
            stored = int(meta["chunk_size"])
            if chunk_size is not None and chunk_size != stored:
                _warn(f"--chunk-size {chunk_size} ignored: the sweep in {out_dir} was made with chunks of {stored}")
            chunk_size = stored
        else:
            if spec is not None:
                spec_obj = sw.SweepSpec.from_toml(limits.check_file(spec, "spec"))
                import dataclasses

                for name, value in {"--param": param or None, "--mode": mode, "--samples": samples, "--seed": seed,
                                    "--replicates": replicates}.items():  # fmt: skip
                    if value is not None:
                        _warn(f"{name} ignored: the spec file {spec} defines it")
                if overrides:
                    spec_obj = dataclasses.replace(spec_obj, overrides=tuple(spec_obj.overrides) + tuple(overrides))
            elif param:
                spec_obj = sw.SweepSpec.from_cli(list(param), mode=mode, samples=samples or 0, seed=seed or 0,
                                                 overrides=overrides, replicates=1 if replicates is None else replicates)  # fmt: skip
            else:
                raise ValueError("sweep: expected a spec file or at least one --param name=values")
            chunk_size = 64 if chunk_size is None else chunk_size
        base = _build_cfg(None, list(spec_obj.overrides))
        from wamhand_warp.tasks.case_study.sweep_chunks import check_base

        check_base(base)
        _sweep_memory_check(spec_obj, base, chunk_size, jobs)
        variants = sw.variants(spec_obj)
        # check every variant applies to the base config before anything is written
        for v in variants:
            sw.apply_variant(base, v["params"])
        from wamhand_warp.sweep.executors import make_executor

        executor = make_executor(jobs, ray)
        if resume is None:
            out_dir = limits.check_out_dir(out if out is not None else Path("runs") / datetime.now().strftime("sweep-%Y%m%d-%H%M%S"))
    except ValueError as exc:
        _fail(str(exc))
    from wamhand_warp.sweep.executors import ChunkFailed
    from wamhand_warp.tasks.case_study.sweep_chunks import (
        CaseStudyChunks,
        success_title,
        sweep_extra_meta,
        write_sweep_manifest,
    )

    try:
        run_chunk = CaseStudyChunks(base, chunk_size, spec_obj.names)
    except ValueError as exc:
        limits.remove_if_empty(out_dir)
        _fail(str(exc))
    chunk_count = -(-len(variants) // chunk_size)
    where = {"serial": "this process", "processes": f"{jobs} processes", "ray": f"Ray ({ray})"}[executor.name]
    typer.echo(f"{len(variants)} variants in {chunk_count} chunks of {chunk_size} ({run_chunk.solver}, {where}) -> {out_dir}", err=True)
    state = {"done": 0, "failed": 0, "ran": 0, "t0": time.perf_counter()}

    def progress(index: int, count: int, ran: bool) -> None:
        n = len(run_chunk_variants[index])
        state["done"] += n
        if ran:
            state["ran"] += n
        el = time.perf_counter() - state["t0"]
        left = (len(variants) - state["done"]) * el / state["ran"] if state["ran"] else None
        typer.echo(f"  chunk {index + 1}/{count}: variants {state['done']}/{len(variants)}"
                   f"{'' if ran else ' (chunk already on disk)'}  elapsed {el:.0f} s  left ~{'?' if left is None else f'{left:.0f} s'}",
                   err=True)  # fmt: skip

    run_chunk_variants = [variants[i : i + chunk_size] for i in range(0, len(variants), chunk_size)]
    extra = sweep_extra_meta(base, chunk_size, base.run_duration, spec_obj.names)
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    t0 = time.perf_counter()
    try:
        if executor.name == "serial":
            _quiet_warp()
        rows = sw.run_sweep(spec_obj, out_dir, run_chunk, chunk_size, resume=resume is not None, progress=progress,
                            executor=executor, extra_meta=extra)  # fmt: skip
    except KeyboardInterrupt:
        done = len(sw.chunk_files_done(out_dir, chunk_count))
        write_sweep_manifest(out_dir, spec_obj, base, wall_time_s=time.perf_counter() - t0, executor=executor.name,
                             interrupted=True)  # fmt: skip
        typer.echo(f"interrupted: {done}/{chunk_count} chunks are on disk in {out_dir}; "
                   f"resume with: wamhand sweep --resume {out_dir}", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
    except ChunkFailed as exc:
        done = len(sw.chunk_files_done(out_dir, chunk_count))
        typer.echo(f"error: {exc}; {done}/{chunk_count} chunks are on disk; after a fix: wamhand sweep --resume {out_dir}", err=True)
        raise typer.Exit(code=EXIT_FAILED) from None
    except ValueError as exc:
        _fail(str(exc))
    finally:
        signal.signal(signal.SIGTERM, old_term)
        if hasattr(executor, "shutdown"):
            executor.shutdown()
    write_sweep_manifest(out_dir, spec_obj, base, wall_time_s=time.perf_counter() - t0, executor=executor.name)
    typer.echo(sw.failure_table(rows, sort_by="object_slip_m"))
    from wamhand_warp.io.figures import plot_sweep

    for name in spec_obj.names:
        plot_sweep(rows, name, out_dir / "figures" / f"success_vs_{name}.png", title=success_title(base, name))
    typer.echo(f"results in {sw.results_path(out_dir)}  (Python: wamhand_warp.load_sweep({str(out_dir)!r}))")


def _replay(args: list[str], out: str | None, alone: bool, rerun: bool) -> None:
    from wamhand_warp.io import limits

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

        meta = sw.read_meta(folder)
        if not 0 <= vid < int(meta["variant_count"]):
            raise ValueError(f"variant: expected an id in [0, {int(meta['variant_count']) - 1}], got {vid}")
        dest = limits.check_out_dir(out if out is not None else folder / f"replay-{vid}")
    except ValueError as exc:
        _fail(str(exc))
    _quiet_warp()
    from wamhand_warp.tasks.case_study.sweep_chunks import replay

    typer.echo(f"replaying variant {vid} of {folder} ({'alone' if alone else 'its chunk'}) -> {dest}", err=True)
    try:
        row, metrics, diff = replay(folder, vid, dest, alone=alone, rerun=rerun)
    except ValueError as exc:
        limits.remove_if_empty(dest)
        _fail(str(exc))
    if diff:
        typer.echo(f"metrics differ from the row in {len(diff)} column(s), first: {diff[0][0]} row={diff[0][1]!r} replay={diff[0][2]!r}")
    else:
        from wamhand_warp.sweep import ID_COLUMNS

        n = sum(1 for k in row if k not in ID_COLUMNS and not k.startswith("param."))
        typer.echo(f"metrics equal the row bit for bit ({n} metric columns compared); outputs in {dest}")


# -------------------------------------------------------------------------------------------- bench
