"""The ``wamhand`` command line (typer). Thin: each command builds a config and calls the library.

Warp and Newton are imported inside the commands, so ``wamhand --help`` is instant. Bad input (a
``ValueError`` from a config, a size the machine cannot hold, an unwritable folder, a usage error)
becomes one line on stderr and exit code 2, before anything is simulated or written.

Exit codes: 0 done; 1 done but the object was not held or a world diverged (``run --strict``), a check
failed (``validate``) or a chunk failed (``sweep``); 2 bad input, nothing written, or a fault of the
machine (full disk, name too long, no C compiler), one line, only whole files left; 130 interrupted
(Ctrl-C / SIGTERM in any phase, from the first line: what was done is kept, never a cut chunk, a
folder's manifest says "interrupted", and one line names the phase and the folder).
"""


import sys

from wamhand_warp import phases

# the commands register on the app in this order (the order of `wamhand --help`)
# isort: off
from wamhand_warp.cli import run, view, show, sweep, sweep_stats, bench, validate, config_cmd  # noqa: F401
# isort: on
from wamhand_warp.cli.app import app, config_app, interrupted_exit, reflow_help  # noqa: E402
from wamhand_warp.cli.sweep import sweep_app  # noqa: E402

reflow_help(app, config_app, sweep_app)


def main() -> None:
    phases.install()
    try:
        app()
    except KeyboardInterrupt:
        interrupted_exit()
    except SystemExit as exc:
        if sys.modules["wamhand_warp.cli.app"].FAST_EXIT:  # the module (the package's `app` is the Typer app)
            _exit_now(exc.code)
        raise


def _exit_now(code) -> None:
    """Exit once a command has closed every file it wrote (``app.FAST_EXIT``): the exit handlers run,
    the standard streams are flushed, then ``os._exit`` skips the interpreter's teardown of Warp,
    MuJoCo and the engine (about a second after a run, and nothing left to write)."""
    import atexit
    import os

    if code is None:
        code = 0
    elif not isinstance(code, int):
        sys.stderr.write(f"{code}\n")
        code = 1
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            code = code or 1
    os._exit(code)
