"""`wamhand sweep report` and `wamhand sweep refine` from the command line."""

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from wamhand_warp import sweep
from wamhand_warp.cli import app

sys.path.insert(0, str(Path(__file__).parents[1] / "sweep"))
import _fake_stats  # noqa: E402

runner = CliRunner()


def test_report_of_a_sobol_sweep_writes_indices_and_the_map(tmp_path):
    """Report a 2-parameter Saltelli sweep: report.json has S1/ST with intervals per parameter for
    held and twist, the map figure and its 50 % contour; report.md the same tables."""
    spec = sweep.SweepSpec.from_cli(["friction=uniform(0.5,1.0)", "object_mass=uniform(0.2,1.8)"], mode="sobol", samples=64)
    sweep.run_sweep(spec, tmp_path, _fake_stats.step, chunk_size=256)
    res = runner.invoke(app, ["sweep", "report", str(tmp_path)])
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "report.json").read_text())
    for out in ("held", "twist"):
        for name in ("friction", "object_mass"):
            d = rep["sobol"][out]["indices"][name]
            assert d["S1_ci"][0] <= d["S1"] <= d["S1_ci"][1] and d["ST_ci"][0] <= d["ST"] <= d["ST_ci"][1]
    assert rep["map"]["contour_50"] and "figures/report_map.png" in rep["figures"]
    assert rep["map"]["analytic_boundary"]["label"].startswith("static friction limit")
    assert "Sobol (held) friction: S1" in res.output and "50 % contour line(s)" in res.output


@pytest.mark.parametrize("args, message", [
    (["sweep", "report"], "report: expected a sweep folder DIR"),
    (["sweep", "refine", "{d}"], "param: expected --param NAME, one of friction"),
    (["sweep", "refine", "{d}", "--param", "object_mass"], "param: 'object_mass' is not swept in"),
    (["sweep", "refine", "{d}", "--param", "friction", "--budget", "0"], "budget: expected an integer >= 1"),
    (["sweep", "report", "{d}", "--map", "friction,x"], "map: expected two distinct swept parameters"),
])  # fmt: skip
def test_bad_report_and_refine_input_is_one_line_and_exit_2(tmp_path, args, message):
    """Refuse a missing folder, parameter or budget with one line naming it; exit 2."""
    spec = sweep.SweepSpec.from_cli(["friction=[0.5,1.0]"])
    sweep.run_sweep(spec, tmp_path, _fake_stats.step, chunk_size=2)
    res = runner.invoke(app, [a.format(d=tmp_path) for a in args])
    assert res.exit_code == 2 and message in res.output, res.output
    assert not (tmp_path / "refine").exists()


@pytest.mark.slow
def test_refine_brackets_the_case_studys_friction_boundary(cli, tmp_path):
    """Refine friction [0.5, 1.0] of the default case study (twisted at 0.5, held at 1.0): 4 added
    variants bracket the boundary within 0.5 / 2^4 (measured with 8: [0.703, 0.705], mujoco_c); an
    added row replays bit for bit."""
    out = tmp_path / "s"
    assert cli.run(["sweep", "--param", "friction=[0.5,1.0]", "--out", str(out)]).returncode == 0
    res = cli.run(["sweep", "refine", str(out), "--param", "friction", "--budget", "4"])
    assert res.returncode == 0, res.stderr[-2000:]
    spec = sweep.SweepSpec.from_toml(out / "sweep.toml")
    b = sweep.refine.boundary(sweep.load_results(out), spec, "friction")
    lo, hi = b["interval"]
    assert hi - lo == pytest.approx(0.03125) and 0.5 < lo < hi < 1.0 and "4 variants added" in res.stdout
    assert len(sweep.load_results(out)) == 6
    rep = cli.run(["sweep", "replay", str(out), "5", "--no-rerun"])  # an added row replays as any other
    assert rep.returncode == 0 and "metrics equal the row bit for bit" in rep.stdout, rep.stderr[-2000:]


@pytest.mark.slow
def test_report_of_a_real_two_parameter_sobol_sweep(cli, tmp_path):
    """Run a Saltelli sweep of friction x object mass on the case study (12 s: the grasp holds or the
    box slides out): report.json gives S1/ST with intervals per parameter, the map its 50 % contour
    below the static friction limit (measured with 16 base samples: one contour line)."""
    out = tmp_path / "s"
    res = cli.run(["sweep", "--param", "friction=uniform(0.1,1.0)", "--param", "object_mass=uniform(0.2,3.0)",
                   "--mode", "sobol", "--samples", "8", "--duration", "12", "--out", str(out)])  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert cli.run(["sweep", "report", str(out)]).returncode == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["variants"] == 8 * 4
    for name in ("friction", "object_mass"):
        d = rep["sobol"]["held"]["indices"][name]
        assert d["S1_ci"][0] <= d["S1"] <= d["S1_ci"][1] and d["ST_ci"][0] <= d["ST"] <= d["ST_ci"][1]
    seg = [p for line in rep["map"]["contour_50"] for p in line]
    assert seg and "figures/report_map.png" in rep["figures"]
    # held needs mu * 20 N >= m g at least: the 50 % line lies at or below the static limit (+ the smoothing)
    assert all(m <= mu * 20.0 / 9.81 + 0.5 for mu, m in seg)
