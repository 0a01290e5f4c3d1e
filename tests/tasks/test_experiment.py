"""The case-study run: summary contract, per-variant batches, and the run/sweep commands."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from wamhand_warp.cli import app
from wamhand_warp.tasks.case_study.study import CaseStudy
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.scenario import GraspPhaseCfg, PushCfg, RandomizeCfg
from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks
from wamhand_warp.tasks.case_study.variants import batch_of_variants

runner = CliRunner()

SUMMARY_KEYS = {
    "held", "diverged", "grasp_force_rms_error_n", "carry_force_rms_error_n", "tactile_estimate_rms_error_n",
    "object_slip_m", "y_error_max_m", "table_contact_time_s", "wall_time_s", "real_time_factor",
}  # fmt: skip


def test_summary_contract_of_a_short_run():
    """Run 2 s of the case study: the summary has every contract key, per finger where it says so;
    the run ends before the grasp is established (11 s), so held / dropped / twisted are null with a reason."""
    result = CaseStudy(ExperimentCfg(duration=2.0)).run()
    s = result["summary"]
    assert SUMMARY_KEYS <= set(s)
    for key in ("grasp_force_rms_error_n", "carry_force_rms_error_n", "tactile_estimate_rms_error_n"):
        assert set(s[key]) == {"finger1", "finger2", "thumb"}
    assert s["held"] is None and s["dropped"] is None and s["twisted"] is None and s["diverged"] is False
    assert s["held_reason"] == "run ended at 2 s, before the grasp is established at 11 s"
    assert s["verdict"] == "not judged: " + s["held_reason"]
    rec = result["record"]
    assert rec["time"].shape[0] == 1000  # 500 Hz
    assert rec["clik_error"].shape == (1000, 1, 9) and rec["body_q"].shape[:2] == (1000, 1)
    # the tactile estimate tracks the true forces of the grasp (from 1 s: after the first-contact transient at 0.6 s)
    assert max(s["tactile_estimate_rms_error_n"].values()) < 0.25


def test_batch_of_variants_sets_per_world_parameters():
    """Give each world its variant's object mass, friction and desired forces, without a rebuild."""
    import dataclasses

    base = ExperimentCfg(duration=0.05)
    variants = [
        dataclasses.replace(base, scene=dataclasses.replace(base.scene, object_mass=m, friction=f),
                            scenario=dataclasses.replace(base.scenario, grasp=GraspPhaseCfg(desired_normal_forces=(k * 5.0, k * 5.0, k * 10.0))))
        for m, f, k in ((0.2, 0.8, 1.0), (0.5, 0.6, 1.5))
    ]  # fmt: skip
    case = batch_of_variants(base, variants, keys=[7, 9])
    np.testing.assert_allclose(case.engine.get_world_param("object_mass"), [0.2, 0.5], rtol=1e-6)
    np.testing.assert_allclose(case.engine.get_world_param("friction"), [0.8, 0.6], rtol=1e-6)
    np.testing.assert_allclose(case.desired_forces[1], [7.5, 7.5, 15.0])
    assert case.sensors.noise_key.numpy().tolist() == [7, 9]
    bad = dataclasses.replace(base, scene=dataclasses.replace(base.scene, object_size=(0.1, 0.12, 0.1)))
    with pytest.raises(ValueError, match="scene.object_size cannot vary per world"):
        batch_of_variants(base, [base, bad])


def test_sweep_rows_match_single_runs_of_the_same_variants():
    """Run 3 variants as one batch and each alone (mujoco_warp both): the metrics agree to 1 %."""
    import dataclasses

    base = ExperimentCfg(duration=0.4)
    base = dataclasses.replace(base, sim=dataclasses.replace(base.sim, solver="mujoco_warp"),
                               scenario=dataclasses.replace(base.scenario, grasp=GraspPhaseCfg(closing=False)))  # squeezed: judged from t = 0
    chunk = [{"id": i, "seed": i, "params": {"object_mass": m}} for i, m in enumerate((0.2, 0.35, 0.5))]
    batch = CaseStudyChunks(base, len(chunk))(chunk)
    for v, row in zip(chunk[::2], batch[::2]):
        alone = CaseStudyChunks(base, 1)([v])[0]
        for key in ("object_slip_m", "object_rotation_deg"):
            assert alone[key] == pytest.approx(row[key], rel=1e-2, abs=1e-5), key  # batch size changes float order
        for f in ("finger1", "finger2", "thumb"):
            assert alone["tactile_estimate_rms_error_n"][f] == pytest.approx(row["tactile_estimate_rms_error_n"][f], rel=1e-2)


def test_run_command_writes_every_output(tmp_path):
    """Run 0.3 s from the CLI: config.toml, manifest.json, summary.json, timeseries.h5, figures, recording."""
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", "--duration", "0.3", "--out", str(out), "--seed", "3"])
    assert result.exit_code == 0, result.output
    for name in ("config.toml", "manifest.json", "summary.json", "timeseries.h5", "recording.rrd"):
        assert (out / name).is_file(), name
    assert (out / "figures" / "fig3_contact_forces.png").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["held"] is None and "before the grasp is established" in summary["held_reason"]
    assert json.loads((out / "manifest.json").read_text())["seed"] == 3
    assert "seed = 3" in (out / "config.toml").read_text()
    # every series the case study records has named dimensions and a unit (none falls back to <key>_dimN)
    xr = pytest.importorskip("xarray")
    from wamhand_warp.model.names import GRASP_AXIS_NAMES

    with xr.open_dataset(out / "timeseries.h5", engine="h5netcdf") as ds:
        assert [d for d in ds.sizes if "_dim" in d or "phony" in d] == []
        assert {k: ds[k].attrs.get("units") for k in ds.data_vars if not ds[k].attrs.get("units")} == {}
        assert ds["grasp_load"].dims == ("time", "world", "grasp_axis")
        assert list(ds["grasp_axis"].values) == list(GRASP_AXIS_NAMES)
        assert list(ds["grasp_axis_units"].values) == ["N m"] * 3 + ["N"] * 3
        assert ds["grasp_margin"].dims == ("time", "world") and ds["grasp_margin"].attrs["units"] == "1"


@pytest.mark.parametrize(
    "args, text",
    [
        (["run", "--set", "scene.objct_mass=0.5"], "unknown config key 'scene.objct_mass'"),
        (["run", "--set", "sim.world_count=0"], "world_count"),
        (["run", "--duration", "-1"], "duration"),
        (["run", "--config", "/nonexistent.toml"], "config"),
        (["sweep", "--param", "gravity=[1,2]"], "gravity"),
        (["sweep", "--param", "object_mass=[]"], "object_mass"),
        (["sweep", "--resume", "/nonexistent"], "resume"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, text, tmp_path):
    """Reject bad config keys, values and sweep parameters with one line and exit code 2, writing nothing."""
    result = runner.invoke(app, args + (["--out", str(tmp_path / "o")] if args[0] == "run" else []))
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and text in lines[0], result.output
    assert not (tmp_path / "o").exists()


def test_sweep_resumes_after_a_crash(tmp_path, monkeypatch):
    """Kill a 4-variant sweep after its first chunk; --resume runs only the missing chunk."""
    import wamhand_warp.tasks.case_study.sweep_chunks as ex

    calls = []
    real = ex.run_chunk_case

    def flaky(base, chunk):
        calls.append([v["id"] for v in chunk])
        if len(calls) == 2:
            raise KeyboardInterrupt  # the process is interrupted during chunk 2
        return real(base, chunk)

    monkeypatch.setattr(ex, "run_chunk_case", flaky)
    out = tmp_path / "sweep"
    args = ["sweep", "--param", "object_mass=[0.2,0.3,0.4,0.5]", "--chunk-size", "2", "--duration", "0.1", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code != 0
    assert len(list((out / "chunks").glob("chunk_*"))) == 1
    result = runner.invoke(app, ["sweep", "--resume", str(out), "--chunk-size", "2"])
    assert result.exit_code == 0, result.output
    assert calls == [[0, 1], [2, 3], [2, 3]]
    from wamhand_warp.sweep import load_results

    rows = load_results(out)
    assert (out / "figures" / "success_vs_object_mass.png").is_file()
    assert "object_mass" in result.output  # the failure table
    assert sorted(r["id"] for r in rows) == [0, 1, 2, 3]
    assert sorted(r["param.object_mass"] for r in rows) == [0.2, 0.3, 0.4, 0.5]


def test_a_diverging_world_is_flagged_and_does_not_poison_the_others():
    """Blow up world 1 with a 1e9 N push: it is flagged diverged, world 0 is held as if alone."""
    import dataclasses

    from wamhand_warp.tasks.case_study import scenario as sc

    base = ExperimentCfg(duration=0.3)
    base = dataclasses.replace(base, sim=dataclasses.replace(base.sim, world_count=2, solver="mujoco_warp"),
                               scenario=dataclasses.replace(base.scenario, grasp=GraspPhaseCfg(closing=False)))  # squeezed start
    case = CaseStudy(base)
    pulses = sc.push_profile(dataclasses.replace(base.scenario, push=PushCfg(count=0)))
    blast = sc.PushProfile(start=np.array([[0.05], [0.05]]), duration=np.array([[0.2], [0.2]]),
                           peak_force=np.array([[0.0], [1e9]]), direction=np.array([[[0.0, 1.0, 0.0]]] * 2))  # fmt: skip
    assert pulses.count == 0
    case.pushes = blast
    s = case.run()["summary"]
    assert s["worlds"][1]["diverged"] is True and s["worlds"][1]["held"] is False
    assert s["worlds"][0]["diverged"] is False and s["worlds"][0]["held"] is True
    assert np.isfinite(s["worlds"][0]["object_slip_m"])


def test_randomized_copies_start_from_their_own_yaw():
    """With scenario.randomize.enabled, world 1 starts at its drawn yaw (own IK), world 0 nominal; neither
    diverges (0.3 s: before the grasp is established, so not judged)."""
    import dataclasses

    from wamhand_warp.tasks.case_study import scenario as sc

    base = ExperimentCfg(duration=0.3)
    cfg = dataclasses.replace(base, sim=dataclasses.replace(base.sim, world_count=2, solver="mujoco_warp"),
                              scenario=dataclasses.replace(base.scenario, randomize=RandomizeCfg(enabled=True)))  # fmt: skip
    case = CaseStudy(cfg)
    yaw = sc.world_randomization(cfg.scenario, 2, cfg.sim.seed)["initial_object_yaw"]
    x_axis = sc.quat_to_matrix(case.engine.signals.object_pose.numpy()[:, 3:].astype(np.float64))[:, :, 0]
    np.testing.assert_allclose(np.arctan2(x_axis[:, 1], x_axis[:, 0]), yaw, atol=2e-3)
    assert yaw[0] == cfg.scenario.motion.initial_yaw and yaw[1] != yaw[0]
    s = case.run()["summary"]
    assert all(w["held"] is None and not w["diverged"] for w in s["worlds"]) and s["held"] is None


def test_sweep_shares_chunks_between_processes(tmp_path):
    """Run a 4-chunk sweep with --jobs 2: a second process takes the odd chunks; every variant once."""
    from wamhand_warp.sweep import load_results

    out = tmp_path / "sweep"
    args = ["sweep", "--param", "friction=[0.5,0.6,0.7,0.8]", "--chunk-size", "1", "--duration", "0.05",
            "--jobs", "2", "--out", str(out)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert len(list((out / "chunks").glob("chunk_*"))) == 4
    rows = load_results(out)
    assert sorted(r["param.friction"] for r in rows) == [0.5, 0.6, 0.7, 0.8]


def test_run_exits_0_when_the_object_drops_unless_strict(tmp_path):
    """Run 0.6 s with pad friction 0.05 (the object slides out): exit 0 with a line saying it was not
    held; with --strict, exit 1."""
    args = ["run", "--duration", "0.6", "--no-rerun", "--set", "scenario.grasp.closing=false", "--set", "scene.friction=0.05"]
    res = runner.invoke(app, args + ["--out", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    assert "not held" in res.output
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["held"] is False and summary["dropped"] is True and summary["verdict"].startswith("not held: dropped")
    res = runner.invoke(app, args + ["--out", str(tmp_path / "b"), "--strict"])
    assert res.exit_code == 1, res.output
