"""Time series on disk as they are made: chunked, compressed HDF5 in the netCDF-4 conventions.

:class:`TimeseriesWriter` takes one recorded sample at a time (``append({"time": t, "object_pose": (W, 7),
...})``) or a block (``append_block``) and writes every ``chunk_samples`` samples to ``timeseries.h5``,
so the writer holds at most one chunk in memory whatever the run length, and a run that stops
(Ctrl-C, a crash) keeps what was flushed. Each dataset is ``(time, ...)``, resizable along time,
chunked ``chunk_samples`` samples deep, gzip-compressed, with a ``units`` attribute.

Every dimension is an HDF5 dimension scale (``h5py`` ``make_scale`` / ``attach_scale``) backed by a
coordinate dataset of the same name: ``time`` [s] (the sample times), ``world`` (ids), label
coordinates for the pads, fingers, joints, wrench / pose / error components, the xyz axis and the
grasp frame's six directions, and
integer indices for the rest (``contact``, ``cell``, ``body``; ``body_names`` labels the bodies). So
``xarray.open_dataset(path, engine="h5netcdf")`` reads it with named dimensions and coordinates and no
``phony_dim``; mixed-unit components carry a ``<dim>_units`` coordinate (e.g. ``component_units`` =
N, N, N, N m, N m, N m).

A *layout* (``{key: (dims, unit)}``, from the task's descriptor: :meth:`wamhand_warp.tasks.descriptor.Task.layout`)
names the dimensions and units; a key not in it gets ``("time", "world", "<key>_dim2", ...)`` (every
series is per world; ``per_world=False``: ``("time", "<key>_dim1", ...)``) and unit ``""``. :func:`write_record` writes a whole in-memory
record with the same layout; :func:`read` loads a file back as a dict of arrays (the data and
``time``, without the label coordinates).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wamhand_warp.model.names import GRASP_AXIS_NAMES

#: dimension -> (labels, per-label units or None, description) of the label coordinates. A dimension
#: not here (or whose size differs from its labels) gets an integer index 0..n-1.
LABELS: dict[str, tuple[tuple[str, ...], tuple[str, ...] | None, str]] = {
    "pad": (("finger1", "finger2", "thumb", "palm"), None, "tactile pad (the finger's outer link; palm)"),
    "finger": (("finger1", "finger2", "thumb"), None, "finger"),
    "component": (("fx", "fy", "fz", "tx", "ty", "tz"), ("N", "N", "N", "N m", "N m", "N m"),
                  "wrench component (force, torque)"),
    "pose_component": (("x", "y", "z", "qx", "qy", "qz", "qw"), ("m", "m", "m", "1", "1", "1", "1"),
                       "position and unit quaternion x, y, z, w"),
    "error_component": (("ex", "ey", "ez", "eox", "eoy", "eoz"), ("m", "m", "m", "rad", "rad", "rad"),
                        "desired minus actual position; orientation error (rotation vector)"),
    "clik_component": (("x", "y", "z", "ox", "oy", "oz", "finger1", "finger2", "thumb"),
                       ("m", "m", "m", "rad", "rad", "rad", "m", "m", "m"),
                       "CLIK task error: wrist position, wrist orientation, fingertip"),
    "arm_joint": (tuple(f"wam_j{i}" for i in range(1, 8)), None, "WAM joint"),
    "hand_joint": (("f1_spread", "f1_inner", "f1_outer", "f2_spread", "f2_inner", "f2_outer", "f3_inner", "f3_outer"),
                   None, "BarrettHand joint"),
    "axis": (("x", "y", "z"), None, "world axis"),
    "grasp_axis": (GRASP_AXIS_NAMES, ("N m", "N m", "N m", "N", "N", "N"),
                   "grasp-frame direction: torque about, then force along, the grasp, separation and normal axes"),
}  # fmt: skip
#: Samples per HDF5 chunk (and per flush).
CHUNK_SAMPLES = 256
_COORD_ATTR = "wamhand_coordinate"  # marks the label/index coordinates that read() leaves out


def _layout(key: str, ndim: int, layout: Mapping[str, tuple[tuple[str, ...], str]],
            per_world: bool = True) -> tuple[tuple[str, ...], str]:  # fmt: skip
    dims, unit = layout.get(key, (("time",), "s") if key == "time" else ((), ""))
    if len(dims) != ndim:
        # a task records every series per world: (time, world, ...) for a key its layout does not name
        head = ("time", "world") if (per_world and ndim >= 2) else ("time",)
        dims = head + tuple(f"{key}_dim{i}" for i in range(len(head), ndim))
        unit = str(unit or "")
    return tuple(dims), unit


def _str_array(values) -> np.ndarray:
    import h5py

    return np.asarray([str(v) for v in values], dtype=h5py.string_dtype("utf-8"))


def _dimension(f, name: str, size: int, owner: str) -> str:
    """The name of a dimension scale of ``size`` for ``name``, created if missing (a label coordinate
    or an integer index); ``<owner>_<name>`` when ``name`` exists with another size."""
    if name in f:
        if f[name].shape == (size,):
            return name
        name = f"{owner}_{name}"
        if name in f:
            return name
    labels, units, about = LABELS.get(name, (None, None, ""))
    if labels is not None and len(labels) == size:
        ds = f.create_dataset(name, data=_str_array(labels))
        if units is not None:
            u = f.create_dataset(f"{name}_units", data=_str_array(units))
            u.attrs["long_name"] = f"unit of each {name}"
            u.attrs[_COORD_ATTR] = 1
        ds.attrs["long_name"] = about
    else:
        ds = f.create_dataset(name, data=np.arange(size, dtype=np.int64))
        ds.attrs["long_name"] = f"{name} index"
    ds.attrs[_COORD_ATTR] = 1
    ds.make_scale(name)
    if f"{name}_units" in f:
        f[f"{name}_units"].dims[0].attach_scale(ds)
    return name


def _attach(f, ds, key: str, dims: tuple[str, ...]) -> list[str]:
    """Attach ``ds`` to its dimension scales (``time`` first: the ``time`` dataset itself); the names
    actually used (see :func:`_dimension`)."""
    used = []
    for i, name in enumerate(dims):
        if i == 0 and name == "time":
            if key == "time":
                ds.make_scale("time")
                ds.attrs["long_name"] = "simulated time"
                used.append("time")
                continue
            if "time" not in f:
                raise ValueError(f"timeseries: {key}: the 'time' dataset must come first")
            scale = f["time"]
        else:
            name = _dimension(f, name, ds.shape[i], key)
            scale = f[name]
        ds.dims[i].attach_scale(scale)
        used.append(name)
    for i, name in enumerate(used):
        ds.dims[i].label = name
    extra = [f"{d}_units" for d in used if f"{d}_units" in f]
    if extra:
        ds.attrs["coordinates"] = " ".join(extra)
    return used


def _new_dataset(f, key: str, tail: tuple[int, ...], dtype, layout, chunk_samples: int, data=None):
    dims, unit = _layout(key, len(tail) + 1, layout)
    n = 0 if data is None else data.shape[0]
    ds = f.create_dataset(key, shape=(n, *tail), maxshape=(None, *tail), dtype=dtype, data=data,
                          chunks=(max(1, chunk_samples), *tail), compression="gzip", compression_opts=1,
                          shuffle=True)  # fmt: skip
    ds.attrs["units"] = unit
    ds.attrs["dims"] = list(_attach(f, ds, key, dims))
    return ds


def _time_first(keys) -> list[str]:
    keys = list(keys)
    if "time" not in keys:
        raise ValueError("timeseries: a sample needs a 'time' key (the time coordinate)")
    return ["time"] + [k for k in keys if k != "time"]


def _static(f, key: str, value, dims: tuple[str, ...], unit: str) -> None:
    value = np.asarray(value)
    data = _str_array(value.ravel()).reshape(value.shape) if value.dtype.kind in "US" else value
    ds = f.create_dataset(key, data=data)
    ds.attrs["units"] = unit
    used = [_dimension(f, d, ds.shape[i], key) for i, d in enumerate(dims[: ds.ndim])]
    for i, name in enumerate(used):
        ds.dims[i].attach_scale(f[name])
    ds.attrs["dims"] = used
    if key == "body_names":  # the bodies' names label every dataset over `body` (a CF auxiliary coordinate)
        for name in f:
            other = f[name]
            if name != key and hasattr(other, "dims") and "body" in [str(d) for d in other.attrs.get("dims", [])]:
                coords = str(other.attrs.get("coordinates", "")).split()
                other.attrs["coordinates"] = " ".join([*coords, key])


class TimeseriesWriter:
    """Append recorded samples to an HDF5 file, one chunk in memory at a time.

    Args:
        path: the ``.h5`` file (created; an existing file is replaced).
        layout: dimension names and units per key, the task's (default none: generic per-world dims).
        chunk_samples: samples per chunk and per flush, >= 1.
        attrs: file attributes (e.g. the config hash, the record rate).
    """

    def __init__(self, path: str | os.PathLike, *, layout=None, chunk_samples: int = CHUNK_SAMPLES,
                 attrs: Mapping[str, Any] | None = None):  # fmt: skip
        import h5py

        if isinstance(chunk_samples, bool) or not isinstance(chunk_samples, int) or chunk_samples < 1:
            raise ValueError(f"chunk_samples: expected an integer >= 1, got {chunk_samples!r}")
        self.path = Path(path)
        self.layout = {} if layout is None else layout
        self.chunk_samples = chunk_samples
        from wamhand_warp.phases import before_write

        before_write(self.path)
        self._file = h5py.File(self.path, "w")
        for k, v in (attrs or {}).items():
            self._file.attrs[k] = v
        self._buf: dict[str, list[np.ndarray]] = {}
        self._shapes: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
        self.samples = 0
        self._pending = 0  # samples of append() not yet written
        self._inflight = None  # the block whose chunks are being compressed (a Future)
        self._direct: bool | None = None  # the datasets take raw compressed chunks

    def append(self, sample: Mapping[str, Any]) -> None:
        """One recorded sample: every key a scalar or an array of fixed shape (same keys each time),
        ``time`` among them."""
        if self._file is None:
            raise ValueError("timeseries: append after close")
        if self._shapes and set(sample) != set(self._shapes):
            raise ValueError(f"timeseries: sample keys changed: expected {sorted(self._shapes)}, got {sorted(sample)}")
        for key in _time_first(sample):
            arr = np.asarray(sample[key])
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
        the run loop's block recorder calls this as each block is made.

        Blocks of whole chunks (``n`` and the rows before it multiples of ``chunk_samples``) are
        compressed on a thread (HDF5's shuffle + deflate, as the datasets declare; zlib releases the
        GIL, so the simulation goes on meanwhile), written as raw chunks and flushed on that thread as
        soon as they are ready: a file read while the run goes on (or left by a killed run) has every
        block whose compression has finished."""
        if self._file is None:
            raise ValueError("timeseries: append after close")
        arrays = {k: np.asarray(v) for k, v in block.items()}
        sizes = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
        if len(sizes) != 1 or -1 in sizes:
            raise ValueError(f"timeseries: a block needs arrays of one length along time, got {sorted(sizes)}")
        self._flush_samples()
        n = sizes.pop()
        if self._shapes and set(arrays) != set(self._shapes):
            raise ValueError(f"timeseries: block keys changed: expected {sorted(self._shapes)}, got {sorted(arrays)}")
        created = False
        for key in _time_first(arrays):
            arr = arrays[key]
            if key not in self._shapes:
                self._create(key, arr[0] if n else np.zeros(arr.shape[1:], arr.dtype))
                created = True
            elif arr.shape[1:] != self._shapes[key][0]:
                raise ValueError(f"timeseries: {key}: expected shape {self._shapes[key][0]}, got {arr.shape[1:]}")
        if created:  # the datasets' headers on disk before any chunk: a killed run's file still opens
            self._file.flush()
        n0, c = self.samples, self.chunk_samples
        if n and n % c == 0 and n0 % c == 0 and self._direct_ok():
            rows = {k: np.ascontiguousarray(arrays[k], dtype=self._shapes[k][1]) for k in _time_first(arrays)}
            self._write_pending()  # the previous block's chunks (compressed while the loop went on)
            self._inflight = _compressor().submit(self._compress_and_write, rows, n0, c)
            self.samples += n
            return
        self._write_pending()
        for key in _time_first(arrays):
            ds = self._file[key]
            ds.resize(n0 + n, axis=0)
            ds[n0:] = arrays[key].astype(self._shapes[key][1], copy=False)
        self.samples += n
        self._file.flush()

    def _direct_ok(self) -> bool:
        """Every dataset chunked (chunk_samples, *its sample shape), shuffle + gzip 1: raw chunks fit."""
        if self._direct is None:
            self._direct = all(
                ds.chunks == (self.chunk_samples, *ds.shape[1:]) and ds.compression == "gzip" and ds.compression_opts == 1
                and ds.shuffle and not ds.fletcher32 and ds.scaleoffset is None and ds.dtype.isnative
                for ds in (self._file[k] for k in self._shapes)
            )  # fmt: skip
        return self._direct

    def _write_pending(self) -> None:
        """Wait for the block in flight (if any): compressed, written and flushed on the thread; its
        error (a full disk) is raised here."""
        job, self._inflight = self._inflight, None
        if job is None:
            return
        job.result()

    def _compress_and_write(self, rows: dict[str, np.ndarray], n0: int, chunk: int) -> None:
        """On the compressor thread: the block's chunks compressed, written as raw chunks and the file
        flushed as soon as they are ready, so that a run killed during the next block keeps this one.
        The main thread touches the file only after :meth:`_write_pending` (h5py serialises its calls)."""
        n_end, chunks = _compress_chunks(rows, n0, chunk)
        for key, pieces in chunks.items():
            ds = self._file[key]
            ds.resize(n_end, axis=0)
            for row, data in pieces:
                ds.id.write_direct_chunk((row,) + (0,) * (ds.ndim - 1), data)
        self._file.flush()

    def _create(self, key: str, arr: np.ndarray) -> None:
        dtype = arr.dtype if arr.dtype != np.float16 else np.float32
        _new_dataset(self._file, key, arr.shape, dtype, self.layout, self.chunk_samples)
        self._shapes[key] = (arr.shape, dtype)

    def flush(self) -> None:
        """Write the buffered samples and the block in flight, and flush the file."""
        if self._file is None:
            return
        self._write_pending()
        self._flush_samples()

    def _flush_samples(self) -> None:
        if self._file is None or not self._pending:
            return
        self._write_pending()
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
        """A dataset without a time axis (e.g. ``body_names`` over ``body``)."""
        self._write_pending()
        _static(self._file, key, value, tuple(dims), unit)

    def close(self) -> None:
        if self._file is not None:
            try:
                self.flush()
            except BaseException:
                self._file.close()
                self._file = None
                raise
            self._file.attrs["samples"] = self.samples
            if self.layout:  # say which of the layout's series this run did not keep
                self._file.attrs["datasets_not_recorded"] = " ".join(k for k in self.layout if k not in self._file)
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


_COMPRESSOR = None


def _compressor():
    """One thread for the chunks' compression (zlib and NumPy's copies release the GIL)."""
    global _COMPRESSOR
    if _COMPRESSOR is None:
        from concurrent.futures import ThreadPoolExecutor

        _COMPRESSOR = ThreadPoolExecutor(max_workers=1, thread_name_prefix="wamhand-timeseries")
    return _COMPRESSOR


def _compress_chunks(rows: dict[str, np.ndarray], n0: int, chunk: int):
    """HDF5's shuffle then deflate (level 1) of each whole chunk of ``rows`` (samples ``n0`` on):
    ``(n0 + n, {key: [(first row, bytes), ...]})``."""
    import zlib

    out = {}
    n = 0
    for key, arr in rows.items():
        n = arr.shape[0]
        size = arr.dtype.itemsize
        pieces = []
        for r in range(0, n, chunk):
            raw = arr[r : r + chunk].reshape(-1).view(np.uint8).reshape(-1, size)
            pieces.append((n0 + r, zlib.compress(np.ascontiguousarray(raw.T).tobytes(), 1)))
        out[key] = pieces
    return n0 + n, out


def write_record(path: str | os.PathLike, record: Mapping[str, Any], *, attrs: Mapping[str, Any] | None = None,
                 layout=None) -> Path:  # fmt: skip
    """Write a whole in-memory record (``{key: (T, ...) array}``; non-time keys such as ``body_names``
    as static datasets) in the layout of :class:`TimeseriesWriter` (same datasets, chunks, attributes)."""
    import h5py

    layout = {} if layout is None else layout
    n = np.asarray(record["time"]).shape[0]
    path = Path(path)
    static = {}
    with h5py.File(path, "w") as f:
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
        for key in _time_first(record):
            arr = np.asarray(record[key])
            if key == "body_names" or arr.ndim == 0 or arr.shape[0] != n:
                static[key] = arr
                continue
            _new_dataset(f, key, arr.shape[1:], arr.dtype, layout, min(CHUNK_SAMPLES, n), data=arr)
        for key, arr in static.items():
            _static(f, key, arr, ("body",) if key == "body_names" else tuple(f"{key}_dim{i}" for i in range(arr.ndim)), "")
        f.attrs["samples"] = n
    return path


def read(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The datasets of a time-series file as arrays (strings decoded), without the label and index
    coordinates (``time`` and ``body_names`` are kept)."""
    import h5py

    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        for key in f:
            if _COORD_ATTR in f[key].attrs:
                continue
            arr = f[key][()]
            if isinstance(arr, np.ndarray) and arr.dtype.kind in "SO":
                arr = np.asarray([v.decode() if isinstance(v, bytes) else str(v) for v in arr.ravel()]).reshape(arr.shape)
            out[key] = arr
    return out


def open_dataset(path: str | os.PathLike):
    """The file as an :class:`xarray.Dataset` (engine h5netcdf; needs ``xarray`` and ``h5netcdf``)."""
    import xarray as xr

    return xr.open_dataset(path, engine="h5netcdf", decode_timedelta=False)


__all__ = ["LABELS", "TimeseriesWriter", "open_dataset", "read", "write_record"]
