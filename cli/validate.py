"""``wamhand validate``: the physics cross-checks."""

from __future__ import annotations

import typer
from wamhand_warp.cli.app import (
    EXIT_FAILED,
    _h,
    _quiet_warp,
    app,
)


@app.command()
def validate(
    quick: bool = typer.Option(False, "--quick", show_default=False, help=_h("Shorter simulator checks, no closed loop. Default: off (every check).")),
    json_out: str | None = typer.Option(None, "--json", metavar="FILE", help=_h("Also write the results as JSON (count, passed, one row per check; benchmarks/readme_numbers.py reads it). Default: none.")),
) -> None:
    """Run the physics cross-checks on the real robot model; print a table; exit 1 if any fails."""
    _quiet_warp()
    from wamhand_warp.tools.validate import format_table, run_validation

    results = run_validation(quick=quick, echo=lambda line: typer.echo(line, err=True))
    typer.echo(format_table(results))
    if json_out is not None:
        from wamhand_warp.tools.validate_json import write_results

        write_results(results, json_out, quick=quick)
    if not all(r.passed for r in results):
        raise typer.Exit(code=EXIT_FAILED)
