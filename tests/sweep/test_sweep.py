"""Sweep spec, variants and the resumable chunked runner (with a fake run_chunk)."""

import json
import math
import os

import numpy as np
import pytest

from wamhand_warp import sweep
from wamhand_warp.tasks.case_study.scenario import ScenarioCfg
from wamhand_warp.tasks.bare_scene import RunCfg
from wamhand_warp.sweep import SweepSpec


def _grid_spec():
    return SweepSpec.from_cli(["object_mass=[0.2,0.3,0.5]", "friction=grid(0.3,1.0,8)"])


def test_grid_is_the_cartesian_product():
    spec = _grid_spec()
    assert spec.mode == "grid"
    vs = sweep.variants(spec)
    assert len(vs) == 3 * 8
    assert [v["id"] for v in vs] == list(range(24))
    pairs = {(v["params"]["object_mass"], v["params"]["friction"]) for v in vs}
    assert len(pairs) == 24
    assert {p[1] for p in pairs} == {0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0}
    assert vs[0]["params"] == {"object_mass": 0.2, "friction": 0.3}
    assert vs[1]["params"] == {"object_mass": 0.2, "friction": 0.4}  # last parameter fastest
    assert len({v["seed"] for v in vs}) == 24  # one seed per variant
    assert sweep.variants(_grid_spec()) == vs


def test_random_sampling_is_reproducible_per_seed():
    make = lambda seed: SweepSpec.from_cli(  # noqa: E731
        ["push_amplitude=uniform(0.5,2)", "ft_noise=loguniform(0.1,10)", "friction=[0.5,0.8]"], samples=50, seed=seed
    )
    a, b, c = sweep.variants(make(1)), sweep.variants(make(1)), sweep.variants(make(2))
    assert make(1).mode == "random" and len(a) == 50
    assert a == b
    assert [v["params"] for v in a] != [v["params"] for v in c]
    assert [v["seed"] for v in a] != [v["seed"] for v in c]
    amp = np.array([v["params"]["push_amplitude"] for v in a])
    noise = np.array([v["params"]["ft_noise"] for v in a])
    assert np.all((amp >= 0.5) & (amp <= 2.0)) and np.all((noise >= 0.1) & (noise <= 10.0))
    assert np.median(noise) < 3.0  # log-uniform: median near 1, a uniform draw would be near 5
    assert {v["params"]["friction"] for v in a} == {0.5, 0.8}


def test_toml_spec_round_trip(tmp_path):
    text = """
mode = "random"
samples = 4
seed = 7
overrides = ["scene.object_size=[0.1,0.12,0.1]"]
[params]
object_mass = [0.2, 0.3]
push_yaw = "uniform(-1.0, 1.0)"
"""
    p = tmp_path / "s.toml"
    p.write_text(text)
    spec = SweepSpec.from_toml(p)
    assert spec.samples == 4 and spec.seed == 7 and spec.names == ("object_mass", "push_yaw")
    again = SweepSpec.loads(spec.dumps_toml())
    assert again == spec and again.hash() == spec.hash()
    assert SweepSpec.loads(text.replace("seed = 7", "seed = 8")).hash() != spec.hash()


@pytest.mark.parametrize(
    "params, kwargs, match",
    [
        (["objct_mass=[0.2]"], {}, r"unknown sweep parameter 'objct_mass'; allowed: object_mass \[0.01, 5\] kg"),
        (["object_mass=[]"], {}, r"object_mass: empty value list"),
        (["object_mass=[0.2,9.0]"], {}, r"object_mass: value 9\.0 out of range; allowed \[0\.01, 5\] kg"),
        (["friction=grid(0.0,1.0,4)"], {}, r"friction: value 0\.0 out of range; allowed \[0\.05, 2\]"),
        (["friction=grid(0.3,1.0)"], {}, r"grid\(low, high, count\) takes 3 arguments"),
        (["push_amplitude=uniform(1,2)"], {"mode": "grid"}, r"use mode = 'random'"),
        (["push_amplitude=uniform(1,2)"], {}, r"samples: random mode needs samples >= 1"),
        (["ft_noise=loguniform(0,2)"], {"samples": 3}, r"loguniform needs low > 0"),
        (["friction=[0.5]", "friction=[0.6]"], {}, r"'friction' given twice"),
        (["friction"], {}, r"expected name=values"),
    ],
)
def test_registry_validation(params, kwargs, match):
    with pytest.raises(ValueError, match=match):
        SweepSpec.from_cli(params, **kwargs)


def test_registry_covers_the_required_parameters():
    need = {"object_mass", "friction", "push_amplitude", "push_yaw", "tactile_rate", "tactile_noise",
            "ft_bias_force", "ft_noise", "impedance_stiffness", "impedance_damping", "planner_gain",
            "internal_force"}  # fmt: skip
    assert need <= set(sweep.REGISTRY)


def test_apply_variant():
    cfg, scen = sweep.apply_variant(
        RunCfg(),
        {"object_mass": 0.5, "ft_noise": 2.0, "ft_bias_force": 1.5, "internal_force": 2.0, "tactile_rate": 100.0},
        scenario=ScenarioCfg(),
    )
    assert cfg.scene.object_mass == 0.5
    np.testing.assert_allclose(cfg.sensors.ft_noise_sigma, 2.0 * np.array(RunCfg().sensors.ft_noise_sigma))
    assert cfg.sensors.ft_bias == (1.5, 1.5, 1.5, 0.0, 0.0, 0.0)
    assert cfg.sensors.tactile_rate_hz == 100.0
    assert scen.grasp.desired_normal_forces == (10.0, 10.0, 20.0)
    with pytest.raises(ValueError, match=r"sweep parameter 'impedance_stiffness' -> controller\.impedance"):
        sweep.apply_variant(RunCfg(), {"impedance_stiffness": 2.0})


def _metrics(v):
    m = v["params"]["object_mass"]
    return {
        "held": v["params"]["friction"] > 0.35,
        "diverged": m == 0.5 and v["params"]["friction"] == 1.0,
        "carry_force_rms_error_n": {"finger1": m, "finger2": 2 * m, "thumb": 3 * m},
    }


def test_chunked_run_resumes_after_a_failure(tmp_path):
    spec = _grid_spec()  # 24 variants, chunks of 5 -> 5 chunks
    calls = []

    def failing(chunk):
        calls.append([v["id"] for v in chunk])
        if len(calls) == 3:
            raise RuntimeError("engine blew up in chunk 2")
        return [_metrics(v) for v in chunk]

    with pytest.raises(RuntimeError, match="chunk 2"):
        sweep.run_sweep(spec, tmp_path, failing, chunk_size=5)
    ext = "parquet" if sweep.storage.HAVE_ARROW else "csv"
    assert sorted(os.listdir(tmp_path / "chunks")) == [f"chunk_00000.{ext}", f"chunk_00001.{ext}"]
    assert not (tmp_path / f"results.{ext}").exists()
    meta = json.loads((tmp_path / "sweep.json").read_text())
    assert meta["spec_hash"] == spec.hash() and meta["chunk_count"] == 5
    assert SweepSpec.from_toml(tmp_path / "sweep.toml") == spec

    with pytest.raises(ValueError, match="pass resume=True"):
        sweep.run_sweep(spec, tmp_path, failing, chunk_size=5)
    with pytest.raises(ValueError, match="same chunk size"):
        sweep.run_sweep(spec, tmp_path, failing, chunk_size=4, resume=True)

    resumed = []
    progress = []

    def ok(chunk):
        resumed.append([v["id"] for v in chunk])
        return [_metrics(v) for v in chunk]

    rows = sweep.run_sweep(spec, tmp_path, ok, chunk_size=5, resume=True, progress=lambda *a: progress.append(a))
    assert resumed == [[10, 11, 12, 13, 14], [15, 16, 17, 18, 19], [20, 21, 22, 23]]  # only chunks 2, 3, 4
    assert progress == [(0, 5, False), (1, 5, False), (2, 5, True), (3, 5, True), (4, 5, True)]

    disk = sweep.load_results(tmp_path)
    assert [r["id"] for r in disk] == list(range(24)) == [r["id"] for r in rows]
    vs = sweep.variants(spec)
    for r, v in zip(disk, vs):
        assert r["seed"] == v["seed"]
        assert r["param.object_mass"] == v["params"]["object_mass"]
        assert r["carry_force_rms_error_n.thumb"] == pytest.approx(3 * v["params"]["object_mass"])
    diverged = [r["id"] for r in disk if r["diverged"]]
    assert diverged == [23]  # mass 0.5, friction 1.0: the row stays, flagged


def test_resume_into_another_sweep_raises_and_writes_nothing(tmp_path):
    sweep.run_sweep(_grid_spec(), tmp_path, lambda ch: [_metrics(v) for v in ch], chunk_size=10)
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    other = SweepSpec.from_cli(["object_mass=[0.2,0.3]", "friction=grid(0.3,1.0,8)"])
    called = []
    with pytest.raises(ValueError, match="output folder holds a different sweep"):
        sweep.run_sweep(other, tmp_path, lambda ch: called.append(1) or [], chunk_size=10, resume=True)
    assert called == []
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")} == before


def test_run_chunk_must_return_one_dict_per_variant(tmp_path):
    with pytest.raises(ValueError, match="returned 1 metric dicts for a chunk of 5"):
        sweep.run_sweep(_grid_spec(), tmp_path, lambda ch: [{}], chunk_size=5)


def test_failure_table_and_success_rate(tmp_path):
    rows = sweep.run_sweep(_grid_spec(), tmp_path, lambda ch: [_metrics(v) for v in ch], chunk_size=8)
    x, rate, n = sweep.success_rate_by_param(rows, "friction")
    np.testing.assert_allclose(x, [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    np.testing.assert_allclose(rate, [0, 1, 1, 1, 1, 1, 1, 2 / 3])  # 0.3: not held; 1.0: one diverged
    assert n.tolist() == [3] * 8
    x, rate, n = sweep.success_rate_by_param(tmp_path, "object_mass")
    np.testing.assert_allclose(rate, [7 / 8, 7 / 8, 6 / 8])
    table = sweep.failure_table(rows, sort_by="carry_force_rms_error_n.thumb", worst=2)
    assert "24 variants, 4 failed (16.7 %)" in table
    lines = {tuple(line.split()[:2]): line.split()[2:] for line in table.splitlines() if line.startswith(("friction", "object_mass"))}
    assert lines[("friction", "0.3")] == ["3", "3", "100.0%"]
    assert lines[("object_mass", "0.5")] == ["8", "2", "25.0%"]
    worst = table.split("worst failed variants")[1].splitlines()[1:]
    assert worst[0].startswith("  id 16:") and "diverged" not in worst[0]  # mass 0.5 first
    assert worst[1].startswith("  id 23:") and worst[1].endswith("diverged")
    with pytest.raises(ValueError, match="no parameter 'mass'"):
        sweep.success_rate_by_param(rows, "mass")


def test_rows_with_no_outcome_judged_are_neither_failures_nor_successes(tmp_path):
    """Rows of runs too short to judge (success and held null, not diverged) are left out of the rates
    and the failure count; the first line says how many and why; a diverged row with no outcome is a
    failure. The rows go through a chunk file (the flags stay bool with nulls)."""
    why = "run ended at 0.5 s, before the grasp is established at 11 s"
    rows = [{"id": 0, "param.friction": 0.4, "success": None, "held": None, "diverged": False, "held_reason": why},
            {"id": 1, "param.friction": 0.4, "success": None, "held": None, "diverged": False, "held_reason": why},
            {"id": 2, "param.friction": 0.8, "success": True, "held": True, "diverged": False, "held_reason": None},
            {"id": 3, "param.friction": 0.8, "success": False, "held": None, "diverged": True, "held_reason": None},
            {"id": 4, "param.friction": 0.8, "success": False, "held": False, "diverged": False, "held_reason": "twisted"}]  # fmt: skip
    path = sweep.write_rows(rows, tmp_path / "chunk.parquet")
    import pyarrow.parquet as pq

    schema = pq.read_schema(path)
    assert str(schema.field("success").type) == "bool" and str(schema.field("held").type) == "bool"
    back = sweep.read_rows(path)
    assert sweep.judged_mask(back).tolist() == [False, False, True, True, True]
    assert sweep.failed_mask(back).tolist() == [False, False, False, True, True]
    assert sweep.rate_table(back, "friction") == [("0.8", 0.8, 1, 3)]  # 0.4: none judged, no point
    table = sweep.failure_table(back)
    assert table.startswith(f"5 variants, 2 not judged ({why}); 2 failed of 3 judged (66.7 %)")
    lines = {tuple(ln.split()[:2]): ln.split()[2:] for ln in table.splitlines() if ln.startswith("friction")}
    assert lines[("friction", "0.4")] == ["0", "0", "-"] and lines[("friction", "0.8")] == ["3", "2", "66.7%"]
    # every row judged: the first line as before
    assert sweep.failure_table(back[2:]).startswith("3 variants, 2 failed (66.7 %)")


def test_a_world_with_no_outcome_is_a_row_with_success_null():
    from wamhand_warp.tasks.case_study.variants import world_metrics

    w = {"world": 0, "held": None, "diverged": False, "held_reason": "run ended at 2 s, ..."}
    assert world_metrics(w)["success"] is None and "world" not in world_metrics(w)
    assert world_metrics({**w, "diverged": True})["success"] is False
    assert world_metrics({**w, "held": True}, "mujoco_c") == {"held": True, "diverged": False,
                                                              "held_reason": "run ended at 2 s, ...",
                                                              "success": True, "solver": "mujoco_c"}  # fmt: skip


def test_binned_success_rate_for_continuous_parameters():
    rows = [{"id": i, "param.push_amplitude": a, "held": a < 1.0} for i, a in enumerate(np.linspace(0, 2, 40))]
    x, rate, n = sweep.success_rate_by_param(rows, "push_amplitude", bins=4)
    np.testing.assert_allclose(x, [0.25, 0.75, 1.25, 1.75])
    np.testing.assert_allclose(rate, [1, 1, 0, 0])
    assert n.sum() == 40
    assert math.isclose(float(rate.mean()), 0.5)


def test_csv_fallback_without_pyarrow(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep.storage, "HAVE_ARROW", False)
    rows = sweep.run_sweep(_grid_spec(), tmp_path, lambda ch: [_metrics(v) for v in ch], chunk_size=10)
    assert sorted(os.listdir(tmp_path / "chunks")) == ["chunk_00000.csv", "chunk_00001.csv", "chunk_00002.csv"]
    disk = sweep.load_results(tmp_path / "results.csv")
    assert [r["id"] for r in disk] == list(range(24))
    assert disk[23]["diverged"] is True and disk[0]["held"] is False
    assert disk[5]["carry_force_rms_error_n.finger2"] == pytest.approx(rows[5]["carry_force_rms_error_n.finger2"])


def test_a_write_cut_by_an_interrupt_leaves_no_temp_file_and_resume_redoes_it(tmp_path, monkeypatch):
    """KeyboardInterrupt inside a chunk's write (after its temp file exists): no chunk file and no temp
    file stay; a temp file left by a killed process is removed when the sweep resumes, and the resumed
    sweep writes every chunk."""
    spec = _grid_spec()
    real = sweep.storage.pq.write_table if sweep.storage.HAVE_ARROW else None
    calls = {"n": 0}

    def cut(table, where, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(table, where, *a, **kw)

    if real is None:
        pytest.skip("needs pyarrow")
    monkeypatch.setattr(sweep.storage.pq, "write_table", cut)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(spec, tmp_path, lambda chunk: [_metrics(v) for v in chunk], chunk_size=5)
    assert sorted(os.listdir(tmp_path / "chunks")) == ["chunk_00000.parquet"]
    monkeypatch.setattr(sweep.storage.pq, "write_table", real)
    stray = tmp_path / "chunks" / ".chunk_00001.parquet.abc123.tmp"  # what a SIGKILL mid-write leaves
    stray.write_bytes(b"PAR1 cut")
    rows = sweep.run_sweep(spec, tmp_path, lambda chunk: [_metrics(v) for v in chunk], chunk_size=5, resume=True)
    assert [r["id"] for r in rows] == list(range(24))
    assert sorted(os.listdir(tmp_path / "chunks")) == [f"chunk_{k:05d}.parquet" for k in range(5)]
