"""Time series streamed to HDF5: chunked, labelled, units, memory bounded by one chunk."""

import h5py
import numpy as np
import pytest

from wamhand_warp.io import timeseries
from wamhand_warp.tasks.case_study.task import TASK as CASE_STUDY

LAYOUT = CASE_STUDY.layout()


def _sample(k, w=3):
    return {"time": 0.002 * (k + 1), "object_pose": np.full((w, 7), k, dtype=np.float64),
            "true_force": np.arange(4 * w, dtype=np.float32).reshape(w, 4) + k, "contact_count": np.full(w, k, np.int32)}  # fmt: skip


def test_streamed_file_equals_the_stacked_record(tmp_path):
    """Append 1000 samples in chunks of 64: the file holds them all, equal to the stacked arrays,
    with dimension names, units and the chunk depth."""
    path = tmp_path / "ts.h5"
    samples = [_sample(k) for k in range(1000)]
    with timeseries.TimeseriesWriter(path, chunk_samples=64, attrs={"cfg_hash": "abc"}, layout=LAYOUT) as w:
        for s in samples:
            w.append(s)
        assert w.samples == 960 and w._pending == 40  # flushed chunk by chunk, one chunk buffered
    back = timeseries.read(path)
    for key in samples[0]:
        np.testing.assert_array_equal(back[key], np.stack([np.asarray(s[key]) for s in samples]))
    with h5py.File(path) as f:
        ds = f["object_pose"]
        assert ds.chunks == (64, 3, 7) and ds.compression == "gzip"
        assert [d.label for d in ds.dims] == ["time", "world", "pose_component"]
        assert ds.attrs["units"] == "m | quaternion xyzw" and f["time"].attrs["units"] == "s"
        assert f.attrs["samples"] == 1000 and f.attrs["cfg_hash"] == "abc"
        assert f["true_force"].dtype == np.float32


def test_a_run_that_stops_keeps_the_flushed_chunks(tmp_path):
    """Leave the writer unclosed (a crash): the flushed chunks are readable."""
    path = tmp_path / "ts.h5"
    w = timeseries.TimeseriesWriter(path, chunk_samples=10, layout=LAYOUT)
    for k in range(25):
        w.append(_sample(k))
    w._file.close()  # the process dies without close(): the last 5 samples are lost, 20 are on disk
    assert timeseries.read(path)["time"].shape == (20,)


def test_write_record_uses_the_same_layout(tmp_path):
    """Write a whole record at once: same datasets, labels and units as the streamed file."""
    rec = {k: np.stack([np.asarray(_sample(i)[k]) for i in range(50)]) for k in _sample(0)}
    rec["body_names"] = np.asarray(["palm", "object"])
    timeseries.write_record(tmp_path / "a.h5", rec, layout=LAYOUT)
    back = timeseries.read(tmp_path / "a.h5")
    assert back["body_names"].tolist() == ["palm", "object"]
    np.testing.assert_array_equal(back["true_force"], rec["true_force"])
    with h5py.File(tmp_path / "a.h5") as f:
        assert [d.label for d in f["true_force"].dims] == ["time", "world", "pad"]


def test_bad_samples_are_refused(tmp_path):
    """Refuse a changed shape or key set, naming the key."""
    with timeseries.TimeseriesWriter(tmp_path / "ts.h5", layout=LAYOUT) as w:
        w.append(_sample(0))
        with pytest.raises(ValueError, match="object_pose: expected shape"):
            w.append(_sample(1, w=4))
        with pytest.raises(ValueError, match="sample keys changed"):
            w.append({"time": 1.0})


def test_blocks_and_samples_give_the_same_file(tmp_path):
    """Write blocks of 100 samples (the run loop's block recorder): same arrays, labels and units."""
    samples = [_sample(k) for k in range(250)]
    with timeseries.TimeseriesWriter(tmp_path / "b.h5", chunk_samples=64, layout=LAYOUT) as w:
        for i in range(0, 250, 100):
            w.append_block({k: np.stack([np.asarray(s[k]) for s in samples[i : i + 100]]) for k in samples[0]})
        assert w.samples == 250
    back = timeseries.read(tmp_path / "b.h5")
    np.testing.assert_array_equal(back["object_pose"], np.stack([s["object_pose"] for s in samples]))
    with h5py.File(tmp_path / "b.h5") as f:
        assert [d.label for d in f["true_force"].dims] == ["time", "world", "pad"] and f["true_force"].attrs["units"] == "N"
    with pytest.raises(ValueError, match="one length along time"):
        with timeseries.TimeseriesWriter(tmp_path / "c.h5", layout=LAYOUT) as w:
            w.append_block({"time": np.zeros(3), "true_force": np.zeros((2, 1, 4))})


def _case_study_block(n=40, w=2, bodies=5, contacts=6):
    rng = np.random.default_rng(0)
    shapes = {"true_force": (w, 4), "tactile_force": (w, 4), "desired_force": (w, 3), "interaction_wrench": (w, 6),
              "ft_wrench": (w, 6), "clik_error": (w, 9), "object_pose_error": (w, 6), "object_pose": (w, 7),
              "palm_pose": (w, 7), "push_wrench": (w, 6), "hand_target_offset": (w, 3), "env_force": (w,), "arm_q": (w, 7), "hand_q": (w, 8),
              "body_q": (w, bodies, 7), "contact_point": (w, contacts, 3), "contact_force": (w, contacts, 3),
              "tactile_pressure": (w, 4, 24), "grasp_margin": (w,), "grasp_load": (w, 6), "grasp_capacity": (w, 6),
              "true_grasp_margin": (w,), "true_grasp_load": (w, 6), "true_grasp_capacity": (w, 6),
              "true_pad_friction_usage": (w, 3)}  # fmt: skip
    block = {"time": 0.002 * np.arange(1, n + 1)}
    block.update({k: rng.standard_normal((n, *s)).astype(np.float32) for k, s in shapes.items()})
    block["contact_count"] = rng.integers(0, contacts, (n, w)).astype(np.int32)
    block["grasp_worst_axis"] = rng.integers(-1, 6, (n, w)).astype(np.int32)
    block["true_worst_pad"] = rng.integers(-1, 3, (n, w)).astype(np.int32)
    return block


@pytest.mark.parametrize("how", ["streamed", "write_record"])
def test_xarray_reads_named_dimensions_coordinates_and_units(tmp_path, how):
    """xarray (engine h5netcdf) opens the case study's file: no phony_dim, a time coordinate equal to
    the sample times, label coordinates for pads, fingers, joints, wrench components, units."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    from wamhand_warp.model import robot
    from wamhand_warp.io.recording import PAD_NAMES

    block = _case_study_block()
    names = np.asarray([f"body{i}" for i in range(5)])
    path = tmp_path / "ts.h5"
    if how == "streamed":
        with timeseries.TimeseriesWriter(path, chunk_samples=16, layout=LAYOUT) as w:
            w.append_block({k: v[:25] for k, v in block.items()})
            w.append_block({k: v[25:] for k, v in block.items()})
            w.add_static("body_names", names, dims=("body",))
    else:
        timeseries.write_record(path, {**block, "body_names": names}, layout=LAYOUT)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert not [d for d in ds.sizes if "phony" in d]
        assert dict(ds.sizes) == {"time": 40, "world": 2, "pad": 4, "finger": 3, "component": 6, "clik_component": 9,
                                  "error_component": 6, "pose_component": 7, "arm_joint": 7, "hand_joint": 8,
                                  "body": 5, "contact": 6, "axis": 3, "cell": 24, "grasp_axis": 6}  # fmt: skip
        np.testing.assert_array_equal(ds["time"].values, block["time"])
        assert ds["time"].attrs["units"] == "s"
        assert list(ds["pad"].values) == list(PAD_NAMES)
        assert list(ds["finger"].values) == list(robot.FINGER_NAMES)
        assert list(ds["hand_joint"].values) == list(robot.HAND_JOINT_NAMES)
        assert list(ds["component"].values) == ["fx", "fy", "fz", "tx", "ty", "tz"]
        assert list(ds["component_units"].values) == ["N", "N", "N", "N m", "N m", "N m"]
        assert list(ds["world"].values) == [0, 1]
        assert list(ds["body_names"].values) == list(names)
        assert ds["true_force"].dims == ("time", "world", "pad") and ds["true_force"].attrs["units"] == "N"
        assert ds["env_force"].dims == ("time", "world")
        assert ds["body_q"].dims == ("time", "world", "body", "pose_component")
        # label selection picks the same numbers as the index
        np.testing.assert_array_equal(ds["ft_wrench"].sel(component="tz", world=1).values, block["ft_wrench"][:, 1, 5])
        np.testing.assert_array_equal(ds["tactile_force"].sel(pad="thumb").values, block["tactile_force"][:, :, 2])
    back = timeseries.read(path)
    assert "pad" not in back and "component_units" not in back
    np.testing.assert_array_equal(back["body_q"], block["body_q"])
    assert back["body_names"].tolist() == list(names)


def test_a_run_without_the_scene_says_what_it_left_out(tmp_path):
    """A multi-world run (> 4 worlds) records no scene: the file names the datasets it does not hold,
    and a series the layout does not name is still (time, world, ...)."""
    block = {k: v for k, v in _case_study_block(w=6).items()
             if k not in ("body_q", "contact_point", "contact_force", "contact_count", "tactile_pressure")}  # fmt: skip
    block["user_series"] = np.zeros((40, 6), np.float32)
    with timeseries.TimeseriesWriter(tmp_path / "m.h5", layout=LAYOUT) as w:
        w.append_block(block)
    with h5py.File(tmp_path / "m.h5") as f:
        assert f.attrs["datasets_not_recorded"].split() == ["body_q", "contact_point", "contact_force", "contact_count",
                                                           "tactile_pressure"]  # fmt: skip
        assert list(f["user_series"].attrs["dims"]) == ["time", "world"]


def test_whole_chunk_blocks_written_as_raw_chunks_read_back_equal(tmp_path):
    """Blocks of whole chunks go as raw chunks compressed on a thread (shuffle + deflate by hand): the
    file reads back equal to the stacked blocks for float64 / float32 / int32 / bool series over
    several dimensions, a last partial block included, with the datasets' declared filters; and it
    holds the same arrays as the file of the per-dataset writes (chunks of another depth)."""
    rng = np.random.default_rng(3)
    blocks = []
    t = 0.0
    for n in (128, 128, 256, 40):  # 128 + 128 rows: two whole chunks of 128, then 256 rows, then 40 rows
        times = t + 0.002 * (np.arange(n) + 1)
        t = float(times[-1])
        blocks.append({"time": times, "object_pose": rng.normal(size=(n, 2, 7)),
                       "true_force": rng.normal(size=(n, 2, 4)).astype(np.float32),
                       "contact_count": rng.integers(0, 9, size=(n, 2)).astype(np.int32),
                       "tactile_pressure": rng.normal(size=(n, 2, 4, 24)).astype(np.float32),
                       "held": rng.random(size=(n, 2)) > 0.5})  # fmt: skip
    paths = {}
    for name, chunk in (("raw", 128), ("per_dataset", 100)):
        paths[name] = tmp_path / f"{name}.h5"
        with timeseries.TimeseriesWriter(paths[name], chunk_samples=chunk, layout=LAYOUT) as w:
            for b in blocks:
                w.append_block(b)
            if name == "raw":
                assert w._direct is True
    want = {k: np.concatenate([b[k] for b in blocks]) for k in blocks[0]}
    raw, ref = timeseries.read(paths["raw"]), timeseries.read(paths["per_dataset"])
    for key, arr in want.items():
        np.testing.assert_array_equal(raw[key], arr)
        np.testing.assert_array_equal(raw[key], ref[key])
        assert raw[key].dtype == ref[key].dtype
    with h5py.File(paths["raw"]) as f:
        ds = f["tactile_pressure"]
        assert ds.chunks == (128, 2, 4, 24) and ds.compression == "gzip" and ds.shuffle
        assert f.attrs["samples"] == 552
