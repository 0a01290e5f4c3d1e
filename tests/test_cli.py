"""The wamhand command line: help is instant, bad input is one line + exit 2, run writes its outputs."""

import json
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


def test_help_does_not_import_warp_or_newton():
    """Keep `wamhand --help` instant: the CLI module imports neither warp nor newton."""
    code = "import sys; import wamhand_warp.cli; print('warp' in sys.modules, 'newton' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_bad_input_is_one_line_and_exit_2():
    """Reject a bad world count and a negative mass with one line naming the field, exit code 2."""
    for args, field in ((["run", "--world-count", "0"], "world_count"), (["run", "--object-mass", "-1"], "object_mass")):
        result = runner.invoke(app, args)
        assert result.exit_code == 2
        lines = [ln for ln in result.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and field in lines[0] and "Traceback" not in result.output


def test_run_writes_outputs(tmp_path):
    """Run 0.3 s of the grasp at rest and write config.toml, summary.json and timeseries.npz."""
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", "--duration", "0.3", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world_count"] == 1 and summary["worlds"][0]["held"] is True
    assert (out / "config.toml").exists() and (out / "timeseries.npz").exists()
