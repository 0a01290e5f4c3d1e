"""The command line as people expect it: choices, escaped units, --version, python -m, config show,
warnings for options that something else overrides."""

import json
import subprocess
import sys

from typer.testing import CliRunner

from wamhand_warp import config
from wamhand_warp.cli import app
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

runner = CliRunner()


def test_help_shows_units_and_choices():
    """Show [s] in help texts (not eaten as rich markup) and the closed sets as choices."""
    out = runner.invoke(app, ["run", "--help"], env={"COLUMNS": "200"}).output
    assert "Simulated time [s]" in out
    assert "ENGINE" in out and "Engine: auto | mujoco_c | mujoco_rollout | mujoco_warp | mujoco_cpu." in out
    out = runner.invoke(app, ["sweep", "--help"], env={"COLUMNS": "200"}).output
    assert "grid|random" in out and "per variant [s]" in out
    out = runner.invoke(app, ["bench", "--help"], env={"COLUMNS": "200"}).output
    assert "sim|closed|both" in out


def test_version_and_python_dash_m(tmp_path):
    """Print the version with --version, and run as python -m wamhand_warp."""
    from wamhand_warp import __version__

    assert runner.invoke(app, ["--version"]).output.strip() == __version__
    res = subprocess.run([sys.executable, "-m", "wamhand_warp", "--version"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.strip() == __version__


def test_config_show_lists_every_key_with_default_and_unit():
    """List every leaf key of the run config once, with its default; units where the docstring has one."""
    res = runner.invoke(app, ["config", "show", "--json"])
    assert res.exit_code == 0
    rows = [json.loads(line) for line in res.output.splitlines()]
    keys = [r["key"] for r in rows]
    assert len(keys) == len(set(keys)) == len(config.describe(ExperimentCfg))
    leaf = {r["key"] for r in config.describe(ExperimentCfg)}
    flat = set()

    def walk(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                flat.add(f"{prefix}{k}")

    walk(config.to_dict(ExperimentCfg()))
    assert flat <= leaf  # every key a config file holds is listed (None-default keys too)
    mass = next(r for r in rows if r["key"] == "scene.object_mass")
    assert mass["default"] == "0.3" and mass["unit"] == "kg" and mass["type"] == "float"
    solver = next(r for r in rows if r["key"] == "sim.solver")
    assert "auto" in solver["doc"]
    assert all(r["doc"] for r in rows), [r["key"] for r in rows if not r["doc"]]
    table = runner.invoke(app, ["config", "show", "scene.object"], env={"COLUMNS": "250"}).output
    assert "scene.object_mass" in table and "scene.friction" not in table
    # below 140 columns: a block per key (key = default [unit] (type; allowed), then the description)
    narrow = runner.invoke(app, ["config", "show"], env={"COLUMNS": "80"}).output
    assert max(len(line) for line in narrow.splitlines()) <= 80
    assert "\nscene.object_mass = 0.3  [kg]  (float; " in narrow
    assert sum(line.startswith(tuple(f"{r['key']} = " for r in rows)) for line in narrow.splitlines()) == len(rows)
    assert "not keys (10), each set from another key:\n  scene.palm_yaw <- scenario.motion.initial_yaw" in narrow


def test_overridden_options_are_warned_about():
    """Warn when an explicit option replaces a --set value, and a --set replaces another."""
    res = runner.invoke(app, ["run", "--set", "sim.world_count=3", "--set", "sim.world_count=2", "--world-count", "0"])
    assert "warning: --set sim.world_count=2 overrides sim.world_count from --set sim.world_count=3" in res.output
    assert "warning: --world-count 0 overrides sim.world_count from --set sim.world_count=2" in res.output
    assert res.exit_code == 2


def test_a_spec_file_wins_over_the_command_line_with_a_warning(tmp_path):
    """Warn for each option a spec file defines (mode, samples, seed, replicates, params)."""
    spec = tmp_path / "s.toml"
    spec.write_text('[params]\nfriction = [0.5, 0.8]\n')
    res = runner.invoke(app, ["sweep", str(spec), "--mode", "random", "--seed", "4", "--param", "object_mass=[0.2]",
                              "--out", "/proc/x"])  # fmt: skip
    for opt in ("--mode", "--seed", "--param"):
        assert f"warning: {opt} ignored: the spec file" in res.output
    assert res.exit_code == 2 and "out: cannot write" in res.output
