"""The typer app of ``wamhand``, its one-line error handling, and the helpers every command shares."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Literal

import typer
from typer.core import HAS_RICH, TyperGroup

from wamhand_warp.io.run_folder import SignalCatcher

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

#: The closed sets of the options (kept here, not imported, so that `wamhand --help` stays instant;
#: the config's own Literal types validate the same values).
Solver = Literal["auto", "mujoco_c", "mujoco_rollout", "mujoco_warp", "mujoco_cpu"]
Mode = Literal["grid", "random", "sobol"]
BenchMode = Literal["sim", "closed", "both", "fallback", "all"]


def _h(text: str) -> str:
    """A help text with its [unit] brackets escaped, so that rich markup shows them."""
    if not HAS_RICH:
        return text
    from rich.markup import escape

    return escape(text)


def _plain_help_types() -> None:
    """Option help without typer's ``<bool>`` / ``<str>`` placeholders: flags show no type, values an
    upper-case name (TEXT, INTEGER, FLOAT, a|b|c), or the option's own metavar (DIR, FILE, ...)."""
    from typer import core

    if getattr(core._TyperParameter, "_wamhand_plain", False):
        return
    display_type = core._TyperParameter.display_type
    names = {"str": "TEXT", "int": "INTEGER", "float": "FLOAT", "bool": "BOOLEAN", "path": "PATH"}

    def plain(self, ctx):
        label = display_type(self, ctx)
        if not isinstance(label, str):
            return label
        label = label.strip("<>")
        if label.startswith("list[") and label.endswith("]"):
            label = label[5:-1]
        return "|".join(names.get(part, part) for part in label.split("|"))

    def rich(self, ctx):
        if getattr(self, "is_flag", False):
            return None
        if self.metavar is not None:
            return self.metavar
        label = plain(self, ctx)
        return f"{label}..." if (self.nargs != 1 and label) else label

    core._TyperParameter.display_type = plain
    core.TyperOption.display_type_rich = rich
    core._TyperParameter._wamhand_plain = True


_plain_help_types()


class _OneLineErrors(TyperGroup):
    """Usage errors (a bad integer, an unknown option, a wrong choice) as one line + exit 2, like the
    config errors, instead of click's usage box."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:  # a phase the command does not finish itself (typer would exit 130 silently)
            interrupted_exit()
        finally:
            if "wamhand_warp.io.folder_lock" in sys.modules:  # the folders this command locked, released
                sys.modules["wamhand_warp.io.folder_lock"].release_all()

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        from typer._click.exceptions import ClickException, NoArgsIsHelpError
        from typer.exceptions import Abort

        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except NoArgsIsHelpError as exc:  # bare `wamhand` / `wamhand config`: the help, as typer shows it
            if HAS_RICH:
                from typer import rich_utils

                rich_utils.rich_format_error(exc)
            else:
                exc.show()
            sys.exit(exc.exit_code)
        except ClickException as exc:
            msg = " ".join(exc.format_message().split())
            sys.stderr.write(f"error: {msg}\n")
            sys.exit(EXIT_BAD_INPUT if exc.exit_code == 2 else exc.exit_code)
        except Abort:
            interrupted_exit()
        sys.exit(rv if isinstance(rv, int) else 0)


def interrupted_exit() -> None:
    """An interrupt that reached the top of a command (any phase the command does not finish itself):
    every folder it made is finished (its manifest says "interrupted", or an empty folder is removed),
    one line names the signal, the phase and what was left, exit 130."""
    from wamhand_warp import phases

    notes = phases.finish_interrupted()
    sys.stderr.write(f"interrupted ({phases.signal_name()}) during {phases.current()}: "
                     f"{'; '.join(notes) if notes else 'nothing written'}\n")  # fmt: skip
    sys.stderr.flush()
    sys.exit(EXIT_INTERRUPTED)


def reflow_help(*apps) -> None:
    """Each command's help from its docstring with every paragraph on one line: typer's rich help keeps
    a docstring's line breaks, so a paragraph broke mid-sentence at any terminal width."""
    import inspect

    for typer_app in apps:
        for info in typer_app.registered_commands:
            if info.help is None and info.callback is not None and info.callback.__doc__:
                doc = inspect.cleandoc(info.callback.__doc__)
                info.help = "\n\n".join(" ".join(p.split()) for p in doc.split("\n\n"))


app = typer.Typer(
    cls=_OneLineErrors,
    no_args_is_help=True,
    add_completion=True,
    help="wamhand: batched WAM 7-DOF + BarrettHand BH8-280 simulator (Warp + Newton).",
)
config_app = typer.Typer(no_args_is_help=True, help="Show the configuration keys.")
app.add_typer(config_app, name="config")


def _version(value: bool) -> None:
    if value:
        from wamhand_warp import __version__

        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """wamhand: batched WAM 7-DOF + BarrettHand BH8-280 simulator (Warp + Newton)."""
    from wamhand_warp.io.environment import check_environment

    try:  # every variable wamhand reads, before any command does anything
        check_environment(warn=_warn)
    except ValueError as exc:
        _fail(str(exc))


_T0 = time.perf_counter()
#: Set by a command once every file it wrote is closed: ``wamhand_warp.cli.main`` then exits without the
#: interpreter's teardown (see ``_exit_now`` there).
FAST_EXIT = False


def _stamp(what: str) -> None:
    """With ``WAMHAND_TIMING=1``: one stderr line ``timing: <s since the CLI was imported> <what>``
    (the phases of a command, for benchmarks/startup_cost.py); nothing otherwise."""
    if os.environ.get("WAMHAND_TIMING") == "1":
        sys.stderr.write(f"timing: {time.perf_counter() - _T0:8.3f} s {what} (cpu {time.process_time():.2f} s, "
                         f"perf_counter {time.perf_counter():.3f})\n")  # fmt: skip
        sys.stderr.flush()


def _fail(message: str) -> None:
    typer.echo(f"error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code=EXIT_BAD_INPUT)


def _warn(message: str) -> None:
    typer.echo(f"warning: {message}", err=True)


def _say_mujoco_log(folder) -> None:
    """At the end of a command: the one line naming what MuJoCo logged into ``folder``, if anything."""
    from wamhand_warp.engines import mujoco_log

    line = mujoco_log.summary_line(folder)
    if line:
        typer.echo(line, err=True)


def _quiet_warp(verbose: bool = False) -> None:
    """Load Warp quietly (:func:`wamhand_warp.api.quiet_warp`)."""
    from wamhand_warp.api import quiet_warp

    quiet_warp(verbose)


def _flat_keys(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat_keys(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


_OPTION_OF = {"sim.seed": "--seed", "sim.device": "--device", "sim.world_count": "--world-count",
              "sim.solver": "--solver", "duration": "--duration"}  # fmt: skip


def _task_help() -> str:
    from wamhand_warp.tasks.registry import TASKS

    return f"The task: {' | '.join(TASKS)} (wamhand tasks lists them). Default: {next(iter(TASKS))}."


def _build_cfg(config: str | Path | None, sets: list[str], *, task: str | None = None, **fields):
    """The config of ``task`` (default: the case study) from a TOML file, ``--set`` overrides, then the
    explicit options (None = keep).

    A value that a later source replaces (a --config key by --set, a --set key by a second --set or by
    an explicit option) is reported on stderr as a warning."""
    import tomllib

    from wamhand_warp import config as cfgmod
    from wamhand_warp.io.limits import check_text_file
    from wamhand_warp.tasks.registry import use_task

    task_cls = use_task(task).config()

    given: dict[str, str] = {}  # dotted key -> where it was set
    if config is not None:
        path = check_text_file(config, "config")
        cfg = cfgmod.load_toml(task_cls, path, warn=_warn)
        try:
            given.update({k: f"--config {path}" for k in _flat_keys(tomllib.loads(path.read_text(encoding="utf-8")))})
        except (tomllib.TOMLDecodeError, OSError):  # pragma: no cover - load_toml raised already
            pass
    else:
        cfg = task_cls()
    cfg = cfgmod.apply_overrides(cfg, list(sets))
    for item in sets:
        key = item.partition("=")[0].strip()
        if key in given:
            _warn(f"--set {item} overrides {key} from {given[key]}")
        given[key] = f"--set {item}"
    for path, value in fields.items():
        if value is not None:
            if path in given:
                _warn(f"{_OPTION_OF.get(path, path)} {value} overrides {path} from {given[path]}")
            cfg = cfgmod.replace_path(cfg, path, value)
    return cfg


class _StopFlag(SignalCatcher):
    """SIGINT / SIGTERM set a flag that the run loop polls (a second signal stops at once)."""

    def _handler(self, signum, frame):
        from wamhand_warp import phases

        phases.note_signal(signum)
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum


def _raise_interrupt(signum, frame):
    from wamhand_warp.phases import raise_interrupt

    raise_interrupt(signum, frame)


# ---------------------------------------------------------------------------------------------- run
