"""What a person reads: the run summary at 80 columns, the verdict line, `wamhand show`, option help
(defaults, no <bool>/<str>), `sweep replay --help`, no CUDA warning on the CPU, the example spec."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from wamhand_warp.cli import app

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]


def _world(i, **kw):
    w = {"world": i, "held": False, "diverged": False, "object_slip_m": 0.012345, "object_rotation_deg": 13.93,
         "object_twist_deg_max": 13.93, "grasp_force_rms_error_n": {"finger1": 0.04, "finger2": 0.04, "thumb": 0.1123},
         "carry_force_rms_error_n": {"finger1": 0.99, "finger2": 1.37, "thumb": 11.13},
         "min_normal_force_motion_n": {"finger1": 3.4, "finger2": 0.0, "thumb": 7.2},
         "tactile_estimate_rms_error_n": {"finger1": 0.065, "finger2": 0.05, "thumb": 0.07},
         "y_error_max_m": 0.1291, "table_contact_time_s": 31.94, "steady_orientation_error_deg": 113.52}  # fmt: skip
    w.update(kw)
    return w


def _summary(n=3, **top):
    s = {"world_count": n, "duration_s": 40.0, "wall_time_s": 123.4, "real_time_factor": 0.324, "solver": "mujoco_c",
         "worlds": [_world(i) for i in range(n)], "aggregate": {"held_fraction": 0.0}}  # fmt: skip
    s.update(top)
    return s


def _render(s, width=80):
    from rich.console import Console

    from wamhand_warp.cli.show import print_run_summary

    con = Console(width=width, record=True, force_terminal=False, color_system=None)
    print_run_summary(s, con)
    return con.export_text()


def test_summary_fits_80_columns_without_cutting_a_number():
    """At 80 columns every line fits and every value is printed whole (no ellipsis)."""
    text = _render(_summary())
    assert "…" not in text and "..." not in text
    table = [line for line in text.splitlines() if not line.startswith("verdict:")]  # the verdict is one line
    assert max(len(line.rstrip()) for line in table) <= 80
    for value in ("12.3", "13.9", "0.11", "11.13", "0.00", "0.07", "129.1", "31.9", "113.5"):
        assert value in text, value
    assert text.count("twist") >= 3  # the held column says which criterion failed, per world


def test_verdict_line_is_the_summary_verdict():
    """The summary's verdict (wt-person's contract) is printed as is; without one, the failed criterion."""
    s = _summary(1, verdict="not held: twisted 13.9 deg > 5 deg at 31.2 s")
    assert "verdict: not held: twisted 13.9 deg > 5 deg at 31.2 s" in _render(s)
    from wamhand_warp.cli.show import verdict_line

    one = _summary(1)
    assert verdict_line(one) == "not held: slip 12.3 mm >= 10 mm; rotation 13.9 deg >= 5 deg"
    held = _summary(2)
    held["worlds"] = [_world(i, held=True) for i in range(2)]
    assert verdict_line(held) == "held in all 2 worlds"
    mixed = _summary(2)
    mixed["worlds"][0] = _world(0, held=True)
    mixed["worlds"][1] = _world(1, object_slip_m=0.001, verdict="not held: twisted 13.9 deg > 5 deg at 31.2 s")
    assert verdict_line(mixed) == "not held in 1 of 2 worlds; first: world 1: not held: twisted 13.9 deg > 5 deg at 31.2 s"


def test_show_reprints_a_run_summary(tmp_path):
    """`wamhand show DIR` prints the table and verdict of a run folder; --json the file; a folder that is
    neither a run nor a sweep is one line, exit 2."""
    run = tmp_path / "run"
    run.mkdir()
    s = _summary(1, verdict="not held: twisted 13.9 deg > 5 deg at 31.2 s")
    (run / "summary.json").write_text(json.dumps(s))
    res = runner.invoke(app, ["show", str(run)], env={"COLUMNS": "80"})
    assert res.exit_code == 0, res.output
    assert "verdict: not held: twisted 13.9 deg > 5 deg at 31.2 s" in res.output and "31.9" in res.output
    res = runner.invoke(app, ["show", str(run), "--json"])
    assert json.loads(res.output) == s
    res = runner.invoke(app, ["show", str(tmp_path)])
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1


def test_show_reprints_a_sweep_table(tmp_path):
    """On a sweep folder: the failure table of its results."""
    from wamhand_warp import sweep as sw

    folder = tmp_path / "sw"
    folder.mkdir()
    (folder / "sweep.json").write_text(json.dumps({"chunk_count": 1, "variant_count": 2, "chunk_size": 2}))
    rows = [{"id": i, "seed": i, "param.friction": f, "success": i == 0, "held": i == 0, "diverged": False,
             "object_slip_m": 0.001 + 0.02 * i} for i, f in enumerate((0.5, 0.8))]  # fmt: skip
    sw.write_rows(rows, sw.results_path(folder))
    res = runner.invoke(app, ["show", str(folder)])
    assert res.exit_code == 0, res.output
    assert "2 variants, 1 failed (50.0 %)" in res.output and "friction" in res.output


def _help(args):
    res = runner.invoke(app, [*args, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    return res.output


@pytest.mark.parametrize("cmd", [["run"], ["sweep"], ["sweep", "replay"], ["show"]])
def test_option_help_has_defaults_and_no_placeholders(cmd):
    """No <bool>/<str> placeholders; every option of run and sweep says its default."""
    text = _help(cmd)
    assert "<bool>" not in text and "<str>" not in text and "<int>" not in text and "<float>" not in text
    if cmd in (["run"], ["sweep"]):
        import re

        blocks = re.split(r"\n│ (?=--)", text.split("Options")[1])
        for block in blocks[1:]:
            name = block.split()[0]
            if name not in ("--help",):
                assert "Default" in block or "default" in block, name


def test_sweep_replay_has_its_own_help():
    """`sweep replay --help` is the replay command's help, not the sweep's."""
    text = _help(["sweep", "replay"])
    assert "VARIANT" in text and "--alone" in text and "--param" not in text
    assert "--param" in _help(["sweep"]) and "--alone" not in _help(["sweep"])


def test_no_cuda_warning_on_the_cpu_unless_verbose():
    """Warp's CUDA-driver line is hidden by default (on a machine without a driver)."""
    code = "from wamhand_warp.cli.app import _quiet_warp; _quiet_warp({}); import warp as wp; print(wp.is_cuda_available())"
    quiet = subprocess.run([sys.executable, "-c", code.format("False")], capture_output=True, text=True, check=True)
    if quiet.stdout.strip().endswith("True"):
        pytest.skip("a CUDA driver is present: there is no warning to hide")
    assert "CUDA warning" not in quiet.stderr
    loud = subprocess.run([sys.executable, "-c", code.format("True")], capture_output=True, text=True, check=True)
    assert "CUDA" in loud.stderr + loud.stdout


def test_example_sweep_spec_loads_and_applies():
    """examples/sweep_friction_mass.toml (the README's example) parses, and every variant applies."""
    from wamhand_warp import sweep as sw
    from wamhand_warp.cli.app import _build_cfg

    path = ROOT / "examples" / "sweep_friction_mass.toml"
    spec = sw.SweepSpec.from_toml(path)
    assert spec.names == ("friction", "object_mass") and spec.point_count == 12 and spec.variant_count == 24
    base = _build_cfg(None, list(spec.overrides))
    masses = set()
    for v in sw.variants(spec):
        cfg, _ = sw.apply_variant(copy.deepcopy(base), v["params"])
        masses.add(round(cfg.scene.object_mass, 6))
    assert masses == {0.2, 0.3, 0.5}
    assert "examples/sweep_friction_mass.toml" in (ROOT / "README.md").read_text()
