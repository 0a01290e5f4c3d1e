"""Time series streamed to HDF5: chunked, labelled, units, memory bounded by one chunk."""

import h5py
import numpy as np
import pytest

from wamhand_warp.io import timeseries


def _sample(k, w=3):
    return {"time": 0.002 * (k + 1), "object_pose": np.full((w, 7), k, dtype=np.float64),
            "true_force": np.arange(4 * w, dtype=np.float32).reshape(w, 4) + k, "contact_count": np.full(w, k, np.int32)}  # fmt: skip


def test_streamed_file_equals_the_stacked_record(tmp_path):
    """Append 1000 samples in chunks of 64: the file holds them all, equal to the stacked arrays,
    with dimension names, units and the chunk depth."""
    path = tmp_path / "ts.h5"
    samples = [_sample(k) for k in range(1000)]
    with timeseries.TimeseriesWriter(path, chunk_samples=64, attrs={"cfg_hash": "abc"}) as w:
        for s in samples:
            w.append(s)
        assert w.samples == 960 and w._pending == 40  # flushed chunk by chunk, one chunk buffered
    back = timeseries.read(path)
    for key in samples[0]:
        np.testing.assert_array_equal(back[key], np.stack([np.asarray(s[key]) for s in samples]))
    with h5py.File(path) as f:
        ds = f["object_pose"]
        assert ds.chunks == (64, 3, 7) and ds.compression == "gzip"
        assert [d.label for d in ds.dims] == ["time", "world", "pose"]
        assert ds.attrs["units"] == "m | quaternion xyzw" and f["time"].attrs["units"] == "s"
        assert f.attrs["samples"] == 1000 and f.attrs["cfg_hash"] == "abc"
        assert f["true_force"].dtype == np.float32


def test_a_run_that_stops_keeps_the_flushed_chunks(tmp_path):
    """Leave the writer unclosed (a crash): the flushed chunks are readable."""
    path = tmp_path / "ts.h5"
    w = timeseries.TimeseriesWriter(path, chunk_samples=10)
    for k in range(25):
        w.append(_sample(k))
    w._file.close()  # the process dies without close(): the last 5 samples are lost, 20 are on disk
    assert timeseries.read(path)["time"].shape == (20,)


def test_write_record_uses_the_same_layout(tmp_path):
    """Write a whole record at once: same datasets, labels and units as the streamed file."""
    rec = {k: np.stack([np.asarray(_sample(i)[k]) for i in range(50)]) for k in _sample(0)}
    rec["body_names"] = np.asarray(["palm", "object"])
    timeseries.write_record(tmp_path / "a.h5", rec)
    back = timeseries.read(tmp_path / "a.h5")
    assert back["body_names"].tolist() == ["palm", "object"]
    np.testing.assert_array_equal(back["true_force"], rec["true_force"])
    with h5py.File(tmp_path / "a.h5") as f:
        assert [d.label for d in f["true_force"].dims] == ["time", "world", "pad"]


def test_bad_samples_are_refused(tmp_path):
    """Refuse a changed shape or key set, naming the key."""
    with timeseries.TimeseriesWriter(tmp_path / "ts.h5") as w:
        w.append(_sample(0))
        with pytest.raises(ValueError, match="object_pose: expected shape"):
            w.append(_sample(1, w=4))
        with pytest.raises(ValueError, match="sample keys changed"):
            w.append({"time": 1.0})


def test_blocks_and_samples_give_the_same_file(tmp_path):
    """Write blocks of 100 samples (the run loop's block recorder): same arrays, labels and units."""
    samples = [_sample(k) for k in range(250)]
    with timeseries.TimeseriesWriter(tmp_path / "b.h5", chunk_samples=64) as w:
        for i in range(0, 250, 100):
            w.append_block({k: np.stack([np.asarray(s[k]) for s in samples[i : i + 100]]) for k in samples[0]})
        assert w.samples == 250
    back = timeseries.read(tmp_path / "b.h5")
    np.testing.assert_array_equal(back["object_pose"], np.stack([s["object_pose"] for s in samples]))
    with h5py.File(tmp_path / "b.h5") as f:
        assert [d.label for d in f["true_force"].dims] == ["time", "world", "pad"] and f["true_force"].attrs["units"] == "N"
    with pytest.raises(ValueError, match="one length along time"):
        with timeseries.TimeseriesWriter(tmp_path / "c.h5") as w:
            w.append_block({"time": np.zeros(3), "true_force": np.zeros((2, 1, 4))})
