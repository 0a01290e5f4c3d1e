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
    """Every configuration key (for --set and --config) with its type, the value a default run uses, unit
    and allowed range or choices; the keys the case study sets from another key are named under the table."""
    import json

    from wamhand_warp import config as cfgmod
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    rows = [r for r in cfgmod.describe(ExperimentCfg) if grep is None or grep in r["key"]]
    derived = {k: v for k, v in cfgmod.derived_keys(ExperimentCfg).items() if grep is None or grep in k}
    if not rows and not derived:
        _fail(f"config show: no key contains {grep!r}")
    if as_json:
        for r in rows:
            typer.echo(json.dumps(r))
        return
    if not rows:  # only derived keys match: say who sets them
        for line in derived.values():
            typer.echo(line)
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"{len(rows)} configuration keys (wamhand run --set KEY=VALUE, or a --config TOML)")
    for col in ("key", "type", "default", "unit", "allowed", "description"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(*(escape(r[c]) for c in ("key", "type", "default", "unit", "allowed", "doc")))
    if derived:
        table.caption = escape(f"not keys ({len(derived)}), set from another key: " + "; ".join(
            f"{k} <- {v.split(' from ', 1)[1].split(';')[0] if ' from ' in v else 'fixed'}" for k, v in derived.items()))
    Console().print(table)
