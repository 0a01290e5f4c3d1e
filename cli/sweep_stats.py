"""``wamhand sweep report`` and ``wamhand sweep refine``: the statistics of a sweep folder, and more
variants where its outcome changes."""

from __future__ import annotations

import os

import typer
from wamhand_warp.cli.app import EXIT_FAILED, EXIT_INTERRUPTED, _build_cfg, _fail, _h, _quiet_warp, _warn
from wamhand_warp.cli.sweep import sweep_app


def _finished_sweep(folder: str | None, what: str):
    """``(dir, spec, meta)`` of a finished sweep folder, or ValueError naming what is missing."""
    from wamhand_warp import sweep as sw
    from wamhand_warp.io import limits
    from wamhand_warp.sweep.runner import check_meta

    if folder is None:
        raise ValueError(f"{what}: expected a sweep folder DIR")
    out = limits.check_dir(folder, what)
    limits.check_file(out / "sweep.json", what)
    meta = sw.read_meta(out)
    check_meta(out, meta)
    from wamhand_warp.tasks.registry import use_task

    use_task(meta.get("task"))  # the sweep's names resolve through its task's keys
    spec = sw.SweepSpec.from_toml(limits.check_text_file(out / "sweep.toml", what))
    if not sw.results_path(out).is_file():
        done = len(sw.chunk_files_done(out, int(meta["chunk_count"])))
        raise ValueError(f"{what}: {out} is unfinished ({done}/{meta['chunk_count']} chunks); "
                         f"finish it with: wamhand sweep --resume {out}")  # fmt: skip
    return out, spec, meta


def _boundary_of(spec):
    from wamhand_warp.tasks.case_study.boundary import static_friction_boundary

    base = _build_cfg(None, list(spec.overrides))
    return lambda a, b, xs: static_friction_boundary(base, a, b, xs)


@sweep_app.command("report")
def report(
    folder: str | None = typer.Argument(None, metavar="DIR", show_default=False, help=_h("The sweep folder (finished; refined rows count too).")),
    map_: str | None = typer.Option(None, "--map", metavar="X,Y", help=_h("The two parameters of the held-fraction map. Default: the first two swept.")),
) -> None:
    """Write report.md, report.json and figures/report_*.png: held fraction per cell (95 % Wilson),
    mean and bootstrap 95 % CI of twist, slip, y error and least margin per cell, main effects, Sobol
    indices (--mode sobol sweeps), and the held-fraction map of two parameters with its 50 % contour."""
    from wamhand_warp.sweep import refine as rf
    from wamhand_warp.sweep.report import write_report

    try:
        out, spec, _ = _finished_sweep(folder, "report")
        pair = None
        if map_ is not None:
            pair = tuple(p.strip() for p in map_.split(","))
            if len(pair) != 2 or any(p not in spec.names for p in pair) or pair[0] == pair[1]:
                raise ValueError(f"map: expected two distinct swept parameters X,Y from {', '.join(spec.names)}, got {map_!r}")
        rows = rf.all_rows(out)
        boundary = _boundary_of(spec)
    except ValueError as exc:
        _fail(str(exc))
    try:
        rep = write_report(out, rows, spec, map_params=pair, boundary=boundary, warn=_warn)
    except OSError as exc:
        from wamhand_warp.io.run_folder import os_error_line

        _fail(os_error_line(exc, "report"))
    n_cells = len(rep["cells"])
    typer.echo(f"{rep['variants']} variants in {n_cells} cells" + (f" ({rep['refined_variants']} refined)" if rep["refined_variants"] else ""))
    for name, e in rep["main_effects"].items():
        hr = "-" if e["held_range"] is None else f"{e['held_range']:.2f}"
        tr = "-" if e["twist_range"] is None else f"{e['twist_range']:.2f} deg"
        typer.echo(f"  main effect of {name}: held range {hr}, twist range {tr}")
    for outp, s in rep.get("sobol", {}).items():
        if not isinstance(s, dict) or "indices" not in s:
            continue
        if s["variance"] is None:
            typer.echo(f"  Sobol ({outp}): no variance, every design point alike")
            continue
        for n, d in s["indices"].items():
            typer.echo(f"  Sobol ({outp}) {n}: S1 {d['S1']:.3f} [{d['S1_ci'][0]:.3f}, {d['S1_ci'][1]:.3f}]  "
                       f"ST {d['ST']:.3f} [{d['ST_ci'][0]:.3f}, {d['ST_ci'][1]:.3f}]")  # fmt: skip
    if "map" in rep:
        typer.echo(f"  map {rep['map']['y']} over {rep['map']['x']}: {len(rep['map'].get('contour_50', []))} 50 % contour line(s)")
    typer.echo(f"report in {out / 'report.md'} and {out / 'report.json'}; figures: {', '.join(rep['figures']) or 'none'}")


@sweep_app.command("refine")
def refine(
    folder: str | None = typer.Argument(None, metavar="DIR", show_default=False, help=_h("The sweep folder (finished).")),
    param: str | None = typer.Option(None, "--param", metavar="NAME", help=_h("The swept parameter to bisect along. Default: none (required).")),
    budget: int = typer.Option(8, "--budget", metavar="N", show_default=False, help=_h("Variants to add at most (each point costs the sweep's replicates). Default: 8.")),
    jobs: int = typer.Option(1, "--jobs", metavar="N", show_default=False, help=_h("Local worker processes. Default: 1 (this process).")),
    ray: str | None = typer.Option(None, "--ray", metavar="ADDRESS", help=_h("Run the chunks as Ray tasks (as wamhand sweep --ray). Default: none.")),
) -> None:
    """Add variants where neighbouring outcomes along --param differ (bisection of grid edges), in the
    same folder (refine/, refine.json; results.parquet rewritten with every row), and print the
    held/not-held boundary interval. A variant on disk is never run again; run the same command again
    to finish a cut refinement or to refine further."""
    from wamhand_warp import config as cfgmod
    from wamhand_warp import sweep as sw
    from wamhand_warp.sweep import refine as rf

    try:
        out, spec, meta = _finished_sweep(folder, "refine")
        if param is None:
            raise ValueError(f"param: expected --param NAME, one of {', '.join(spec.names)}")
        if param not in spec.names:
            raise ValueError(f"param: {param!r} is not swept in {out}; swept: {', '.join(spec.names)}")
        if budget < spec.replicates:
            raise ValueError(f"budget: expected an integer >= {spec.replicates} (each point costs {spec.replicates} replicate(s)), got {budget}")
        if jobs < 1:
            raise ValueError(f"jobs: expected an integer >= 1, got {jobs}")
        base = _build_cfg(None, list(spec.overrides))
        from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks, check_base

        check_base(base)
        if meta.get("base_cfg_hash") not in (None, cfgmod.config_hash(base)):
            _warn(f"the base config rebuilt from {out / 'sweep.toml'} differs from the sweep's (its defaults changed "
                  f"since): the added rows may not compare with the others")  # fmt: skip
        from wamhand_warp.engines.mujoco_log import LOG_NAME
        from wamhand_warp.sweep.executors import make_executor

        chunk_size = int(meta["chunk_size"])
        run_chunk = CaseStudyChunks(base, chunk_size, spec.names, mujoco_log=os.path.join(os.path.abspath(out), LOG_NAME))
        executor = make_executor(jobs, ray)
        if ray is not None:
            executor.connect()
    except ValueError as exc:
        _fail(str(exc))
    from wamhand_warp.sweep.executors import ChunkFailed
    from wamhand_warp.sweep.runner import table_metadata

    if executor.name == "serial":
        _quiet_warp()

    def progress(rnd: int, added: int, total: int) -> None:
        typer.echo(f"  round {rnd + 1}: {added}/{total} variants added", err=True)

    try:
        res = rf.refine(spec, out, run_chunk, chunk_size, param, budget, executor=executor, progress=progress,
                        metadata=table_metadata(spec))  # fmt: skip
    except KeyboardInterrupt:
        typer.echo(f"interrupted: the refinement's finished chunks are on disk in {out / rf.REFINE_DIR}; "
                   f"run the same command again to finish it", err=True)  # fmt: skip
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
    except ChunkFailed as exc:
        typer.echo(f"error: {exc}; the refinement's finished chunks are on disk; run the same command again after a fix", err=True)
        raise typer.Exit(code=EXIT_FAILED) from None
    except ValueError as exc:
        _fail(str(exc))
    finally:
        from wamhand_warp.engines import mujoco_log

        mujoco_log.restore()
        if hasattr(executor, "shutdown"):
            executor.shutdown()
    unit = sw.registry_param(param).unit
    typer.echo(f"{res['added']} variants added ({res['rounds']} round(s) in all); {rf.boundary_line(res, unit)}")
    for line in res["lines"] if len(res["lines"]) > 1 else []:
        at = ", ".join(f"{k}={v:.4g}" for k, v in line["at"].items())
        iv = "none: " + line["why"] if line["interval"] is None else f"[{line['interval'][0]:.6g}, {line['interval'][1]:.6g}]"
        typer.echo(f"  at {at}: {iv}")
    typer.echo(f"results in {sw.results_path(out)}; wamhand sweep report {out}")
