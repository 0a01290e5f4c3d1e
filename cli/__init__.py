"""The ``wamhand`` command line (typer). Thin: each command builds a config and calls the library.

Warp and Newton are imported inside the commands, so ``wamhand --help`` is instant. Bad input (a
``ValueError`` from a config, a size the machine cannot hold, an unwritable folder, a usage error)
becomes one line on stderr and exit code 2, before anything is simulated or written.

Exit codes: 0 done; 1 done but the object was not held (``run --strict``), a check failed (``validate``) or a
chunk failed (``sweep``); 2 bad input, nothing written; 130 interrupted (Ctrl-C / SIGTERM; what was
done is kept and the command says where).
"""


import sys

import typer

# the commands register on the app in this order (the order of `wamhand --help`)
# isort: off
from wamhand_warp.cli import run, view, show, sweep, bench, validate, config_cmd  # noqa: F401
# isort: on
from wamhand_warp.cli.app import EXIT_INTERRUPTED, app  # noqa: E402


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
