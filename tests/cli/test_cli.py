"""The wamhand command line: help is instant, bad input is one line + exit 2, run writes its outputs."""

import subprocess
import sys

from typer.testing import CliRunner

from wamhand_warp.cli import app

runner = CliRunner()


COMMANDS = ("run", "view", "show", "bench", "validate", "version", "tasks", "config", "sweep")  # groups (config, sweep) after the commands


def test_help_lists_every_command_once_with_its_summary():
    """List each command in --help's command table, in order, each with the first line of its docstring."""
    import typer.main

    group = typer.main.get_command(app)
    assert list(group.commands) == list(COMMANDS)  # registered, in this order
    result = runner.invoke(app, ["--help"], terminal_width=200)
    assert result.exit_code == 0
    rows = [ln.strip("│ ").split(None, 1) for ln in result.output.splitlines() if ln.startswith("│ ")]
    listed = [r[0] for r in rows if r and r[0] in COMMANDS]
    assert listed == list(COMMANDS)
    for name in COMMANDS:  # a command row carries its own summary, not another's
        cmd = group.commands[name]
        summary = (cmd.help or cmd.short_help or "").strip().split("\n")[0].split(".")[0]
        row = next(r for r in rows if r and r[0] == name)
        assert summary and summary[:25] in row[1]


def test_help_does_not_import_warp_or_newton(tmp_path):
    """Keep `wamhand --help` instant: the CLI module imports neither warp nor newton."""
    code = "import sys; import wamhand_warp.cli; print('warp' in sys.modules, 'newton' in sys.modules)"
    # run outside the checkout, so that the installed package is imported (not the source folder)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert out.split() == ["False", "False"]


def test_bad_input_is_one_line_and_exit_2():
    """Reject a bad world count and a negative mass with one line naming the field, exit code 2."""
    for args, field in ((["run", "--world-count", "0"], "world_count"),
                        (["run", "--set", "scene.object_mass=-1"], "object_mass"),
                        (["bench", "--world-counts", "0"], "world-counts")):  # fmt: skip
        result = runner.invoke(app, args)
        assert result.exit_code == 2
        lines = [ln for ln in result.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and field in lines[0] and "Traceback" not in result.output
