"""The ``wamhand`` command line (typer). Thin: each command builds a config and calls the library.

Warp and Newton are imported inside the commands, so ``wamhand --help`` is instant. Bad input
(a ``ValueError`` from a config) becomes one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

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
    warnings.filterwarnings("ignore", message=".*CUDA driver.*")


@app.command()
def run(
    out: Path | None = typer.Option(None, "--out", help="Output folder (default: runs/<timestamp>)."),
    duration: float = typer.Option(10.0, "--duration", help="Simulated time [s]."),
    world_count: int = typer.Option(1, "--world-count", help="Number of identical worlds stepped together."),
    device: str = typer.Option("cpu", "--device", help='Warp device: "cpu" or "cuda:0".'),
    solver: str = typer.Option("auto", "--solver", help="auto | mujoco_cpu | mujoco_warp."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sensor noise."),
    object_mass: float = typer.Option(0.3, "--object-mass", help="Object mass [kg]."),
    friction: float = typer.Option(0.8, "--friction", help="Pad/object friction coefficient."),
) -> None:
    """Run the grasp-at-rest scene (the controller of issue 3 is not wired in yet) and write its outputs."""
    try:
        from wamhand_warp.scene import SceneCfg, SimCfg
        from wamhand_warp.simulation import RunCfg

        cfg = RunCfg(
            scene=SceneCfg(object_mass=object_mass, friction=friction),
            sim=SimCfg(world_count=world_count, device=device, solver=solver, seed=seed),
            duration=duration,
        )
    except ValueError as exc:
        _fail(str(exc))
    _quiet_warp()
    from wamhand_warp.simulation import Simulation, write_outputs

    out = out or Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    typer.echo(f"building {world_count} world(s) on {device} ({cfg.sim.resolved_solver()}) ...")
    try:
        sim = Simulation(cfg)
    except ValueError as exc:
        _fail(str(exc))
    last = [-1]

    def progress(done: int, total: int, wall: float) -> None:
        pct = int(100 * done / total)
        if pct // 5 != last[0] // 5 or done == total:
            last[0] = pct
            t = done * cfg.sim.dt
            typer.echo(f"\r  sim {t:6.2f} / {cfg.duration:.2f} s   real-time factor {t / max(wall, 1e-9):5.2f}", nl=done == total)

    result = sim.run(progress=progress)
    write_outputs(out, cfg, result)
    s = result["summary"]
    typer.echo(f"{'world':>5} {'held':>5} {'slip [mm]':>10} {'F1 [N]':>7} {'F2 [N]':>7} {'thumb [N]':>9} {'tactile rms err [N]':>20}")
    for w in s["worlds"]:
        f = w["true_force_mean_n"]
        e = w["tactile_estimate_rms_error_n"]
        typer.echo(
            f"{w['world']:>5} {str(w['held']):>5} {1000 * w['object_slip_m']:>10.2f} {f['finger1']:>7.2f} {f['finger2']:>7.2f} "
            f"{f['thumb']:>9.2f} {max(e.values()):>20.3f}"
        )
    typer.echo(f"wall {s['wall_time_s']:.1f} s, {s['env_steps_per_s']:.0f} env-steps/s; outputs in {out}")
    if not s["held_all"]:
        raise typer.Exit(code=1)


@app.command()
def bench(
    world_counts: str = typer.Option("1,16,64,256", "--world-counts", help="Comma-separated world counts."),
    steps: int = typer.Option(200, "--steps", help="Timed steps per repeat."),
    repeats: int = typer.Option(3, "--repeats", help="Repeats (the median is reported)."),
    device: str = typer.Option("cpu", "--device"),
    solver: str = typer.Option("auto", "--solver"),
) -> None:
    """Measure env-steps/s of the bare scene (grasp at rest) and a plain MuJoCo C baseline, same run."""
    try:
        counts = [int(c) for c in world_counts.split(",") if c.strip()]
    except ValueError:
        _fail(f"world-counts: expected comma-separated integers, got {world_counts!r}")
    if not counts or min(counts) < 1:
        _fail(f"world-counts: expected integers >= 1, got {world_counts!r}")
    if steps < 1 or repeats < 1:
        _fail(f"steps/repeats: expected >= 1, got {steps}/{repeats}")
    _quiet_warp()
    from wamhand_warp.bench import run_bench

    try:
        run_bench(counts, steps=steps, repeats=repeats, device=device, solver=solver, echo=typer.echo)
    except ValueError as exc:
        _fail(str(exc))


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
