"""``wamhand version`` and ``wamhand config show``."""

from __future__ import annotations

import typer
from wamhand_warp.cli.app import (
    _fail,
    _h,
    app,
    config_app,
)


@app.command()
def version() -> None:
    """Print the package version."""
    from wamhand_warp import __version__

    typer.echo(__version__)


@config_app.command("show")
def config_show(
    grep: str | None = typer.Argument(None, help=_h("Only keys containing this text, e.g. scene or rate_hz.")),
    as_json: bool = typer.Option(False, "--json", show_default=False, help=_h("One JSON object per key instead of a table. Default: off (a table).")),
) -> None:
    """Every configuration key (for --set and --config) with its type, default, unit and allowed range."""
    import json

    from wamhand_warp import config as cfgmod
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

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
