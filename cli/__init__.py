"""The ``wamhand`` command line (typer). Thin: each command builds a config and calls the library.

Warp and Newton are imported inside the commands, so ``wamhand --help`` is instant. Bad input
(a ``ValueError`` from a config) becomes one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import dataclasses
import sys
from datetime import datetime
from pathlib import Path

import typer

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    help="wamhand: batched WAM 7-DOF + BarrettHand BH8-280 simulator (Warp + Newton).",
)


def _fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=2)


def _quiet_warp() -> None:
    import warnings

    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    warnings.filterwarnings("ignore", message=".*CUDA driver.*")


def _build_cfg(config: Path | None, sets: list[str], **fields):
    """ExperimentCfg from a TOML file, ``--set`` overrides, then the explicit options (None = keep)."""
    from wamhand_warp import config as cfgmod
    from wamhand_warp.experiment import ExperimentCfg

    if config is not None:
        if not config.is_file():
            raise ValueError(f"config: no such file {str(config)!r}")
        cfg = cfgmod.load_toml(ExperimentCfg, config)
    else:
        cfg = ExperimentCfg()
    cfg = cfgmod.apply_overrides(cfg, list(sets))
    for path, value in fields.items():
        if value is not None:
            cfg = cfgmod.replace_path(cfg, path, value)
    return cfg


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"out: {str(out)!r} exists and is not empty; choose a new folder")


@app.command()
def run(
    out: Path | None = typer.Option(None, "--out", help="Output folder (default: runs/<timestamp>)."),
    config: Path | None = typer.Option(None, "--config", help="TOML file of any scene/sim/sensors/controller/scenario value."),
    set_: list[str] = typer.Option([], "--set", help="Override, e.g. --set scene.object_mass=0.5 (repeatable)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of sensor noise and randomized variants."),
    device: str | None = typer.Option(None, "--device", help='Warp device: "cpu" or "cuda:0".'),
    world_count: int | None = typer.Option(None, "--world-count", help="N copies (randomized if scenario.randomize)."),
    duration: float | None = typer.Option(None, "--duration", help="Simulated time [s] (default: the case study's 40 s)."),
    solver: str | None = typer.Option(None, "--solver", help="auto | mujoco_cpu | mujoco_warp."),
    rerun: bool = typer.Option(True, "--rerun/--no-rerun", help="Write recording.rrd (rerun)."),
) -> None:
    """Run the paper's case study (grasp 0-24 s, motion with pushes 24-40 s, table press) and write its outputs."""
    try:
        cfg = _build_cfg(config, set_, **{"sim.seed": seed, "sim.device": device, "sim.world_count": world_count,
                                         "sim.solver": solver, "duration": duration})  # fmt: skip
        out = out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
        _check_out(out)
    except ValueError as exc:
        _fail(str(exc))
    _quiet_warp()
    from wamhand_warp.experiment import CaseStudy, write_outputs
    from wamhand_warp.scene import scene_mjcf

    typer.echo(f"building {cfg.sim.world_count} world(s) on {cfg.sim.device} ({cfg.sim.resolved_solver()}) ...", err=True)
    try:
        case = CaseStudy(cfg)
    except ValueError as exc:
        _fail(str(exc))
    result = _run_with_progress(case.run, cfg.run_duration, cfg.sim.dt)
    typer.echo("writing outputs ...", err=True)
    write_outputs(out, cfg, result, rerun=rerun, mjcf_text=scene_mjcf(case.scene_cfg))
    _print_summary(result["summary"])
    typer.echo(f"outputs in {out}")
    if not result["summary"]["aggregate"]["held_fraction"] == 1.0:
        raise typer.Exit(code=1)


def _run_with_progress(fn, duration: float, dt: float):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (TextColumn("sim {task.fields[sim]:6.2f} / {task.fields[total_s]:.1f} s"), BarColumn(),
               TextColumn("RTF {task.fields[rtf]:.2f}  diverged {task.fields[bad]}"), TimeRemainingColumn())  # fmt: skip
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task("run", total=int(round(duration / dt)), sim=0.0, rtf=0.0, bad=0, total_s=duration)

        def progress(done: int, total: int, wall: float, diverged: int = 0) -> None:
            if done % 100 == 0 or done == total:
                t = done * dt
                bar.update(task, completed=done, sim=t, rtf=t / max(wall, 1e-9), bad=diverged)

        return fn(progress=progress)


def _print_summary(s: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"case study: {s['world_count']} world(s), {s['duration_s']:.1f} s simulated, "
                        f"wall {s['wall_time_s']:.1f} s (RTF {s['real_time_factor']:.2f})")  # fmt: skip
    for col in ("world", "held", "slip mm", "twist deg", "grasp rms N", "carry rms N", "min Fn N", "tactile rms N",
                "y err mm", "table s", "steady deg"):  # fmt: skip
        table.add_column(col, justify="right")
    worst = lambda d: max(d.values())  # noqa: E731  (worst finger)
    for w in s["worlds"][:20]:
        table.add_row(
            str(w["world"]), "yes" if w["held"] else ("DIVERGED" if w["diverged"] else "no"),
            f"{1000 * w['object_slip_m']:.1f}", f"{w.get('object_twist_deg_max', float('nan')):.2f}",
            f"{worst(w['grasp_force_rms_error_n']):.2f}", f"{worst(w['carry_force_rms_error_n']):.2f}",
            f"{min(w['min_normal_force_motion_n'].values()):.2f}" if "min_normal_force_motion_n" in w else "-",
            f"{worst(w['tactile_estimate_rms_error_n']):.2f}", f"{1000 * w['y_error_max_m']:.1f}",
            "-" if w["table_contact_time_s"] is None else f"{w['table_contact_time_s']:.2f}",
            f"{w.get('steady_orientation_error_deg', float('nan')):.2f}",
        )  # fmt: skip
    if len(s["worlds"]) > 20:
        table.caption = f"first 20 of {len(s['worlds'])} worlds; held in {100 * s['aggregate']['held_fraction']:.0f} %"
    Console().print(table)


@app.command()
def view(folder: Path = typer.Argument(..., help="A run folder (holds recording.rrd) or an .rrd file.")) -> None:
    """Open a run's rerun recording (or say how to, when there is no display)."""
    path = folder / "recording.rrd" if folder.is_dir() else folder
    if not path.is_file():
        _fail(f"folder: no recording at {str(path)!r} (run without --no-rerun)")
    from wamhand_warp.recording import open_viewer

    typer.echo(open_viewer(path))


@app.command()
def sweep(
    spec: Path | None = typer.Argument(None, help="Sweep spec TOML (or use --param)."),
    param: list[str] = typer.Option([], "--param", help="name=values, e.g. object_mass=[0.2,0.5] or friction=grid(0.3,1,8)."),
    mode: str | None = typer.Option(None, "--mode", help="grid | random (default: grid, random if a distribution)."),
    samples: int | None = typer.Option(None, "--samples", help="Number of random samples."),
    seed: int = typer.Option(0, "--seed", help="Sweep seed (random sampling and per-variant seeds)."),
    out: Path | None = typer.Option(None, "--out", help="Output folder (default: runs/sweep-<timestamp>)."),
    resume: Path | None = typer.Option(None, "--resume", help="Finish the sweep in this folder (only missing chunks)."),
    chunk_size: int = typer.Option(64, "--chunk-size", help="Variants per batched run (worlds per chunk)."),
    set_: list[str] = typer.Option([], "--set", help="Override of the base configuration, kept in the spec (repeatable)."),
    duration: float | None = typer.Option(None, "--duration", help="Simulated time per variant [s] (kept in the spec)."),
    jobs: int = typer.Option(1, "--jobs", help="Processes sharing the chunks (Warp runs a CPU kernel on one core)."),
    worker: str | None = typer.Option(None, "--worker", hidden=True, help="k/n: run only chunks k mod n (internal)."),
) -> None:
    """Run many variants of the case study as batched worlds; write results.parquet and a failure table."""
    from wamhand_warp import sweep as sw

    try:
        overrides = list(set_) + ([f"duration={float(duration)!r}"] if duration is not None else [])
        if resume is not None:
            out_dir = resume
            if not (out_dir / "sweep.toml").is_file():
                raise ValueError(f"resume: {str(out_dir)!r} holds no sweep (sweep.toml missing)")
            spec_obj = sw.SweepSpec.from_toml(out_dir / "sweep.toml")
        else:
            if spec is not None:
                spec_obj = sw.SweepSpec.from_toml(spec)
            elif param:
                spec_obj = sw.SweepSpec.from_cli(list(param), mode=mode, samples=samples or 0, seed=seed,
                                                 overrides=overrides)  # fmt: skip
            else:
                raise ValueError("sweep: expected a spec file or at least one --param name=values")
            out_dir = out or Path("runs") / datetime.now().strftime("sweep-%Y%m%d-%H%M%S")
            _check_out(out_dir)
        if spec is not None and overrides:
            spec_obj = dataclasses.replace(spec_obj, overrides=tuple(spec_obj.overrides) + tuple(overrides))
        base = _build_cfg(None, list(spec_obj.overrides))
        if chunk_size < 1:
            raise ValueError(f"chunk-size: expected an integer >= 1, got {chunk_size}")
        if jobs < 1:
            raise ValueError(f"jobs: expected an integer >= 1, got {jobs}")
        worker_kn = None
        if worker is not None:
            try:
                k_s, n_s = worker.split("/")
                worker_kn = (int(k_s), int(n_s))
            except ValueError:
                raise ValueError(f"worker: expected k/n, got {worker!r}") from None
        variants = sw.variants(spec_obj)
        # check every variant applies to the base config before anything is written
        for v in variants:
            sw.apply_variant(base, v["params"])
    except ValueError as exc:
        _fail(str(exc))
    _quiet_warp()
    from wamhand_warp.experiment import run_variants

    typer.echo(f"{len(variants)} variants in chunks of {chunk_size} -> {out_dir}", err=True)
    import time

    state = {"done": 0, "failed": 0, "ran": 0, "t0": time.perf_counter()}

    def run_chunk(chunk):
        metrics = run_variants(base, chunk)
        state["ran"] += len(chunk)
        state["failed"] += sum(not m.get("success", False) for m in metrics)
        return metrics

    def progress(index: int, count: int, ran: bool) -> None:
        state["done"] = min(len(variants), (index + 1) * chunk_size)
        el = time.perf_counter() - state["t0"]
        rate = el / state["ran"] if state["ran"] else float("nan")
        left = (len(variants) - state["done"]) * rate
        eta = f"{left:.0f} s" if left == left else "?"
        who = f"[process {worker_kn[0] + 1}/{worker_kn[1]}] " if worker_kn else ""
        typer.echo(f"  {who}chunk {index + 1}/{count}: variants {state['done']}/{len(variants)}  failures so far {state['failed']}"
                   f"{'' if ran else ' (chunk already on disk)'}  elapsed {el:.0f} s  left ~{eta}", err=True)  # fmt: skip

    try:
        if worker_kn is not None:  # one of the --jobs processes: its share of the chunks, no assembly
            sw.run_sweep(spec_obj, out_dir, run_chunk, chunk_size, resume=True, progress=progress, worker=worker_kn)
            return
        procs = []
        if jobs > 1:
            import subprocess

            sw.prepare_sweep(spec_obj, out_dir, chunk_size, resume=resume is not None)
            out_abs = out_dir.resolve()
            for k in range(1, jobs):
                # run from the output folder so that the installed package is imported, never a source tree
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "wamhand_warp.cli", "sweep", "--resume", str(out_abs),
                     "--chunk-size", str(chunk_size), "--worker", f"{k}/{jobs}"], cwd=out_abs))  # fmt: skip
            sw.run_sweep(spec_obj, out_dir, run_chunk, chunk_size, resume=True, progress=progress, worker=(0, jobs))
            for p in procs:
                p.wait()
        # runs what is still missing (all of it with --jobs 1; a crashed worker's share otherwise), assembles
        rows = sw.run_sweep(spec_obj, out_dir, run_chunk, chunk_size, resume=resume is not None or jobs > 1,
                            progress=progress)  # fmt: skip
    except ValueError as exc:
        _fail(str(exc))
    typer.echo(sw.failure_table(rows, sort_by="object_slip_m"))
    from wamhand_warp.figures import plot_sweep

    for name in spec_obj.names:
        plot_sweep(rows, f"param.{name}", out_dir / "figures" / f"success_vs_{name}.png")
    typer.echo(f"results in {sw.results_path(out_dir)}")


@app.command()
def bench(
    world_counts: str = typer.Option("1,16,64,256", "--world-counts", help="Comma-separated world counts."),
    steps: int = typer.Option(500, "--steps", help="Timed physics steps per repeat."),
    repeats: int = typer.Option(3, "--repeats", help="Repeats (the median is reported)."),
    threads: int = typer.Option(0, "--threads", help="Physics threads of the mujoco_c engine (0: all cores)."),
    mode: str = typer.Option("both", "--mode", help="sim, closed or both (sim only and closed loop)."),
    out: Path | None = typer.Option(None, "--out", help="Folder for bench.md (table), bench.png (plot), bench.json."),
) -> None:
    """env-steps/s against N: mujoco.rollout (sim only), the mujoco_c engine (sim only) and the closed
    loop, with the same-run single-core mj_step baseline and each loop stage's share."""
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
    modes = {"sim": ("sim",), "closed": ("closed",), "both": ("sim", "closed")}.get(mode)
    if modes is None:
        _fail(f"mode: expected sim, closed or both, got {mode!r}")
    if out is not None:
        try:
            Path(out).mkdir(parents=True, exist_ok=True)
            probe = Path(out) / ".write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            _fail(f"out: cannot write into {str(out)!r} ({exc.strerror or exc})")
    _quiet_warp()
    import json

    from wamhand_warp.bench import run_bench, write_report

    result = run_bench(counts, steps=steps, repeats=repeats, threads=threads, modes=modes, echo=typer.echo)
    if out is not None:
        paths = write_report(result, out)
        (Path(out) / "bench.json").write_text(json.dumps(result, indent=2, default=float))
        typer.echo(f"wrote {', '.join(str(p) for p in paths)}")


@app.command()
def validate(
    quick: bool = typer.Option(False, "--quick", help="Shorter simulator checks, no closed loop."),
) -> None:
    """Run the physics cross-checks on the real robot model; print a table; exit 1 if any fails."""
    _quiet_warp()
    from wamhand_warp.validate import format_table, run_validation

    results = run_validation(quick=quick, echo=lambda line: typer.echo(line, err=True))
    typer.echo(format_table(results))
    if not all(r.passed for r in results):
        raise typer.Exit(code=1)


@app.command()
def version() -> None:
    """Print the package version."""
    from wamhand_warp import __version__

    typer.echo(__version__)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
