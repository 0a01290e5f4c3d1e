"""Sweep files: result rows, the explicit Parquet schema (CSV without pyarrow), chunk files, sweep.json."""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wamhand_warp.sweep.spec import registry_param

try:  # pragma: no cover - exercised by whichever is installed
    import pyarrow as pa
    import pyarrow.parquet as pq

    HAVE_ARROW = True
except ImportError:  # pragma: no cover
    HAVE_ARROW = False

MODES = ("grid", "random")
KINDS = ("list", "grid", "uniform", "loguniform")



def _flatten(prefix: str, value, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim > 0):
        for i, v in enumerate(value):
            _flatten(f"{prefix}.{i}", v, out)
    elif isinstance(value, np.generic):
        out[prefix] = value.item()
    else:
        out[prefix] = value


def flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a": {"finger1": 1}}`` -> ``{"a.finger1": 1}``; lists/arrays get ``.0``, ``.1`` suffixes."""
    out: dict[str, Any] = {}
    _flatten("", metrics, out)
    return out


def param_cell(v):
    """A parameter's value in its column: a number as float64, a boolean or a string as itself, a tuple
    as its JSON text (``"[0.1, 0.1, 0.1]"``): one column per key."""
    if isinstance(v, (bool, str)):
        return v
    if isinstance(v, (tuple, list)):
        import json

        return json.dumps([float(x) for x in v])
    return float(v)


def result_row(variant: Mapping[str, Any], metrics: Mapping[str, Any] | None) -> dict[str, Any]:
    row: dict[str, Any] = {"id": int(variant["id"]), "point": int(variant.get("point", variant["id"])),
                           "replicate": int(variant.get("replicate", 0)), "seed": int(variant["seed"])}  # fmt: skip
    for k, v in variant["params"].items():
        row[f"param.{k}"] = param_cell(v)
    flat = flatten_metrics(metrics or {})
    clash = [k for k in flat if k in row]
    if clash:
        raise ValueError(f"metric name(s) {clash} clash with the id/point/replicate/seed/param.* columns")
    # a metric whose window the run did not reach is null (never NaN): the table is plain data
    row.update({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in flat.items()})
    diverged = flat.get("diverged", metrics is None)
    row["diverged"] = bool(diverged) if diverged is not None else True
    return row


#: Columns of every sweep table, with their Arrow types (metrics are added from the rows).
ID_COLUMNS = {"id": "int64", "point": "int64", "replicate": "int64", "seed": "int64"}
#: The outcome flags of a row: bool columns, null where no outcome was judged.
FLAG_COLUMNS = ("success", "held", "dropped", "twisted", "diverged")
#: Units of metric columns by name ending (the summary's naming convention).
_UNIT_SUFFIXES = (("_n", "N"), ("_m", "m"), ("_deg", "deg"), ("_s", "s"), ("_fraction", "-"), ("_count", "-"))


def column_unit(name: str) -> str:
    """Unit of a sweep column: a parameter's registry unit, else from the metric's name ending."""
    if name.startswith("param."):
        try:
            return registry_param(name[6:]).unit
        except ValueError:
            return ""
    base = name.split(".")[0]
    for suffix, unit in _UNIT_SUFFIXES:
        if base.endswith(suffix):
            return unit
    return "-"


def _arrow_type(name: str, values: list):
    if name in ID_COLUMNS or name.startswith("seed."):  # seed.<source>: the nuisance seeds a row ran with
        return pa.int64()
    if name.startswith("param."):  # numbers float64; a boolean / choice / tuple key its own type
        kinds = {type(v) for v in values if v is not None}
        return pa.bool_() if kinds and kinds <= {bool} else (pa.string() if kinds and kinds <= {str} else pa.float64())
    if name in FLAG_COLUMNS:  # bool also in a chunk where no outcome was judged (all null)
        return pa.bool_()
    kinds = {type(v) for v in values if v is not None}
    if kinds and kinds <= {bool}:
        return pa.bool_()
    if kinds and kinds <= {str}:
        return pa.string()
    return pa.float64()  # numbers, and a column that is null in every row of a chunk (stays float)


def table_schema(rows: list[dict[str, Any]], metadata: Mapping[str, str] | None = None):
    """The explicit Arrow schema of sweep rows: ids int64, parameters float64, flags bool, text string,
    every other metric float64 (also when all null); each field's unit in its metadata."""
    cols, rows = normalize_columns(rows)
    fields = [pa.field(c, _arrow_type(c, [r[c] for r in rows]), nullable=c not in ID_COLUMNS,
                       metadata={"unit": column_unit(c)}) for c in cols]  # fmt: skip
    return pa.schema(fields, metadata=dict(metadata or {}))


def chunk_name(index: int) -> str:
    return f"chunk_{index:05d}.{'parquet' if HAVE_ARROW else 'csv'}"


def _tmp_path(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def _umask_mode() -> int:
    """The mode a plain ``open`` gives a new file (``mkstemp`` makes its file 0600 whatever the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def normalize_columns(rows: list[dict[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
    cols: list[str] = []
    seen = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols, [{c: r.get(c) for c in cols} for r in rows]


def write_rows(rows: list[dict[str, Any]], path: str | os.PathLike, metadata: Mapping[str, str] | None = None) -> Path:
    """Write rows atomically (temp file + ``os.replace``): parquet with the explicit
    :func:`table_schema` (``metadata`` in its key-value metadata), or CSV when the suffix is .csv."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols, rows = normalize_columns(rows)
    tmp = None
    try:
        from wamhand_warp.phases import before_write

        before_write(path)
        tmp = _tmp_path(path)
        if path.suffix == ".parquet":
            schema = table_schema(rows, metadata)
            table = pa.Table.from_pylist(rows, schema=schema) if rows else pa.table({})
            # encoded in memory, then one plain write whose file is closed on any failure: pyarrow's own
            # writer keeps its file open after a full disk, an unlinked temp file open keeps its blocks, and
            # the manifest that says "failed" would then not fit either
            sink = pa.BufferOutputStream()
            pq.write_table(table, sink)
            with open(tmp, "wb") as fh:
                fh.write(sink.getvalue().to_pybytes())
        else:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=cols)
                w.writeheader()
                w.writerows(rows)
        os.chmod(tmp, _umask_mode())  # the umask's mode, as the run's files: another user can read the table
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        if exc.filename is None and exc.errno is not None:  # pyarrow's and a plain write's: name the file
            raise OSError(exc.errno, os.strerror(exc.errno), str(path)) from exc
        raise
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    return path


def remove_partial_writes(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporary files that :func:`write_rows` left in ``folder`` when its process was cut
    (a signal between the temp file's creation and its rename, a kill): never finished work. Returns
    what was deleted."""
    gone = []
    for tmp in Path(folder).glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
        gone.append(tmp)
    return gone


def _csv_value(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_rows(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a chunk / results file (parquet or CSV)."""
    path = Path(path)
    if path.suffix == ".parquet":
        return pq.read_table(path).to_pylist()
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: _csv_value(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def file_spec_hash(path: str | os.PathLike) -> str | None:
    """The spec hash a parquet chunk / results file was written with (None for CSV or when absent)."""
    path = Path(path)
    if path.suffix != ".parquet":
        return None
    md = pq.read_schema(path).metadata or {}
    value = md.get(b"wamhand.spec_hash")
    return value.decode() if value is not None else None


def results_path(out_dir: str | os.PathLike) -> Path:
    return Path(out_dir) / f"results.{'parquet' if HAVE_ARROW else 'csv'}"


def load_results(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a sweep folder's results file (or of the given results file)."""
    path = Path(path)
    return read_rows(results_path(path) if path.is_dir() else path)


# -------------------------------------------------------------------------------------------- runner

RunChunk = Callable[[list[dict[str, Any]]], Sequence[Mapping[str, Any] | None]]
SWEEP_META = "sweep.json"


def read_meta(out_dir: str | os.PathLike) -> dict[str, Any]:
    """The folder's ``sweep.json`` (spec hash, chunk size, counts, format, ...); ``ValueError`` if absent."""
    path = Path(out_dir) / SWEEP_META
    if not path.is_file():
        raise ValueError(f"resume: {str(out_dir)!r} holds no sweep ({SWEEP_META} missing)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"resume: {path} is unreadable ({' '.join(str(exc).split())[:100]}); "
                         f"it cannot be rebuilt: start the sweep again in a new folder") from None  # fmt: skip
    if not isinstance(meta, dict):
        raise ValueError(f"resume: {path}: expected a JSON object, got {type(meta).__name__}")
    return meta
