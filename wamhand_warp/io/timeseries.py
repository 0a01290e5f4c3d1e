"""Time series on disk as they are made: chunked, compressed HDF5 with dimension names and units.

:class:`TimeseriesWriter` takes one recorded sample at a time (``append({"time": t, "object_pose": (W, 7),
...})``) and writes every ``chunk_samples`` samples to ``timeseries.h5``, so the writer holds at most
one chunk in memory whatever the run length, and a run that stops (Ctrl-C, a crash) keeps what was
flushed. Each dataset is ``(time, ...)``, resizable along time, chunked ``chunk_samples`` samples
deep, gzip-compressed, with attributes ``units`` and ``dims`` and labelled HDF5 dimensions (xarray /
h5py read them: ``ds.dims[1].label == "world"``).

:data:`CASE_STUDY_LAYOUT` names the dimensions and units of the case study's record; keys not in it
get ``("time", "dim1", ...)`` and unit ``""``. :func:`write_record` writes a whole in-memory record
with the same layout; :func:`read` loads a file back as a dict of arrays.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: key -> (dimension names, unit) of the case study's time series.
CASE_STUDY_LAYOUT: dict[str, tuple[tuple[str, ...], str]] = {
    "time": (("time",), "s"),
    "true_force": (("time", "world", "pad"), "N"),
    "tactile_force": (("time", "world", "pad"), "N"),
    "desired_force": (("time", "world", "finger"), "N"),
    "interaction_wrench": (("time", "world", "wrench"), "N | N m"),
    "ft_wrench": (("time", "world", "wrench"), "N | N m"),
    "clik_error": (("time", "world", "clik_component"), "m | rad"),
    "object_pose_error": (("time", "world", "pose_error"), "m | rad"),
    "object_pose": (("time", "world", "pose"), "m | quaternion xyzw"),
    "palm_pose": (("time", "world", "pose"), "m | quaternion xyzw"),
    "push_wrench": (("time", "world", "wrench"), "N | N m"),
    "hand_target_offset": (("time", "world", "xyz"), "m"),
    "env_force": (("time", "world", "axis"), "N"),
    "arm_q": (("time", "world", "arm_joint"), "rad"),
    "hand_q": (("time", "world", "hand_joint"), "rad"),
    "body_q": (("time", "world", "body", "pose"), "m | quaternion xyzw"),
    "contact_point": (("time", "world", "contact", "xyz"), "m"),
    "contact_force": (("time", "world", "contact", "xyz"), "N"),
    "contact_count": (("time", "world"), "-"),
    "tactile_pressure": (("time", "world", "pad", "cell"), "N/cm^2"),
}
#: Samples per HDF5 chunk (and per flush).
CHUNK_SAMPLES = 256


def _layout(key: str, ndim: int, layout: Mapping[str, tuple[tuple[str, ...], str]]) -> tuple[tuple[str, ...], str]:
    dims, unit = layout.get(key, ((), ""))
    if len(dims) != ndim:
        dims = ("time",) + tuple(f"dim{i}" for i in range(1, ndim))
    return tuple(dims), unit


class TimeseriesWriter:
    """Append recorded samples to an HDF5 file, one chunk in memory at a time.

    Args:
        path: the ``.h5`` file (created; an existing file is replaced).
        layout: dimension names and units per key (default :data:`CASE_STUDY_LAYOUT`).
        chunk_samples: samples per chunk and per flush, >= 1.
        attrs: file attributes (e.g. the config hash, the record rate).
    """

    def __init__(self, path: str | os.PathLike, *, layout=None, chunk_samples: int = CHUNK_SAMPLES,
                 attrs: Mapping[str, Any] | None = None):  # fmt: skip
        import h5py

        if isinstance(chunk_samples, bool) or not isinstance(chunk_samples, int) or chunk_samples < 1:
            raise ValueError(f"chunk_samples: expected an integer >= 1, got {chunk_samples!r}")
        self.path = Path(path)
        self.layout = CASE_STUDY_LAYOUT if layout is None else layout
        self.chunk_samples = chunk_samples
        self._file = h5py.File(self.path, "w")
        for k, v in (attrs or {}).items():
            self._file.attrs[k] = v
        self._buf: dict[str, list[np.ndarray]] = {}
        self._shapes: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
        self.samples = 0
        self._pending = 0

    def append(self, sample: Mapping[str, Any]) -> None:
        """One recorded sample: every key a scalar or an array of fixed shape (same keys each time)."""
        if self._file is None:
            raise ValueError("timeseries: append after close")
        if self._shapes and set(sample) != set(self._shapes):
            raise ValueError(f"timeseries: sample keys changed: expected {sorted(self._shapes)}, got {sorted(sample)}")
        for key, value in sample.items():
            arr = np.asarray(value)
            if key not in self._shapes:
                self._create(key, arr)
            elif arr.shape != self._shapes[key][0]:
                raise ValueError(f"timeseries: {key}: expected shape {self._shapes[key][0]}, got {arr.shape}")
            self._buf.setdefault(key, []).append(arr.astype(self._shapes[key][1], copy=True))
        self._pending += 1
        if self._pending >= self.chunk_samples:
            self.flush()

    def append_block(self, block: Mapping[str, Any]) -> None:
        """A block of samples (``{key: (n, ...) array}``, the same ``n`` for every key), written at once:
        the run loop's block recorder calls this as each block is made."""
        if self._file is None:
            raise ValueError("timeseries: append after close")
        arrays = {k: np.asarray(v) for k, v in block.items()}
        sizes = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
        if len(sizes) != 1 or -1 in sizes:
            raise ValueError(f"timeseries: a block needs arrays of one length along time, got {sorted(sizes)}")
        self.flush()
        n = sizes.pop()
        if self._shapes and set(arrays) != set(self._shapes):
            raise ValueError(f"timeseries: block keys changed: expected {sorted(self._shapes)}, got {sorted(arrays)}")
        n0 = self.samples
        for key, arr in arrays.items():
            if key not in self._shapes:
                self._create(key, arr[0] if n else np.zeros(arr.shape[1:], arr.dtype))
            elif arr.shape[1:] != self._shapes[key][0]:
                raise ValueError(f"timeseries: {key}: expected shape {self._shapes[key][0]}, got {arr.shape[1:]}")
            ds = self._file[key]
            ds.resize(n0 + n, axis=0)
            ds[n0:] = arr.astype(self._shapes[key][1], copy=False)
        self.samples += n
        self._file.flush()

    def _create(self, key: str, arr: np.ndarray) -> None:
        dims, unit = _layout(key, arr.ndim + 1, self.layout)
        dtype = arr.dtype if arr.dtype != np.float16 else np.float32
        ds = self._file.create_dataset(key, shape=(0, *arr.shape), maxshape=(None, *arr.shape), dtype=dtype,
                                       chunks=(self.chunk_samples, *arr.shape), compression="gzip",
                                       compression_opts=1, shuffle=True)  # fmt: skip
        ds.attrs["units"] = unit
        ds.attrs["dims"] = list(dims)
        for i, name in enumerate(dims):
            ds.dims[i].label = name
        self._shapes[key] = (arr.shape, dtype)

    def flush(self) -> None:
        """Write the buffered samples and flush the file."""
        if self._file is None or not self._pending:
            return
        n0 = self.samples
        for key, rows in self._buf.items():
            ds = self._file[key]
            ds.resize(n0 + len(rows), axis=0)
            ds[n0:] = np.stack(rows)
        self.samples += self._pending
        self._pending = 0
        self._buf = {}
        self._file.flush()

    def add_static(self, key: str, value, *, dims: tuple[str, ...] = (), unit: str = "") -> None:
        """A dataset without a time axis (e.g. body names)."""
        value = np.asarray(value)
        if value.dtype.kind == "U":
            value = value.astype("S")
        ds = self._file.create_dataset(key, data=value)
        ds.attrs["units"] = unit
        ds.attrs["dims"] = list(dims)

    def close(self) -> None:
        if self._file is not None:
            self.flush()
            self._file.attrs["samples"] = self.samples
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_record(path: str | os.PathLike, record: Mapping[str, Any], *, attrs: Mapping[str, Any] | None = None,
                 layout=None) -> Path:  # fmt: skip
    """Write a whole in-memory record (``{key: (T, ...) array}``; non-time keys such as ``body_names``
    as static datasets) in the layout of :class:`TimeseriesWriter` (same datasets, chunks, attributes)."""
    import h5py

    layout = CASE_STUDY_LAYOUT if layout is None else layout
    n = np.asarray(record["time"]).shape[0]
    path = Path(path)
    with h5py.File(path, "w") as f:
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
        for key, value in record.items():
            arr = np.asarray(value)
            if key == "body_names" or arr.ndim == 0 or arr.shape[0] != n:
                ds = f.create_dataset(key, data=arr.astype("S") if arr.dtype.kind == "U" else arr)
                ds.attrs["units"] = ""
                ds.attrs["dims"] = ["body"] if key == "body_names" else []
                continue
            dims, unit = _layout(key, arr.ndim, layout)
            ds = f.create_dataset(key, data=arr, maxshape=(None, *arr.shape[1:]),
                                  chunks=(max(1, min(CHUNK_SAMPLES, n)), *arr.shape[1:]), compression="gzip",
                                  compression_opts=1, shuffle=True)  # fmt: skip
            ds.attrs["units"] = unit
            ds.attrs["dims"] = list(dims)
            for i, name in enumerate(dims):
                ds.dims[i].label = name
        f.attrs["samples"] = n
    return path


def read(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The datasets of a time-series file as arrays (byte strings decoded)."""
    import h5py

    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        for key in f:
            arr = f[key][()]
            if isinstance(arr, np.ndarray) and arr.dtype.kind == "S":
                arr = arr.astype("U")
            out[key] = arr
    return out


__all__ = ["CASE_STUDY_LAYOUT", "TimeseriesWriter", "read", "write_record"]
