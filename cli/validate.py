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
    quick: bool = typer.Option(False, "--quick", help=_h("Shorter simulator checks, no closed loop.")),
) -> None:
    """Run the physics cross-checks on the real robot model; print a table; exit 1 if any fails."""
    _quiet_warp()
    from wamhand_warp.tools.validate import format_table, run_validation

    results = run_validation(quick=quick, echo=lambda line: typer.echo(line, err=True))
    typer.echo(format_table(results))
    if not all(r.passed for r in results):
        raise typer.Exit(code=EXIT_FAILED)
