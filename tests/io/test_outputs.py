"""Output writers: figures (matplotlib), the Rerun recording, the manifest, the viewer helper."""

from __future__ import annotations

import json
import re
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from wamhand_warp.io import figures as io_figures
from wamhand_warp.tasks.case_study import figures

from wamhand_warp.io import manifest

from wamhand_warp.io import recording

T, W = 200, 2
PHASES = {"motion start": 2.4, "table contact": 3.2, "motion end": 4.0}


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name}: not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def mjcf_text() -> str:
    from wamhand_warp.model.scene import SceneCfg, scene_mjcf

    return scene_mjcf(SceneCfg())


def _synthetic_record(mjcf: str | None, *, full: bool = True) -> dict:
    """Analytic signals on T samples (dt = 25 ms, 5 s) in W worlds."""
    t = np.linspace(0.0, 5.0, T)
    w = np.arange(W)[None, :, None]
    s = np.sin(2 * np.pi * 0.4 * t)[:, None, None]
    c = np.cos(2 * np.pi * 0.4 * t)[:, None, None]
    desired = np.broadcast_to(np.array([5.0, 5.0, 10.0]), (T, W, 3)).astype(np.float32)
    true_force = np.concatenate([desired * (1 - np.exp(-t))[:, None, None], 0.5 * np.abs(s) + 0 * w], axis=2)
    rec: dict = {
        "time": t,
        "true_force": true_force.astype(np.float32),
        "tactile_force": (true_force + 0.2 * s).astype(np.float32),
        "desired_force": desired,
        "interaction_wrench": np.concatenate([3 * s * np.ones((1, W, 3)), 0.3 * c * np.ones((1, W, 3))], axis=2),
        "ft_wrench": np.concatenate([3 * s * np.ones((1, W, 3)), 0.3 * c * np.ones((1, W, 3))], axis=2),
        "clik_error": 1e-3 * np.tile(s, (1, W, 9)) * (1 + w),
        "object_pose_error": 1e-2 * np.tile(c, (1, W, 6)),
        "push_wrench": np.concatenate([10 * np.clip(s, 0, None) * np.ones((1, W, 3)), np.zeros((T, W, 3))], axis=2),
        "grasp_margin": (0.6 - 0.3 * np.abs(s[..., 0]) + 0 * w[..., 0]).astype(np.float32),
        "grasp_load": np.tile(0.1 * s, (1, W, 6)).astype(np.float32),
        "grasp_capacity": np.tile(np.array([0.2, 0.8, 0.8, np.inf, 12.0, 12.0], np.float32), (T, W, 1)),
        "phases": dict(PHASES),
    }
    if not full:
        return rec
    import mujoco

    model = mujoco.MjModel.from_xml_string(mjcf)
    data = mujoco.MjData(model)
    names = [model.body(b).name for b in range(1, model.nbody)]
    body_q = np.zeros((T, W, len(names), 7))
    obj = names.index("object")
    for k in range(T):
        data.qpos[:] = model.qpos0
        data.qpos[1] = 0.5 + 0.3 * s[k, 0, 0]  # J2 swings
        mujoco.mj_forward(model, data)
        body_q[k, :, :, 0:3] = data.xpos[1:]
        body_q[k, :, :, 3:6] = data.xquat[1:, 1:4]
        body_q[k, :, :, 6] = data.xquat[1:, 0]
    body_q[:, :, obj, 0:3] = np.array([0.55, 0.0, 0.5]) + 0.1 * t[:, None, None] * np.array([1.0, 0.0, -1.0])
    rec["body_q"] = body_q.astype(np.float32)
    rec["body_names"] = names
    C = 8
    cnt = (np.arange(T) % (C + 1))[:, None] * np.ones((1, W), dtype=np.int32)
    rec["contact_count"] = cnt.astype(np.int32)
    rec["contact_point"] = (body_q[:, :, obj, None, 0:3] + 0.05 * np.random.default_rng(0).standard_normal((T, W, C, 3))).astype(
        np.float32
    )
    rec["contact_force"] = np.tile(np.array([0.0, 0.0, 5.0], np.float32), (T, W, C, 1))
    rec["tactile_pressure"] = (np.abs(s)[..., None] * np.linspace(0, 1.5, 24)[None, None, None, :] * np.ones((1, W, 4, 1))).astype(
        np.float32
    )
    rec["mjcf"] = mjcf
    return rec


# ------------------------------------------------------------------------------------------ figures


def test_write_figures_all_files(tmp_path, mjcf_text):
    rec = _synthetic_record(mjcf_text, full=False)
    paths = figures.write_figures(rec, tmp_path, world=1, phases=PHASES)
    assert [p.name for p in paths] == list(figures.FIGURE_FILES)
    for p in paths:
        assert p.parent == tmp_path / "figures" and p.is_file()
        width, height = _png_size(p)
        assert 600 <= width <= 2000 and 300 <= height <= 2000, (p.name, width, height)
        assert 10_000 < p.stat().st_size < 2_000_000, p.name


def test_write_figures_skips_missing_data(tmp_path):
    rec = {"time": np.linspace(0, 1, 50), "true_force": np.ones((50, 1, 4)), "clik_error": np.zeros((50, 1, 6))}
    paths = figures.write_figures(rec, tmp_path)
    assert sorted(p.name for p in paths) == ["fig3_contact_forces.png", "fig6_clik_error.png"]
    with pytest.raises(ValueError, match="time"):
        figures.write_figures({"true_force": np.ones((5, 1, 4))}, tmp_path)


def test_plot_sweep_discrete_and_continuous(tmp_path):
    """Group discrete values and bin continuous ones with the table's rate_table; draw each."""
    from wamhand_warp.sweep.analysis import failure_table, rate_table, wilson_interval

    rng = np.random.default_rng(1)
    discrete = [{"id": i, "param.friction": f, "success": bool(rng.random() < f), "diverged": False}
                for i, f in enumerate(np.repeat([0.2, 0.4, 0.8], 10))]  # fmt: skip
    rates = rate_table(discrete, "friction")
    assert [r[3] for r in rates] == [10, 10, 10]
    for label, x, ok, n in rates:  # the figure's numbers are the printed table's
        assert f"{label:<22} {n:>6} {n - ok:>7}" in failure_table(discrete)
        assert ok == sum(r["success"] for r in discrete if r["param.friction"] == x)
    cont = [{"id": i, "param.mass": float(m), "success": bool(m < 0.5)} for i, m in enumerate(rng.uniform(0.1, 1.0, 60))]
    rates = rate_table(cont, "mass", bins=6)
    assert 1 <= len(rates) <= 6 and sum(r[3] for r in rates) == 60
    assert rates[0][2] / rates[0][3] == 1.0 and rates[-1][2] == 0
    lo, hi = wilson_interval(5, 10)  # p = 0.5, n = 10: 0.237 .. 0.763
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    for rows, name in ((discrete, "friction"), (cont, "mass"), ([{"param.x": 1.0, "success": True}], "x")):
        out = io_figures.plot_sweep(rows, name, tmp_path / f"sweep_{name}.png")
        _png_size(out)
        assert out.stat().st_size > 5_000


# ------------------------------------------------------------------------------------------ recording


def _rrd_entities(path: Path) -> tuple[set[str], int] | None:
    """Entity paths and blueprint count of an .rrd, or None when this rerun has no reader."""
    import rerun as rr

    reader_cls = getattr(getattr(rr, "chunk", None), "RrdReader", None)
    if reader_cls is None:
        return None
    reader = reader_cls(path)
    ents = {c.entity_path for c in reader.stream().to_chunks()}
    return ents, len(reader.blueprints())


def test_subsample_indices():
    t = np.arange(0.0, 2.0, 0.001)
    idx = recording.subsample_indices(t, 50)
    assert idx[0] == 0 and idx[-1] == t.size - 1
    assert 100 <= idx.size <= 101
    assert np.all(np.diff(t[idx[:-1]]) >= 0.02 - 1e-9)
    assert recording.subsample_indices(t[:3], 0).tolist() == [0, 1, 2]


def test_write_recording_full(tmp_path, mjcf_text):
    rec = _synthetic_record(mjcf_text)
    path = recording.write_recording(rec, tmp_path / "run.rrd", mjcf_text, world=1, max_rate_hz=20, plots=figures.RECORDING_PLOTS)
    assert path.is_file() and path.stat().st_size > 20_000
    assert path.read_bytes()[:4] == b"RRF2"  # rerun's file magic (0.41)
    got = _rrd_entities(path)
    if got is None:
        pytest.skip("this rerun-sdk has no .rrd reader")
    ents, n_blueprints = got
    assert n_blueprints == 1
    expected = {
        "/world/bodies/object",
        "/world/bodies/object/geoms/boxes",
        "/world/bodies/object/geoms/capsules",
        "/world/bodies/wam_base/geoms/cylinders",
        "/world/bodies/bh_f1_outer/tactile",
        "/world/bodies/bh_palm/tactile",
        "/world/static_geoms/boxes",
        "/world/contacts/points",
        "/world/contacts/forces",
        "/tactile/finger1",
        "/tactile/palm",
        "/plots/fig3_contact_forces/thumb/desired",
        "/plots/fig5_interaction_wrench/torque/mz",
        "/plots/fig6_clik_error/fingers/thumb",
        "/plots/fig7_object_pose_error/orientation/z",
        "/plots/push/force/fx",
        "/events",
    }
    assert expected <= ents, sorted(expected - ents)


def _rrd_content(path: Path) -> dict:
    """What an .rrd holds, whatever its chunks and log order: per (entity, static, component), the
    sorted (sim_time, value) rows (row ids and the recording's start time left out)."""
    import collections

    import rerun as rr

    out = collections.defaultdict(list)
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times = batch.column("sim_time").to_pylist() if "sim_time" in names else [None] * batch.num_rows
        for name in names:
            if name.startswith("rerun.controls") or name in ("sim_time", "log_time", "log_tick") or "start_time" in name:
                continue
            for t, v in zip(times, batch.column(name).to_pylist()):
                if v is not None:
                    out[(chunk.entity_path, chunk.is_static, name)].append((t, repr(v)))
    return {k: sorted(v) for k, v in out.items()}


def test_a_recording_streamed_in_blocks_holds_what_one_block_does(tmp_path, mjcf_text):
    """RecordingWriter fed 7-row blocks, logged 16 rows at a time (batches that cut the 20 Hz buckets
    and the blocks anywhere): the same entities, times and values as write_recording of the whole
    record (the same 3D subsampling, the final sample, one tactile colour scale, the phases)."""
    if getattr(getattr(__import__("rerun"), "chunk", None), "RrdReader", None) is None:
        pytest.skip("this rerun-sdk has no .rrd reader")
    rec = _synthetic_record(mjcf_text)
    one = recording.write_recording(rec, tmp_path / "one.rrd", mjcf_text, world=1, max_rate_hz=20, phases=PHASES, plots=figures.RECORDING_PLOTS)
    writer = recording.RecordingWriter(tmp_path / "blocks.rrd", mjcf_text, 1, 20, body_names=rec["body_names"], plots=figures.RECORDING_PLOTS,
                                       batch_rows=16)  # fmt: skip
    series = [k for k, v in rec.items() if isinstance(v, np.ndarray) and v.shape[0] == T]
    for i in range(0, T, 7):
        writer.append({k: (rec[k][i : i + 7] if k in series else rec[k]) for k in rec})
    blocks = writer.finish(PHASES)
    a, b = _rrd_content(one), _rrd_content(blocks)
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []
    assert len(a[("/world/bodies/object", False, "Transform3D:translation")]) == recording.subsample_indices(rec["time"], 20).size
    assert a[("/plots/fig3_contact_forces/thumb/true", False, "Scalars:scalars")][-1][0] is not None


def test_the_pool_streamed_during_the_run_writes_what_this_process_does(tmp_path, mjcf_text):
    """Two workers streamed world 0 of the record block by block (as a run makes it) draw PNGs byte for
    byte this process's, and the recording worker's file holds what write_recording writes; a pool
    whose stream missed a block is sent the whole record instead (the same figures)."""
    if getattr(getattr(__import__("rerun"), "chunk", None), "RrdReader", None) is None:
        pytest.skip("this rerun-sdk has no .rrd reader")
    from wamhand_warp.io.figure_worker import write_figures_atomic
    from wamhand_warp.io.output_pool import OutputPool, world0
    from wamhand_warp.tasks.case_study.outputs import RECORDING_KEYS

    rec = _synthetic_record(mjcf_text)
    rec.pop("phases")
    series = [k for k, v in rec.items() if isinstance(v, np.ndarray) and v.shape[0] == T]
    blocks = [{k: (rec[k][i : i + 32] if k in series else rec[k]) for k in series} for i in range(0, T, 32)]
    fig_record = world0(rec, figures.FIGURE_KEYS)
    job = {"record": world0(rec, RECORDING_KEYS), "mjcf_text": mjcf_text}
    for name, streamed in (("streamed", blocks), ("cut", blocks[:-1])):
        out = tmp_path / name
        out.mkdir()
        pool = OutputPool(2, figures=figures.__name__, rerun=True, mjcf_text=mjcf_text).start()
        try:
            pool.begin_stream(figures.FIGURE_KEYS, RECORDING_KEYS, body_names=np.asarray(rec["body_names"]))
            for block in streamed:
                pool.stream(block)
            pool.end_stream()
            assert [w.streamed_rows for w in pool._workers] == [sum(b["time"].shape[0] for b in streamed)] * 2
            written = pool.write(out, PHASES, fig_record, recording=job)
        finally:
            pool.close()
        assert sorted(Path(p).name for p in written) == sorted(figures.FIGURE_FILES) + ["recording.rrd"]
    (tmp_path / "here").mkdir()
    write_figures_atomic(fig_record, tmp_path / "here", PHASES, figures.__name__)
    for name in figures.FIGURE_FILES:
        here = (tmp_path / "here" / "figures" / name).read_bytes()
        assert (tmp_path / "streamed" / "figures" / name).read_bytes() == here, name
        assert (tmp_path / "cut" / "figures" / name).read_bytes() == here, name
    ref = _rrd_content(recording.write_recording(job["record"], tmp_path / "ref.rrd", mjcf_text, world=0, phases=PHASES, plots=figures.RECORDING_PLOTS))
    for name in ("streamed", "cut"):
        got = _rrd_content(tmp_path / name / "recording.rrd")
        assert got.keys() == ref.keys() and [k for k in ref if ref[k] != got[k]] == [], name
    assert not [p for p in tmp_path.rglob("*") if ".tmp" in p.name]


def test_write_recording_missing_optional_keys(tmp_path, mjcf_text):
    full = _synthetic_record(mjcf_text)
    # Only the time and one series, no geometry.
    minimal = {"time": full["time"], "clik_error": full["clik_error"]}
    p1 = recording.write_recording(minimal, tmp_path / "minimal.rrd", None, plots=figures.RECORDING_PLOTS)
    assert p1.stat().st_size > 0
    # Geometry and poses but no contacts, tactile, plots or phases; body_names lacking the arm.
    names = full["body_names"]
    keep = [i for i, n in enumerate(names) if not n.startswith("wam_link")]
    partial = {"time": full["time"], "body_q": full["body_q"][:, :, keep], "body_names": [names[i] for i in keep]}
    p2 = recording.write_recording(partial, tmp_path / "partial.rrd", mjcf_text, world=0, plots=figures.RECORDING_PLOTS)
    got = _rrd_entities(p2)
    if got is not None:
        ents = got[0]
        assert "/world/bodies/object" in ents and "/world/bodies/wam_base" in ents  # welded: static pose
        assert "/world/bodies/wam_link3" not in ents and not any(e.startswith("/plots") for e in ents)
    # A bad MJCF does not lose the rest.
    p3 = recording.write_recording(minimal, tmp_path / "bad.rrd", "<mujoco><worldbody><geom/></mujoco", plots=figures.RECORDING_PLOTS)
    assert p3.stat().st_size > 0
    with pytest.raises(ValueError, match="time"):
        recording.write_recording({}, tmp_path / "none.rrd", None, plots=figures.RECORDING_PLOTS)


def test_open_viewer_without_display(tmp_path, monkeypatch, mjcf_text):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = recording.write_recording({"time": np.linspace(0, 1, 10)}, tmp_path / "v.rrd", None, plots=figures.RECORDING_PLOTS)
    assert recording.view_command(path) == f"rerun {path}"
    msg = recording.open_viewer(path)
    assert isinstance(msg, str) and f"rerun {path}" in msg
    assert "viewer started" not in msg


# ------------------------------------------------------------------------------------------ manifest

_MANIFEST_KEYS = {
    "created_utc",
    "cfg_hash",
    "seed",
    "device",
    "wall_time_s",
    "python",
    "platform",
    "cpu_count",
    "packages",
}


def test_manifest(tmp_path):
    path = manifest.write_manifest(tmp_path / "out", cfg_hash="abc123", seed=7, device="cpu", wall_time_s=1.5, extra={"n": np.int64(3)})
    man = json.loads(path.read_text())
    assert path.name == "manifest.json"
    assert _MANIFEST_KEYS <= set(man)
    assert set(manifest.PACKAGES) <= set(man["packages"])
    assert man["packages"]["numpy"] == np.__version__
    assert man["seed"] == 7 and man["cfg_hash"] == "abc123" and man["wall_time_s"] == 1.5 and man["extra"] == {"n": 3}
    assert man["created_utc"].endswith("+00:00")
    # the revision is that of the work tree holding the installed package (a venv inside a clone
    # reports the clone), or absent
    expected = manifest.git_info()
    if shutil.which("git") is None or expected is None:
        assert "git" not in man
        pytest.skip("not in a git work tree")
    assert man["git"]["revision"] == expected["revision"]
    assert re.fullmatch(r"[0-9a-f]{40}", man["git"]["revision"])
    assert isinstance(man["git"]["dirty"], bool)


def test_manifest_outside_repo(tmp_path):
    assert manifest.git_info(tmp_path) is None
    man = manifest.build_manifest(cfg_hash="x", seed=0, device="cpu", wall_time_s=0.0, repo_path=tmp_path)
    assert "git" not in man
