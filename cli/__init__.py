"""The ``wamhand`` command line (typer). Thin: each command builds a config and calls the library.

Warp and Newton are imported inside the commands, so ``wamhand --help`` is instant. Bad input (a
``ValueError`` from a config, a size the machine cannot hold, an unwritable folder, a usage error)
becomes one line on stderr and exit code 2, before anything is simulated or written.

Exit codes: 0 done; 1 done but the object was not held (``run --strict``), a check failed (``validate``) or a
chunk failed (``sweep``); 2 bad input, nothing written; 130 interrupted (Ctrl-C / SIGTERM; what was
done is kept and the command says where).
"""

from __future__ import annotations

import signal
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Literal

import typer
from typer.core import HAS_RICH, TyperGroup

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

#: The closed sets of the options (kept here, not imported, so that `wamhand --help` stays instant;
#: the config's own Literal types validate the same values).
Solver = Literal["auto", "mujoco_c", "mujoco_warp", "mujoco_cpu"]
Mode = Literal["grid", "random"]
BenchMode = Literal["sim", "closed", "both"]


def _h(text: str) -> str:
    """A help text with its [unit] brackets escaped, so that rich markup shows them."""
    if not HAS_RICH:
        return text
    from rich.markup import escape

    return escape(text)


class _OneLineErrors(TyperGroup):
    """Usage errors (a bad integer, an unknown option, a wrong choice) as one line + exit 2, like the
    config errors, instead of click's usage box."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        from typer._click.exceptions import ClickException, NoArgsIsHelpError
        from typer.exceptions import Abort

        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except NoArgsIsHelpError as exc:  # bare `wamhand` / `wamhand config`: the help, as typer shows it
            if HAS_RICH:
                from typer import rich_utils

                rich_utils.rich_format_error(exc)
            else:
                exc.show()
            sys.exit(exc.exit_code)
        except ClickException as exc:
            msg = " ".join(exc.format_message().split())
            sys.stderr.write(f"error: {msg}\n")
            sys.exit(EXIT_BAD_INPUT if exc.exit_code == 2 else exc.exit_code)
        except Abort:
            sys.stderr.write("interrupted\n")
            sys.exit(EXIT_INTERRUPTED)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=_OneLineErrors,
    no_args_is_help=True,
    add_completion=True,
    help="wamhand: batched WAM 7-DOF + BarrettHand BH8-280 simulator (Warp + Newton).",
)
config_app = typer.Typer(no_args_is_help=True, help="Show the configuration keys.")
app.add_typer(config_app, name="config")


def _version(value: bool) -> None:
    if value:
        from wamhand_warp import __version__

        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """wamhand: batched WAM 7-DOF + BarrettHand BH8-280 simulator (Warp + Newton)."""


def _fail(message: str) -> None:
    typer.echo(f"error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code=EXIT_BAD_INPUT)


def _warn(message: str) -> None:
    typer.echo(f"warning: {message}", err=True)


def _quiet_warp() -> None:
    import warnings

    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    warnings.filterwarnings("ignore", message=".*CUDA driver.*")


def _flat_keys(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat_keys(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


_OPTION_OF = {"sim.seed": "--seed", "sim.device": "--device", "sim.world_count": "--world-count",
              "sim.solver": "--solver", "duration": "--duration"}  # fmt: skip


def _build_cfg(config: str | Path | None, sets: list[str], **fields):
    """ExperimentCfg from a TOML file, ``--set`` overrides, then the explicit options (None = keep).

    A value that a later source replaces (a --config key by --set, a --set key by a second --set or by
    an explicit option) is reported on stderr as a warning."""
    import tomllib

    from wamhand_warp import config as cfgmod
    from wamhand_warp.experiment import ExperimentCfg
    from wamhand_warp.limits import check_file

    given: dict[str, str] = {}  # dotted key -> where it was set
    if config is not None:
        path = check_file(config, "config")
        cfg = cfgmod.load_toml(ExperimentCfg, path)
        try:
            given.update({k: f"--config {path}" for k in _flat_keys(tomllib.loads(path.read_text(encoding="utf-8")))})
        except (tomllib.TOMLDecodeError, OSError):  # pragma: no cover - load_toml raised already
            pass
    else:
        cfg = ExperimentCfg()
    cfg = cfgmod.apply_overrides(cfg, list(sets))
    for item in sets:
        key = item.partition("=")[0].strip()
        if key in given:
            _warn(f"--set {item} overrides {key} from {given[key]}")
        given[key] = f"--set {item}"
    for path, value in fields.items():
        if value is not None:
            if path in given:
                _warn(f"{_OPTION_OF.get(path, path)} {value} overrides {path} from {given[path]}")
            cfg = cfgmod.replace_path(cfg, path, value)
    return cfg


class _StopFlag:
    """SIGINT / SIGTERM set a flag that the run loop polls (a second signal stops at once)."""

    def __init__(self):
        self.signal: int | None = None
        self._old = {}

    def __call__(self) -> bool:
        return self.signal is not None

    def _handler(self, signum, frame):
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


# ---------------------------------------------------------------------------------------------- run


@app.command()
def run(
    out: str | None = typer.Option(None, "--out", help=_h("Output folder, created and checked writable first (default: runs/<timestamp>).")),
    config: str | None = typer.Option(None, "--config", help=_h("TOML file of any scene/sim/sensors/controller/scenario value (wamhand config show).")),
    set_: list[str] = typer.Option([], "--set", help=_h("Override, e.g. --set scene.object_mass=0.5 (repeatable).")),
    seed: int | None = typer.Option(None, "--seed", help=_h("Seed of sensor noise and randomized variants.")),
    device: str | None = typer.Option(None, "--device", help=_h('Warp device: "cpu" or "cuda:0".')),
    world_count: int | None = typer.Option(None, "--world-count", help=_h("N copies (randomized if scenario.randomize).")),
    duration: float | None = typer.Option(None, "--duration", help=_h("Simulated time [s] (default: the case study's 40 s).")),
    solver: Solver | None = typer.Option(None, "--solver", help=_h("Engine (auto: mujoco_c on the CPU, mujoco_warp on CUDA).")),
    rerun: bool = typer.Option(True, "--rerun/--no-rerun", help=_h("Write recording.rrd (rerun).")),
    strict: bool = typer.Option(False, "--strict", help=_h("Exit 1 when the object is not held in every world (for scripts).")),
) -> None:
    """Run the paper's case study (grasp 0-24 s, motion with pushes 24-40 s, table press) and write its outputs.

    Ctrl-C or SIGTERM stops the run and writes what was simulated (summary marked interrupted), exit 130.
    """
    from wamhand_warp import limits

    try:
        cfg = _build_cfg(config, set_, **{"sim.seed": seed, "sim.device": device, "sim.world_count": world_count,
                                         "sim.solver": solver, "duration": duration})  # fmt: skip
        limits.check_run(cfg)
        out = limits.check_out_dir(out if out is not None else Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S"))
    except ValueError as exc:
        _fail(str(exc))
    _quiet_warp()
    from wamhand_warp.experiment import CaseStudy, write_outputs
    from wamhand_warp.scene import scene_mjcf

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
    from wamhand_warp.timeseries import TimeseriesWriter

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
        typer.echo(f"the object was not held in {100 * (1 - (held or 0.0)):.0f} % of the worlds (held = slip < "
                   f"1 cm and rotation < 5 deg; summary.json has the metrics)", err=True)  # fmt: skip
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


def _fmt(value, scale: float = 1.0, spec: str = ".2f") -> str:
    return "-" if value is None else format(scale * value, spec)


def _print_summary(s: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    rtf = s.get("real_time_factor")
    table = Table(title=f"case study: {s['world_count']} world(s), {s['duration_s']:.1f} s simulated, "
                        f"wall {s['wall_time_s']:.1f} s (RTF {_fmt(rtf)})"
                        f"{'  INTERRUPTED' if s.get('interrupted') else ''}")  # fmt: skip
    for col in ("world", "held", "slip mm", "twist deg", "grasp rms N", "carry rms N", "min Fn N", "tactile rms N",
                "y err mm", "table s", "steady deg"):  # fmt: skip
        table.add_column(col, justify="right")

    def worst(d):  # worst finger; None when the metric's window was not reached
        vals = [v for v in d.values() if v is not None]
        return max(vals) if vals else None

    def least(d):
        vals = [v for v in d.values() if v is not None]
        return min(vals) if vals else None

    for w in s["worlds"][:20]:
        table.add_row(
            str(w["world"]), "yes" if w["held"] else ("DIVERGED" if w["diverged"] else "no"),
            _fmt(w["object_slip_m"], 1000, ".1f"), _fmt(w.get("object_twist_deg_max")),
            _fmt(worst(w["grasp_force_rms_error_n"])), _fmt(worst(w["carry_force_rms_error_n"])),
            _fmt(least(w.get("min_normal_force_motion_n") or {})),
            _fmt(worst(w["tactile_estimate_rms_error_n"])), _fmt(w["y_error_max_m"], 1000, ".1f"),
            _fmt(w["table_contact_time_s"]), _fmt(w.get("steady_orientation_error_deg")),
        )  # fmt: skip
    notes = []
    if len(s["worlds"]) > 20:
        notes.append(f"first 20 of {len(s['worlds'])} worlds; held in {100 * s['aggregate']['held_fraction']:.0f} %")
    if s.get("null_reasons"):
        notes.append("-: " + "; ".join(sorted(set(s["null_reasons"].values()))))
    table.caption = "\n".join(notes) or None
    Console(stderr=False).print(table)


@app.command()
def view(folder: Path = typer.Argument(..., help=_h("A run folder (holds recording.rrd) or an .rrd file."))) -> None:
    """Open a run's rerun recording (or say how to, when there is no display)."""
    path = folder / "recording.rrd" if folder.is_dir() else folder
    if not path.is_file():
        _fail(f"folder: no recording at {str(path)!r} (run without --no-rerun)")
    from wamhand_warp.recording import open_viewer

    typer.echo(open_viewer(path))


# -------------------------------------------------------------------------------------------- sweep


def _sweep_memory_check(spec, base, chunk_size: int, jobs: int) -> None:
    from wamhand_warp import limits
    from wamhand_warp.sweep_case import SWEEP_RECORD_RATE_HZ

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
    from wamhand_warp import limits
    from wamhand_warp import sweep as sw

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
        from wamhand_warp.sweep_case import check_base

        check_base(base)
        _sweep_memory_check(spec_obj, base, chunk_size, jobs)
        variants = sw.variants(spec_obj)
        # check every variant applies to the base config before anything is written
        for v in variants:
            sw.apply_variant(base, v["params"])
        from wamhand_warp.executors import make_executor

        executor = make_executor(jobs, ray)
        if resume is None:
            out_dir = limits.check_out_dir(out if out is not None else Path("runs") / datetime.now().strftime("sweep-%Y%m%d-%H%M%S"))
    except ValueError as exc:
        _fail(str(exc))
    from wamhand_warp.executors import ChunkFailed
    from wamhand_warp.sweep_case import CaseStudyChunks, success_title, sweep_extra_meta, write_sweep_manifest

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
    from wamhand_warp.figures import plot_sweep

    for name in spec_obj.names:
        plot_sweep(rows, f"param.{name}", out_dir / "figures" / f"success_vs_{name}.png", title=success_title(base, name))
    typer.echo(f"results in {sw.results_path(out_dir)}  (Python: wamhand_warp.load_sweep({str(out_dir)!r}))")


def _replay(args: list[str], out: str | None, alone: bool, rerun: bool) -> None:
    from wamhand_warp import limits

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
    from wamhand_warp.sweep_case import replay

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


@app.command()
def bench(
    world_counts: str = typer.Option("1,16,64,256", "--world-counts", help=_h("Comma-separated world counts.")),
    steps: int = typer.Option(500, "--steps", help=_h("Timed physics steps per repeat.")),
    repeats: int = typer.Option(3, "--repeats", help=_h("Repeats (the median is reported).")),
    threads: int = typer.Option(0, "--threads", help=_h("Physics threads of the mujoco_c engine (0: all cores).")),
    mode: BenchMode = typer.Option("both", "--mode", help=_h("sim (physics only), closed (closed loop) or both.")),
    out: str | None = typer.Option(None, "--out", help=_h("Folder for bench.md (table), bench.png (plot), bench.json.")),
) -> None:
    """env-steps/s against N: mujoco.rollout (sim only), the mujoco_c engine (sim only) and the closed
    loop, with the same-run single-core mj_step baseline and each loop stage's share."""
    from wamhand_warp import limits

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
    modes = {"sim": ("sim",), "closed": ("closed",), "both": ("sim", "closed")}[mode]
    try:
        limits.check_memory("world-counts", max(counts), limits.bench_bytes(max(counts)))
        if out is not None:
            out = limits.check_out_dir(out, "out", must_be_empty=False)
    except ValueError as exc:
        _fail(str(exc))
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
    quick: bool = typer.Option(False, "--quick", help=_h("Shorter simulator checks, no closed loop.")),
) -> None:
    """Run the physics cross-checks on the real robot model; print a table; exit 1 if any fails."""
    _quiet_warp()
    from wamhand_warp.validate import format_table, run_validation

    results = run_validation(quick=quick, echo=lambda line: typer.echo(line, err=True))
    typer.echo(format_table(results))
    if not all(r.passed for r in results):
        raise typer.Exit(code=EXIT_FAILED)


@app.command()
def version() -> None:
    """Print the package version."""
    from wamhand_warp import __version__

    typer.echo(__version__)


@config_app.command("show")
def config_show(
    grep: str | None = typer.Argument(None, help=_h("Only keys containing this text, e.g. scene or rate_hz.")),
    as_json: bool = typer.Option(False, "--json", help=_h("One JSON object per key instead of a table.")),
) -> None:
    """Every configuration key (for --set and --config) with its type, default, unit and allowed range."""
    import json

    from wamhand_warp import config as cfgmod
    from wamhand_warp.experiment import ExperimentCfg

    rows = [r for r in cfgmod.describe(ExperimentCfg) if grep is None or grep in r["key"]]
    if not rows:
        _fail(f"config show: no key contains {grep!r}")
    if as_json:
        for r in rows:
            typer.echo(json.dumps(r))
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"{len(rows)} configuration keys (wamhand run --set KEY=VALUE, or a --config TOML)")
    for col in ("key", "type", "default", "unit", "allowed", "description"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(*(escape(r[c]) for c in ("key", "type", "default", "unit", "allowed", "doc")))
    Console().print(table)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
