"""The ``wamhand`` command line (typer). Thin: each command builds a config and calls the library."""

from __future__ import annotations

import typer

app = typer.Typer(no_args_is_help=True, add_completion=False, help="wamhand: WAM + BarrettHand grasp/impedance simulator.")


@app.command()
def version() -> None:
    """Print the package version."""
    from wamhand_warp import __version__

    typer.echo(__version__)


def main() -> None:
    app()
