"""``wamhand validate``: the physics cross-checks."""

from __future__ import annotations

import typer
from wamhand_warp.cli.app import (
    EXIT_FAILED,
    _fail,
    _h,
    _quiet_warp,
    app,
)


@app.command()
def validate(
    quick: bool = typer.Option(False, "--quick", show_default=False, help=_h("Shorter simulator checks, no closed loop. Default: off (every check).")),
    json_out: str | None = typer.Option(None, "--json", metavar="FILE", help=_h("Also write the results as JSON (count, passed, one row per check; benchmarks/readme_numbers.py reads it). Default: none.")),
) -> None:
    """Run the physics cross-checks on the real robot model; print a table; exit 1 if any fails.

    The --json file is checked before any check runs (not a folder, not empty, a writable folder to
    hold it) and written atomically."""
    from wamhand_warp import phases

    phases.enter("config")
    if json_out is not None:
        from wamhand_warp.io import limits

        try:
            json_path = limits.check_out_file(json_out, "--json")
        except ValueError as exc:
            _fail(str(exc))
    _quiet_warp()
    from wamhand_warp.tools.validate import format_table, run_validation

    phases.enter("checks")
    results = run_validation(quick=quick, echo=lambda line: typer.echo(line, err=True))
    typer.echo(format_table(results))
    if json_out is not None:
        from wamhand_warp.io.run_folder import os_error_line
        from wamhand_warp.tools.validate_json import write_results

        phases.enter("outputs")
        try:
            write_results(results, json_path, quick=quick)
        except OSError as exc:
            _fail(os_error_line(exc, "--json"))
    if not all(r.passed for r in results):
        raise typer.Exit(code=EXIT_FAILED)
