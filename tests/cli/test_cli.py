"""The wamhand command line: help is instant, bad input is one line + exit 2, run writes its outputs."""

import subprocess
import sys

from typer.testing import CliRunner

from wamhand_warp.cli import app

runner = CliRunner()


def test_help_lists_commands():
    """List run and bench in --help."""
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "run" in result.output and "bench" in result.output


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


def test_validate_is_listed():
    """Offer the validate, sweep and view commands."""
    result = runner.invoke(app, ["--help"])
    for name in ("validate", "sweep", "view"):
        assert name in result.output
