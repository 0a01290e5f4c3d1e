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
    task: str | None = typer.Option(None, "--task", metavar="NAME", help=_h("The task whose keys to list (wamhand tasks). Default: case_study.")),
) -> None:
    """Every configuration key (for --set and --config) with its type, the value a default run uses, unit
    and allowed range or choices; the keys the task sets from another key are named under the table."""
    import json

    from wamhand_warp import config as cfgmod
    from wamhand_warp.tasks.registry import get_task

    try:
        cls = get_task(task).config()
    except ValueError as exc:
        _fail(str(exc))
    rows = [r for r in cfgmod.describe(cls) if grep is None or grep in r["key"]]
    derived = {k: v for k, v in cfgmod.derived_keys(cls).items() if grep is None or grep in k}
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

    title = f"{len(rows)} configuration keys (wamhand run --set KEY=VALUE, or a --config TOML)"
    console = Console()
    if console.width < TABLE_MIN_WIDTH:  # six columns do not fit: one block per key, read at any width
        _print_blocks(title, rows, derived, console.width)
        return
    table = Table(title=title)
    for col in ("key", "type", "default", "unit", "allowed", "description"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(*(escape(r[c]) for c in ("key", "type", "default", "unit", "allowed", "doc")))
    if derived:
        table.caption = escape(f"not keys ({len(derived)}), set from another key: " + "; ".join(
            f"{k} <- {_source(v)}" for k, v in derived.items()))
    Console().print(table)


#: Below this terminal width ``config show`` prints a block per key instead of the six-column table.
TABLE_MIN_WIDTH = 140


def _print_blocks(title: str, rows: list[dict], derived: dict, width: int) -> None:
    """``key = default [unit]  type; allowed`` then the description, indented and wrapped to ``width``."""
    import textwrap

    width = max(width, 40)
    typer.echo(title)
    for r in rows:
        unit = f"  [{r['unit']}]" if r["unit"] else ""
        typer.echo("")
        typer.echo(textwrap.fill(f"{r['key']} = {r['default']}{unit}  ({r['type']}; {r['allowed']})", width,
                                 subsequent_indent="    ", break_on_hyphens=False))  # fmt: skip
        typer.echo(textwrap.fill(" ".join(r["doc"].split()), width, initial_indent="  ", subsequent_indent="  ",
                                 break_on_hyphens=False))  # fmt: skip
    if derived:
        typer.echo("")
        typer.echo(f"not keys ({len(derived)}), each set from another key:")
        for k, v in derived.items():
            typer.echo(textwrap.fill(f"{k} <- {_source(v)}", width, initial_indent="  ", subsequent_indent="      "))


def _source(refusal: str) -> str:
    """The key a derived key is set from, read off its refusal line (``... from KEY; ...``), or "fixed"."""
    return refusal.split(" from ", 1)[1].split(";")[0] if " from " in refusal else "fixed"


@app.command("tasks")
def tasks() -> None:
    """The tasks there are (``--task NAME`` on run, sweep and config show): name, what it does, its outcome rule."""
    from wamhand_warp.tasks.registry import get_task, task_names

    for name in task_names():
        t = get_task(name)
        typer.echo(f"{name}: {t.doc}")
        typer.echo(f"    outcome: {t.outcome}")
        typer.echo(f"    records {len(t.series)} series, {len(t.metrics)} summary metrics; figures {t.figures}")
