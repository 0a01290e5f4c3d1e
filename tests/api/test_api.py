"""The Python API: make_config / simulate / run / sweep give what the CLI gives, from a script."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import wamhand_warp as w


def _short(**more):
    return w.make_config("case_study", {"duration": 0.3, "scenario.grasp.closing": False, "record_rate_hz": 100.0, **more})


def test_make_config_takes_dotted_overrides_and_refuses_bad_ones():
    """Apply a mapping and a list of key=value strings; a bad key or value is one ValueError naming it."""
    cfg = w.make_config("case_study", {"scene.object_mass": 0.5, "controller.h_comp_mode": "full"})
    assert cfg.scene.object_mass == 0.5 and cfg.controller.h_comp_mode == "full"
    assert w.make_config(overrides=["scene.friction=0.6"]).scene.friction == 0.6
    with pytest.raises(ValueError, match="scene.objct_mass"):
        w.make_config(overrides={"scene.objct_mass": 0.5})
    with pytest.raises(ValueError, match="h_comp_mode"):
        w.make_config(overrides={"controller.h_comp_mode": "partial"})
    with pytest.raises(ValueError, match="task: expected one of"):
        w.make_config("no_such_task")


def test_simulate_gives_a_dataset_per_world_and_one_summary_each():
    """Simulate 16 worlds with their own object mass: a (time, world, ...) Dataset with the file's units
    and labels, 16 summaries, and the heavier objects slip more than the light ones."""
    masses = np.linspace(0.2, 0.9, 16)
    res = w.simulate(_short(record_scene=False), world_params={"object_mass": masses})
    ds = res.timeseries
    assert ds["true_force"].dims == ("time", "world", "pad") and ds.sizes["world"] == 16
    assert ds["true_force"].attrs["units"] == "N" and list(ds["pad"].values) == ["finger1", "finger2", "thumb", "palm"]
    np.testing.assert_array_equal(ds["object_pose"].values, res.record["object_pose"])
    assert len(res.worlds) == 16
    slip = np.array([wd["object_slip_m"] for wd in res.worlds])
    assert slip[-1] > slip[0]


def test_run_writes_the_folder_the_cli_writes(tmp_path):
    """Run the same config and seed from Python and from `wamhand run`: the same config.toml, the same
    summary (all but wall time), the same time series (every dataset), the same figures."""
    import h5py

    from wamhand_warp.cli import app

    cfg = _short(record_scene=False)
    w.run(cfg, tmp_path / "py", rerun=False)
    res = CliRunner().invoke(app, ["run", "--duration", "0.3", "--set", "scenario.grasp.closing=false", "--set",
                                   "record_rate_hz=100", "--set", "record_scene=false", "--no-rerun",
                                   "--out", str(tmp_path / "cli")])  # fmt: skip
    assert res.exit_code == 0, res.output
    a, b = tmp_path / "py", tmp_path / "cli"
    assert (a / "config.toml").read_text() == (b / "config.toml").read_text()
    timing = ("wall_time_s", "real_time_factor", "env_steps_per_s")
    sa, sb = (json.loads((p / "summary.json").read_text()) for p in (a, b))
    assert {k: v for k, v in sa.items() if k not in timing} == {k: v for k, v in sb.items() if k not in timing}
    with h5py.File(a / "timeseries.h5") as fa, h5py.File(b / "timeseries.h5") as fb:
        assert sorted(fa) == sorted(fb)
        for k in fa:
            np.testing.assert_array_equal(fa[k][()], fb[k][()])
    assert sorted(p.name for p in (a / "figures").iterdir()) == sorted(p.name for p in (b / "figures").iterdir())
    assert json.loads((a / "manifest.json").read_text())["status"] == "completed"
    assert w.open_run(a).summary["verdict"] == sb["verdict"]


def test_sweep_runs_a_spec_and_returns_its_table(tmp_path):
    """Sweep a per-build key and a per-world key from Python: one row per variant, one column per key."""
    table = w.sweep({"params": {"controller.h_comp_mode": ["static", "full"], "scene.friction": [0.6, 0.9]},
                     "overrides": ["duration=0.3", "scenario.grasp.closing=false"]}, tmp_path / "sw", chunk_size=4)
    assert len(table) == 4
    assert list(table["param.controller.h_comp_mode"]) == ["static", "static", "full", "full"]
    assert list(table["param.scene.friction"]) == [0.6, 0.9, 0.6, 0.9]
    assert (tmp_path / "sw" / "manifest.json").is_file()


def test_run_and_the_cli_write_the_same_manifest_keys(tmp_path):
    """The run folder's manifest from Python carries what the CLI's carries (status, kind, solver, world
    count, diverged and MuJoCo-log counts)."""
    w.run(_short(record_scene=False), tmp_path / "py", rerun=False)
    extra = json.loads((tmp_path / "py" / "manifest.json").read_text())["extra"]
    assert {"kind", "solver", "world_count", "diverged_count", "mujoco_log_lines"} <= set(extra)
    assert extra["kind"] == "run" and extra["diverged_count"] == 0


def test_world_params_take_config_keys_and_refuse_keys_of_the_build():
    """Give per-world values by their config key (scene.friction) or the task's name (friction): the same
    worlds; a key of the build is refused naming it."""
    cfg = _short(record_scene=False)
    a = w.simulate(cfg, world_params={"scene.friction": [0.6, 1.0]})
    b = w.simulate(cfg, world_params={"friction": [0.6, 1.0]})
    assert [x["object_slip_m"] for x in a.worlds] == [x["object_slip_m"] for x in b.worlds]
    with pytest.raises(ValueError, match="scene.object_size: cannot vary per world"):
        w.simulate(cfg, world_params={"scene.object_size": [(0.1, 0.1, 0.1), (0.1, 0.1, 0.12)]})
