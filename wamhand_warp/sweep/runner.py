"""Parameter sweeps: the spec, the variants, and a resumable chunked runner.

A sweep is a set of registered parameters (:data:`REGISTRY`), each with values given as a list
(``object_mass=[0.2,0.3,0.5]``), a grid (``friction=grid(0.3,1.0,8)``) or a distribution
(``push_amplitude=uniform(0.5,2)``, ``loguniform(a,b)``), combined as a cartesian product
(``mode = "grid"``) or as ``samples`` random draws (``mode = "random"``, seeded).

:func:`run_sweep` runs the variants in chunks (one chunk = one batched run of N worlds, done by the
``run_chunk`` callable it is given), writes every finished chunk atomically to
``out_dir/chunks/chunk_00003.parquet``, can resume a sweep that stopped, and joins the chunks into
``out_dir/results.parquet`` (one row per variant). Without pyarrow the files are CSV.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import tempfile
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wamhand_warp import config

try:  # pragma: no cover - exercised by whichever is installed
    import pyarrow as pa
    import pyarrow.parquet as pq

    HAVE_ARROW = True
except ImportError:  # pragma: no cover
    HAVE_ARROW = False

MODES = ("grid", "random")
KINDS = ("list", "grid", "uniform", "loguniform")


# ------------------------------------------------------------------------------------------ registry


@dataclass(frozen=True)
class SweepParam:
    """A sweepable parameter: where it goes, how, and its allowed range."""

    name: str
    paths: tuple[str, ...]
    """Dotted config paths: ``scene.*``, ``sim.*``, ``sensors.*``, ``controller.*`` (RunCfg) or
    ``scenario.*`` (ScenarioCfg)."""
    low: float
    high: float
    unit: str
    doc: str
    apply: str = "set"
    """"set": the value replaces the field; "scale": the field (number or nested tuple) is multiplied
    by the value; "force3": a 6-vector gets (v, v, v, 0, 0, 0); "torque3": (0, 0, 0, v, v, v)."""


REGISTRY: dict[str, SweepParam] = {
    p.name: p
    for p in (
        SweepParam("object_mass", ("scene.object_mass",), 0.01, 5.0, "kg", "object mass"),
        SweepParam("friction", ("scene.friction",), 0.05, 2.0, "-", "pad/object friction coefficient"),
        SweepParam("push_amplitude", ("scenario.push_amplitude_scale",), 0.0, 5.0, "x",
                   "factor on the person's push forces"),
        SweepParam("push_yaw", ("scenario.push_yaw",), -math.pi, math.pi, "rad",
                   "rotation of the push directions about base z"),
        SweepParam("tactile_rate", ("sensors.tactile_rate_hz",), 5.0, 1000.0, "Hz", "tactile sample rate"),
        SweepParam("tactile_noise", ("sensors.tactile_noise_sigma_n_cm2",), 0.0, 2.0, "N/cm^2",
                   "tactile cell noise sigma"),
        SweepParam("ft_bias_force", ("sensors.ft_bias",), -20.0, 20.0, "N",
                   "F/T bias on each force axis (torques 0)", "force3"),
        SweepParam("ft_bias_torque", ("sensors.ft_bias",), -1.0, 1.0, "N m",
                   "F/T bias on each torque axis (forces 0)", "torque3"),
        SweepParam("ft_noise", ("sensors.ft_noise_sigma",), 0.0, 50.0, "x", "factor on the F/T noise sigma",
                   "scale"),
        SweepParam("impedance_stiffness",
                   ("controller.impedance.stiffness_p", "controller.impedance.stiffness_o"),
                   0.05, 20.0, "x", "factor on the wrist impedance K_p and K_o", "scale"),
        SweepParam("impedance_damping", ("controller.impedance.damping",), 0.05, 20.0, "x",
                   "factor on the wrist impedance K_d", "scale"),
        SweepParam("planner_gain", ("controller.planner.force_gain", "controller.planner.integral_gain"),
                   0.05, 20.0, "x", "factor on the finger planner's C_f and C_I", "scale"),
        SweepParam("internal_force", ("scenario.desired_normal_forces",), 0.1, 5.0, "x",
                   "factor on the desired normal (internal) forces", "scale"),
    )
}  # fmt: skip


def _registry_help() -> str:
    return ", ".join(f"{p.name} [{p.low:g}, {p.high:g}] {p.unit}" for p in REGISTRY.values())


def registry_param(name: str) -> SweepParam:
    if name not in REGISTRY:
        raise ValueError(f"unknown sweep parameter {name!r}; allowed: {_registry_help()}")
    return REGISTRY[name]


# ---------------------------------------------------------------------------------------------- spec


@dataclass(kw_only=True, frozen=True)
class ParamValues:
    """The values of one swept parameter."""

    name: str
    """Registry name (:data:`REGISTRY`)."""
    kind: str = "list"
    """"list" (``values``), "grid" (``count`` points from ``low`` to ``high``), "uniform" / "loguniform"
    (random mode only)."""
    values: tuple[float, ...] = ()
    """The values of a "list"."""
    low: float = 0.0
    """Lower end of a grid / distribution."""
    high: float = 0.0
    """Upper end of a grid / distribution, >= low."""
    count: int = 0
    """Points of a "grid", >= 1."""

    def __post_init__(self) -> None:
        p = registry_param(self.name)
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: expected a kind in {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind == "list":
            if len(self.values) == 0:
                raise ValueError(
                    f"{self.name}: empty value list; give at least one value in [{p.low:g}, {p.high:g}]"
                )
            ends = list(self.values)
        else:
            if not (self.low <= self.high):
                raise ValueError(f"{self.name}: expected low <= high, got {self.low!r}, {self.high!r}")
            ends = [self.low, self.high]
            bad_count = isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1
            if self.kind == "grid" and bad_count:
                raise ValueError(f"{self.name}: grid needs a point count >= 1, got {self.count!r}")
            if self.kind == "loguniform" and self.low <= 0:
                raise ValueError(f"{self.name}: loguniform needs low > 0, got {self.low!r}")
        for v in ends:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (p.low <= v <= p.high):
                raise ValueError(
                    f"{self.name}: value {v!r} out of range; allowed [{p.low:g}, {p.high:g}] {p.unit}"
                )

    @property
    def discrete(self) -> bool:
        return self.kind in ("list", "grid")

    @property
    def point_count(self) -> int:
        """Discrete points (list / grid) without making them; 0 for a distribution."""
        if self.kind == "list":
            return len(self.values)
        return int(self.count) if self.kind == "grid" else 0

    def points(self) -> np.ndarray:
        """The discrete values (list / grid)."""
        if self.kind == "list":
            return np.asarray(self.values, dtype=np.float64)
        if self.kind == "grid":
            return np.linspace(self.low, self.high, self.count)
        raise ValueError(f"{self.name}: {self.kind}(...) has no discrete points; use mode = 'random'")

    def expr(self):
        """The TOML form: a list of numbers or a string ``grid(a, b, n)`` / ``uniform(a, b)``."""
        if self.kind == "list":
            return [float(v) for v in self.values]
        if self.kind == "grid":
            return f"grid({self.low!r}, {self.high!r}, {self.count})"
        return f"{self.kind}({self.low!r}, {self.high!r})"


_CALL = re.compile(r"^\s*(grid|uniform|loguniform|list)\s*\((.*)\)\s*$")


def parse_values(name: str, value) -> ParamValues:
    """``[0.2, 0.3]`` / ``"0.2,0.3"`` / ``"grid(0.3, 1, 8)"`` / ``"uniform(2, 20)"`` -> ParamValues."""
    registry_param(name)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return ParamValues(name=name, values=(float(value),))
    if isinstance(value, (list, tuple)):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ValueError(f"{name}: expected numbers, got {value!r}")
        return ParamValues(name=name, values=tuple(float(v) for v in value))
    if not isinstance(value, str):
        raise ValueError(
            f"{name}: expected a list of numbers or grid(...)/uniform(...)/loguniform(...), got {value!r}"
        )
    text = value.strip()
    m = _CALL.match(text)
    try:
        if m:
            kind, args = m.group(1), [a.strip() for a in m.group(2).split(",") if a.strip()]
            if kind == "list":
                return ParamValues(name=name, values=tuple(float(a) for a in args))
            if kind == "grid":
                if len(args) != 3:
                    raise ValueError(f"{name}: grid(low, high, count) takes 3 arguments, got {value!r}")
                lo, hi, n = float(args[0]), float(args[1]), int(args[2])
                return ParamValues(name=name, kind="grid", low=lo, high=hi, count=n)
            if len(args) != 2:
                raise ValueError(f"{name}: {kind}(low, high) takes 2 arguments, got {value!r}")
            return ParamValues(name=name, kind=kind, low=float(args[0]), high=float(args[1]))
        if text.startswith("["):
            return parse_values(name, config.parse_value(text))
        parts = [a.strip() for a in text.split(",") if a.strip()]
        return ParamValues(name=name, values=tuple(float(a) for a in parts))
    except (TypeError, ValueError) as exc:
        if str(exc).startswith(name):
            raise
        raise ValueError(f"{name}: cannot parse values {value!r}: {exc}") from exc


@dataclass(kw_only=True, frozen=True)
class SweepSpec:
    """What to sweep. TOML: ``mode``, ``samples``, ``seed``, ``overrides`` and a ``[params]`` table."""

    params: tuple[ParamValues, ...]
    """The swept parameters, distinct names, at least one."""
    mode: str = "grid"
    """"grid": cartesian product of the (discrete) values; "random": ``samples`` draws."""
    samples: int = 0
    """Variants drawn in random mode, >= 1 there."""
    seed: int = 0
    """Seed of the random draws and of every variant's own seed, >= 0."""
    overrides: tuple[str, ...] = ()
    """Config overrides (``scene.object_size=[0.1,0.12,0.1]``) applied to the base config of every variant."""
    replicates: int = 1
    """Independent seeds per parameter point, >= 1: replicate r of point i is its own row with its own
    sensor-noise (and, with ``scenario.randomize``, randomization) seed."""

    def __post_init__(self) -> None:
        if not self.params:
            raise ValueError(f"params: expected at least one parameter; allowed: {_registry_help()}")
        names = [p.name for p in self.params]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"params: parameter(s) given twice: {', '.join(dup)}")
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {self.mode!r}")
        if self.mode == "grid":
            cont = [p.name for p in self.params if not p.discrete]
            if cont:
                raise ValueError(f"mode: 'grid' needs lists or grid(...) values; {', '.join(cont)} "
                                 "is a distribution: use mode = 'random'")  # fmt: skip
        elif isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ValueError(f"samples: random mode needs samples >= 1, got {self.samples!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        if isinstance(self.replicates, bool) or not isinstance(self.replicates, int) or self.replicates < 1:
            raise ValueError(f"replicates: expected an integer >= 1, got {self.replicates!r}")
        for o in self.overrides:
            if not isinstance(o, str) or "=" not in o:
                raise ValueError(f"overrides: expected 'dotted.key=value' strings, got {o!r}")

    # ---- construction

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepSpec:
        allowed = ("mode", "samples", "seed", "overrides", "replicates", "params")
        unknown = [k for k in data if k not in allowed]
        if unknown:
            raise ValueError(f"unknown sweep key '{unknown[0]}'; allowed: {', '.join(allowed)}")
        params = data.get("params", {})
        if not isinstance(params, Mapping):
            raise ValueError(f"params: expected a table name = values, got {params!r}")
        mode = data.get("mode")
        if mode is None:
            mode = "grid" if all(parse_values(k, v).discrete for k, v in params.items()) else "random"
        return cls(
            params=tuple(parse_values(k, v) for k, v in params.items()),
            mode=mode,
            samples=data.get("samples", 0),
            seed=data.get("seed", 0),
            overrides=tuple(data.get("overrides", ())),
            replicates=data.get("replicates", 1),
        )

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> SweepSpec:
        return cls.loads(Path(path).read_text(encoding="utf-8"))

    @classmethod
    def loads(cls, text: str) -> SweepSpec:
        try:
            return cls.from_dict(tomllib.loads(text))
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"invalid sweep TOML: {exc}") from exc

    @classmethod
    def from_cli(cls, params: Iterable[str], *, mode: str | None = None, samples: int = 0, seed: int = 0,
                 overrides: Iterable[str] = (), replicates: int = 1) -> SweepSpec:  # fmt: skip
        """From ``--param name=values`` strings (``"friction=grid(0.3,1.0,8)"``)."""
        table: dict[str, Any] = {}
        for item in params:
            name, sep, text = item.partition("=")
            if not sep or not name.strip():
                raise ValueError(f"--param {item!r}: expected name=values")
            if name.strip() in table:
                raise ValueError(f"--param {name.strip()!r} given twice")
            table[name.strip()] = text
        data: dict[str, Any] = {"params": table, "samples": samples, "seed": seed}
        data["overrides"] = list(overrides)
        data["replicates"] = replicates
        if mode is not None:
            data["mode"] = mode
        return cls.from_dict(data)

    # ---- output

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "mode": self.mode,
            "samples": self.samples,
            "seed": self.seed,
            "overrides": list(self.overrides),
        }
        if self.replicates != 1:  # absent when 1: the hash of a sweep without replicates is unchanged
            out["replicates"] = self.replicates
        out["params"] = {p.name: p.expr() for p in self.params}
        return out

    def dumps_toml(self) -> str:
        return config.dumps_dict(self.to_dict())

    def hash(self) -> str:
        """sha256 of the canonical JSON of :meth:`to_dict` (parameter order kept: it orders variants)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=False).encode()).hexdigest()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def point_count(self) -> int:
        """Parameter points (grid: the product of the point counts; random: ``samples``), computed
        without making them, so that a size limit can be checked first."""
        if self.mode == "random":
            return int(self.samples)
        return math.prod(p.point_count for p in self.params)

    @property
    def variant_count(self) -> int:
        """Rows of the sweep: points x replicates."""
        return self.point_count * self.replicates


# ------------------------------------------------------------------------------------------ variants


def variant_seed(sweep_seed: int, index: int, replicate: int = 0) -> int:
    """Seed of replicate ``replicate`` of point ``index``: a 31-bit draw of SeedSequence([sweep_seed,
    index]) (replicate 0, so a sweep without replicates keeps its seeds) or of SeedSequence([sweep_seed,
    index, replicate]). It is the row's ``seed`` column and keys the variant's sensor noise."""
    key = [int(sweep_seed), int(index)] + ([int(replicate)] if replicate else [])
    return int(np.random.SeedSequence(key).generate_state(1)[0] & 0x7FFFFFFF)


def variants(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every variant: ``{"id", "point", "replicate", "seed", "params": {name: value}}``, in a fixed order
    (grid: the last parameter varies fastest; random: ``samples`` draws from ``spec.seed``; each point
    ``replicates`` times in a row, ``id = point * replicates + replicate``)."""
    if spec.mode == "grid":
        axes = [p.points() for p in spec.params]
        mesh = np.meshgrid(*axes, indexing="ij")
        table = np.stack([m.ravel() for m in mesh], -1)
    else:
        rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 0x53EE9]))
        cols = []
        for p in spec.params:
            if p.discrete:
                pts = p.points()
                cols.append(pts[rng.integers(0, len(pts), spec.samples)])
            elif p.kind == "uniform":
                cols.append(rng.uniform(p.low, p.high, spec.samples))
            else:
                cols.append(np.exp(rng.uniform(math.log(p.low), math.log(p.high), spec.samples)))
        table = np.stack(cols, -1)
    k = spec.replicates
    return [
        {"id": i * k + r, "point": i, "replicate": r, "seed": variant_seed(spec.seed, i, r),
         "params": dict(zip(spec.names, map(_tidy, row)))}
        for i, row in enumerate(table)
        for r in range(k)
    ]  # fmt: skip


def _tidy(v) -> float:
    """12 significant digits: grid points print as 0.4, not 0.39999999999999997."""
    return float(f"{float(v):.12g}")


def _scaled(value, factor: float):
    if isinstance(value, (tuple, list)):
        return tuple(_scaled(v, factor) for v in value)
    return float(value) * factor


def apply_variant(cfg, params: Mapping[str, float], *, scenario=None):
    """Apply a variant's parameter values to the base configs; returns ``(cfg, scenario)``.

    ``cfg`` is the RunCfg (any dataclass holding ``scene``/``sim``/``sensors``/``controller``);
    ``scenario.*`` paths go to ``scenario`` when given, else to ``cfg.scenario``. A path the config
    lacks raises ``ValueError`` naming the parameter.
    """
    for name, value in params.items():
        p = registry_param(name)
        for path in p.paths:
            head, _, rest = path.partition(".")
            target_is_scenario = head == "scenario" and scenario is not None
            root = scenario if target_is_scenario else cfg
            sub = rest if target_is_scenario else path
            try:
                current = config.get_path(root, sub)
                if p.apply == "set":
                    new = float(value)
                elif p.apply == "scale":
                    new = _scaled(current, float(value))
                elif p.apply == "force3":
                    new = (float(value),) * 3 + tuple(current[3:])
                elif p.apply == "torque3":
                    new = tuple(current[:3]) + (float(value),) * 3
                else:  # pragma: no cover
                    raise ValueError(f"unknown apply {p.apply!r}")
                root = config.replace_path(root, sub, new)
            except ValueError as exc:
                raise ValueError(f"sweep parameter {name!r} -> {path}: {exc}") from exc
            if target_is_scenario:
                scenario = root
            else:
                cfg = root
    return cfg, scenario


# ------------------------------------------------------------------------------------------- storage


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


def _row(variant: Mapping[str, Any], metrics: Mapping[str, Any] | None) -> dict[str, Any]:
    row: dict[str, Any] = {"id": int(variant["id"]), "point": int(variant.get("point", variant["id"])),
                           "replicate": int(variant.get("replicate", 0)), "seed": int(variant["seed"])}  # fmt: skip
    for k, v in variant["params"].items():
        row[f"param.{k}"] = float(v)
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
#: Units of metric columns by name ending (the summary's naming convention).
_UNIT_SUFFIXES = (("_n", "N"), ("_m", "m"), ("_deg", "deg"), ("_s", "s"), ("_fraction", "-"), ("_count", "-"))


def column_unit(name: str) -> str:
    """Unit of a sweep column: a parameter's registry unit, else from the metric's name ending."""
    if name.startswith("param."):
        p = REGISTRY.get(name[6:])
        return p.unit if p is not None else ""
    base = name.split(".")[0]
    for suffix, unit in _UNIT_SUFFIXES:
        if base.endswith(suffix):
            return unit
    return "-"


def _arrow_type(name: str, values: list):
    if name in ID_COLUMNS:
        return pa.int64()
    if name.startswith("param."):
        return pa.float64()
    kinds = {type(v) for v in values if v is not None}
    if kinds and kinds <= {bool}:
        return pa.bool_()
    if kinds and kinds <= {str}:
        return pa.string()
    return pa.float64()  # numbers, and a column that is null in every row of a chunk (stays float)


def table_schema(rows: list[dict[str, Any]], metadata: Mapping[str, str] | None = None):
    """The explicit Arrow schema of sweep rows: ids int64, parameters float64, flags bool, text string,
    every other metric float64 (also when all null); each field's unit in its metadata."""
    cols, rows = _normalize_columns(rows)
    fields = [pa.field(c, _arrow_type(c, [r[c] for r in rows]), nullable=c not in ID_COLUMNS,
                       metadata={"unit": column_unit(c)}) for c in cols]  # fmt: skip
    return pa.schema(fields, metadata=dict(metadata or {}))


def _chunk_name(index: int) -> str:
    return f"chunk_{index:05d}.{'parquet' if HAVE_ARROW else 'csv'}"


def _tmp_path(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def _normalize_columns(rows: list[dict[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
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
    cols, rows = _normalize_columns(rows)
    tmp = _tmp_path(path)
    try:
        if path.suffix == ".parquet":
            schema = table_schema(rows, metadata)
            table = pa.Table.from_pylist(rows, schema=schema) if rows else pa.table({})
            pq.write_table(table, tmp)
        else:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=cols)
                w.writeheader()
                w.writerows(rows)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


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
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"resume: {path} is unreadable: {exc}") from None


def prepare_sweep(spec: SweepSpec, out_dir: str | os.PathLike, chunk_size: int, *, resume: bool = False,
                  extra_meta: Mapping[str, Any] | None = None):  # fmt: skip
    """Check ``out_dir`` against ``spec`` and write ``sweep.toml`` / ``sweep.json``; nothing is run.

    Returns ``(out, chunk_dir, chunks, variants)``. Raises ``ValueError`` (nothing written) when the
    folder holds another sweep, the same sweep with another chunk size, or this sweep without ``resume``.
    ``extra_meta`` (e.g. the solver and base config hash) is stored in ``sweep.json`` too.
    """
    out = Path(out_dir)
    all_variants = variants(spec)
    chunks = [all_variants[i : i + chunk_size] for i in range(0, len(all_variants), chunk_size)]
    meta = {
        "spec_hash": spec.hash(),
        "chunk_size": chunk_size,
        "variant_count": len(all_variants),
        "chunk_count": len(chunks),
        "replicates": spec.replicates,
        "format": "parquet" if HAVE_ARROW else "csv",
    }
    meta.update(extra_meta or {})
    meta_path = out / SWEEP_META
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"output folder {out} has an unreadable sweep.json: {exc}") from exc
        if old.get("spec_hash") != meta["spec_hash"]:
            raise ValueError(
                f"output folder holds a different sweep (hash {str(old.get('spec_hash'))[:12]} != "
                f"{meta['spec_hash'][:12]}): {out}; choose another folder"
            )
        if old.get("chunk_size") != chunk_size or old.get("format") != meta["format"]:
            raise ValueError(
                f"output folder holds this sweep with chunk_size={old.get('chunk_size')} "
                f"format={old.get('format')}; "
                f"resume with the same chunk size (got {chunk_size}, {meta['format']})"
            )
        for key in extra_meta or {}:
            if key in old and old[key] != meta[key]:
                raise ValueError(f"output folder holds this sweep with {key}={old[key]!r}; got {meta[key]!r}")
        if not resume:
            raise ValueError(
                f"output folder already holds this sweep: {out}; pass resume=True to continue it"
            )
    chunk_dir = out / "chunks"
    chunk_dir.mkdir(parents=True, exist_ok=True)
    config.write_text_atomic(out / "sweep.toml", spec.dumps_toml())
    config.write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")

    return out, chunk_dir, chunks, all_variants


def table_metadata(spec: SweepSpec) -> dict[str, str]:
    """Key-value metadata of every sweep Parquet file: the spec and its hash, units per column."""
    from wamhand_warp import __version__

    return {"wamhand.spec_hash": spec.hash(), "wamhand.spec": json.dumps(spec.to_dict()),
            "wamhand.version": __version__}  # fmt: skip


def chunk_files_done(out_dir: str | os.PathLike, chunk_count: int) -> list[int]:
    """Indices of the chunks already on disk."""
    chunk_dir = Path(out_dir) / "chunks"
    return [k for k in range(chunk_count) if (chunk_dir / _chunk_name(k)).exists()]


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike,
    run_chunk: RunChunk,
    chunk_size: int,
    resume: bool = False,
    progress: Callable[[int, int, bool], None] | None = None,
    executor=None,
    extra_meta: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Run every variant of ``spec``, ``chunk_size`` per call of ``run_chunk``; returns the result rows.

    ``run_chunk(variants) -> [metrics dict per variant]`` (nested dicts are flattened to
    ``name.key`` columns; ``diverged: True`` keeps the row, flagged; ``None`` = no metrics, diverged).
    Writes ``out_dir/sweep.toml`` and ``sweep.json`` (hash, chunk size, counts) first, then each
    chunk atomically as it finishes; ``resume=True`` requires the folder's sweep to be this one (else
    ``ValueError``, nothing written) and runs only the missing chunks. ``progress(chunk_index,
    chunk_count, ran)`` is called after each chunk (first for those already on disk).

    ``executor`` (:mod:`wamhand_warp.executors`; default: this process, in order) decides where the
    chunks run; ``run_chunk`` must then be picklable. A chunk that raises stops the sweep with
    :class:`~wamhand_warp.executors.ChunkFailed` (naming its variants); finished chunks stay on disk.
    """
    from wamhand_warp.executors import SerialExecutor

    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size: expected an integer >= 1, got {chunk_size!r}")
    out, chunk_dir, chunks, all_variants = prepare_sweep(spec, out_dir, chunk_size, resume=resume,
                                                         extra_meta=extra_meta)  # fmt: skip
    meta = table_metadata(spec)
    todo = []
    for k, chunk in enumerate(chunks):
        if resume and (chunk_dir / _chunk_name(k)).exists():
            if progress is not None:
                progress(k, len(chunks), False)
        else:
            todo.append((k, [dict(v, params=dict(v["params"])) for v in chunk]))
    for k, metrics in (executor or SerialExecutor()).map(run_chunk, todo):
        metrics = list(metrics)
        chunk = chunks[k]
        if len(metrics) != len(chunk):
            raise ValueError(f"run_chunk returned {len(metrics)} metric dicts for a chunk of {len(chunk)} variants")
        write_rows([_row(v, m) for v, m in zip(chunk, metrics)], chunk_dir / _chunk_name(k), meta)
        if progress is not None:
            progress(k, len(chunks), True)

    rows: list[dict[str, Any]] = []
    for k in range(len(chunks)):
        rows.extend(read_rows(chunk_dir / _chunk_name(k)))
    ids = sorted(int(r["id"]) for r in rows)
    if ids != list(range(len(all_variants))):
        raise ValueError(f"chunks in {chunk_dir} do not hold every variant exactly once")
    rows.sort(key=lambda r: int(r["id"]))
    _, rows = _normalize_columns(rows)
    write_rows(rows, results_path(out), meta)
    return rows


def load_sweep(out_dir: str | os.PathLike, *, as_pandas: bool | None = None):
    """The results of a sweep folder as a table: pandas ``DataFrame`` if pandas is installed (or
    ``as_pandas=True``), else a ``pyarrow.Table``; one row per variant. The Parquet schema is explicit:
    each field's unit is ``table.schema.field(name).metadata[b"unit"]``, the spec and its hash are in
    ``table.schema.metadata`` (``wamhand.spec_hash``, ``wamhand.spec``).

    Raises:
        ValueError: the folder holds no finished sweep.
    """
    out = Path(out_dir)
    path = results_path(out)
    if not path.is_file():
        meta = read_meta(out) if (out / SWEEP_META).is_file() else None
        if meta is None:
            raise ValueError(f"load_sweep: {str(out)!r} holds no sweep results ({path.name} missing)")
        done = len(chunk_files_done(out, int(meta.get("chunk_count", 0))))
        raise ValueError(f"load_sweep: {str(out)!r} is unfinished ({done}/{meta.get('chunk_count')} chunks); "
                         f"finish it with: wamhand sweep --resume {out}")  # fmt: skip
    if not HAVE_ARROW:
        rows = read_rows(path)
        import pandas as pd  # noqa: PLC0415  (CSV fallback needs pandas)

        return pd.DataFrame(rows)
    table = pq.read_table(path)
    if as_pandas is None:
        try:
            import pandas  # noqa: F401

            as_pandas = True
        except ImportError:
            as_pandas = False
    if as_pandas:
        df = table.to_pandas()
        df.attrs["units"] = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
        df.attrs["spec_hash"] = (table.schema.metadata or {}).get(b"wamhand.spec_hash", b"").decode()
        return df
    return table


# ------------------------------------------------------------------------------------------ analysis


def _rows(results) -> list[dict[str, Any]]:
    if isinstance(results, (str, os.PathLike)):
        return load_results(results)
    if HAVE_ARROW and isinstance(results, pa.Table):
        return results.to_pylist()
    return list(results)


def failed_mask(rows: list[dict[str, Any]], failed: str | None = None) -> np.ndarray:
    """Per row: failed = the column ``failed`` is true, or by default diverged, or ``success`` /
    ``held`` false (when those columns exist)."""
    out = np.zeros(len(rows), dtype=bool)
    for i, r in enumerate(rows):
        if failed is not None:
            out[i] = bool(r.get(failed))
            continue
        bad = bool(r.get("diverged"))
        for key in ("success", "held"):
            if key in r and r[key] is not None:
                bad = bad or not bool(r[key])
        out[i] = bad
    return out


def _param_names(rows: list[dict[str, Any]]) -> list[str]:
    names: list[str] = []
    for r in rows:
        for k in r:
            if k.startswith("param.") and k[6:] not in names:
                names.append(k[6:])
    return names


def _groups(x: np.ndarray, bins: int | None) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Labels, centres and per-row group index: distinct values if few, else ``bins`` equal-width bins."""
    uniq = np.unique(x)
    if bins is None and len(uniq) <= 12:
        idx = np.searchsorted(uniq, x)
        return [f"{v:.4g}" for v in uniq], uniq, idx
    nb = bins or 6
    lo, hi = float(x.min()), float(x.max())
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, nb + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
    labels = [f"[{edges[i]:.4g}, {edges[i + 1]:.4g}{']' if i == nb - 1 else ')'}" for i in range(nb)]
    return labels, 0.5 * (edges[:-1] + edges[1:]), idx


def success_rate_by_param(results, name: str, *, bins: int | None = None, failed: str | None = None):
    """``(values, success_rate, count)`` arrays per distinct value (or bin centre) of parameter ``name``."""
    rows = _rows(results)
    col = f"param.{name}"
    if not rows or col not in rows[0]:
        raise ValueError(f"no parameter {name!r} in the results; have: {', '.join(_param_names(rows))}")
    x = np.array([float(r[col]) for r in rows])
    bad = failed_mask(rows, failed)
    _, centres, idx = _groups(x, bins)
    count = np.bincount(idx, minlength=len(centres))
    fails = np.bincount(idx, weights=bad, minlength=len(centres))
    keep = count > 0
    return centres[keep], 1.0 - fails[keep] / count[keep], count[keep]


def failure_table(results, *, worst: int = 5, sort_by: str | None = None, failed: str | None = None,
                  bins: int | None = None) -> str:  # fmt: skip
    """Plain-text table: per parameter and value (or bin) the runs, failures and failure rate; then
    the ``worst`` failed variants (by ``sort_by`` descending if given, else by id) with their values."""
    rows = _rows(results)
    bad = failed_mask(rows, failed)
    names = _param_names(rows)
    buf = io.StringIO()
    pct = 100.0 * bad.mean() if rows else 0.0
    buf.write(f"{len(rows)} variants, {int(bad.sum())} failed ({pct:.1f} %)\n\n")
    buf.write(f"{'parameter':<20} {'value':<22} {'runs':>6} {'failed':>7} {'rate':>7}\n")
    for name in names:
        x = np.array([float(r[f"param.{name}"]) for r in rows])
        labels, _, idx = _groups(x, bins)
        for g, label in enumerate(labels):
            sel = idx == g
            n = int(sel.sum())
            if n == 0:
                continue
            f = int(bad[sel].sum())
            buf.write(f"{name:<20} {label:<22} {n:>6} {f:>7} {100.0 * f / n:>6.1f}%\n")
    failed_rows = [r for r, b in zip(rows, bad) if b]
    if sort_by is not None:
        failed_rows.sort(key=lambda r: -math.inf if r.get(sort_by) is None else -float(r[sort_by]))
    if failed_rows and worst > 0:
        buf.write(f"\nworst failed variants{f' (by {sort_by})' if sort_by else ''}:\n")
        for r in failed_rows[:worst]:
            vals = ", ".join(f"{n}={r[f'param.{n}']:.4g}" for n in names)
            extra = f", {sort_by}={r.get(sort_by)}" if sort_by else ""
            buf.write(f"  id {r['id']}: {vals}{extra}{', diverged' if r.get('diverged') else ''}\n")
    return buf.getvalue()


__all__ = [
    "REGISTRY",
    "ParamValues",
    "SweepParam",
    "SweepSpec",
    "apply_variant",
    "failure_table",
    "flatten_metrics",
    "load_results",
    "load_sweep",
    "parse_values",
    "run_sweep",
    "success_rate_by_param",
    "variants",
]
