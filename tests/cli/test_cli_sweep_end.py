"""A sweep's ending: the interval at 0/n and n/n, a figure that fails, the manifest and `wamhand show`."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from wamhand_warp.cli import app

runner = CliRunner()


@pytest.mark.parametrize(("ok", "n"), [(6, 6), (21, 21), (0, 11), (0, 6), (3, 3), (1, 7), (5, 10)])
def test_wilson_interval_holds_its_rate_inside_zero_one(ok, n):
    """Clamp the Wilson interval so that 0 <= lo <= p <= hi <= 1 exactly (6/6 gave hi = 1 - 1e-16)."""
    from wamhand_warp.sweep.analysis import wilson_interval

    lo, hi = wilson_interval(ok, n)
    p = ok / n
    assert 0.0 <= lo <= p <= hi <= 1.0
    if ok == n:
        assert hi == 1.0
    if ok == 0:
        assert lo == 0.0
    # away from the ends: the textbook value, (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    z = 1.96
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert lo == pytest.approx(max(0.0, c - h), abs=1e-12) and hi == pytest.approx(min(1.0, c + h), abs=1e-12)


def test_six_of_six_sweep_ends_completed_and_show_reports_its_wall_time(cli, tmp_path):
    """Run the 6-replicate, all-held sweep: exit 0, manifest completed, `wamhand show` gives its wall time."""
    out = tmp_path / "s"
    res = cli.run(["sweep", "--param", "tactile_rate=[40]", "--replicates", "6", "--duration", "12", "--out", str(out)])
    assert res.returncode == 0, res.stderr[-2000:]
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "completed" and m["wall_time_s"] > 0.1
    assert (out / "figures" / "success_vs_tactile_rate.png").stat().st_size > 5000
    shown = cli.run(["show", str(out)])
    assert shown.returncode == 0
    wall = shown.stdout.split("wall ")[1].split(" s")[0]
    assert float(wall) == pytest.approx(m["wall_time_s"], abs=0.51) and float(wall) > 0


def test_a_figure_that_fails_is_a_warning_and_the_sweep_completes(tmp_path, monkeypatch):
    """Make the success figure raise: the sweep exits 0, warns naming the figure, manifest completed."""
    from wamhand_warp.io import figures

    def broken(*a, **k):
        raise ValueError("'yerr' must not contain negative values")

    monkeypatch.setattr(figures, "plot_sweep", broken)
    out = tmp_path / "s"
    res = runner.invoke(app, ["sweep", "--param", "tactile_rate=[40]", "--replicates", "2", "--duration", "1",
                              "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output[-2000:]
    assert "figure" in res.output and "success_vs_tactile_rate.png" in res.output and "yerr" in res.output
    assert json.loads((out / "manifest.json").read_text())["status"] == "completed"
    assert (out / "results.parquet").is_file()


def test_a_bad_vary_is_one_line_and_exit_2(tmp_path):
    """Refuse --vary with a source the task lacks: one line naming the field and the allowed names."""
    res = runner.invoke(app, ["sweep", "--param", "friction=[0.8]", "--vary", "noise,table", "--out", str(tmp_path / "s")])
    assert res.exit_code == 2
    assert "vary: expected distinct names from noise, person, handover, got ['noise', 'table']" in res.output
    assert not (tmp_path / "s").exists()
