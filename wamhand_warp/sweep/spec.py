"""The sweep spec: the registry of what may vary, parsed values, the variants and how one applies to a config."""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from wamhand_warp import config
from wamhand_warp.sweep import keys
from wamhand_warp.sweep.keys import SweepParam

MODES = ("grid", "random", "sobol")
KINDS = ("list", "grid", "uniform", "loguniform")
Mode = Literal["grid", "random", "sobol"]
Kind = Literal["list", "grid", "uniform", "loguniform"]




# ------------------------------------------------------------------------------------------ registry


class _Aliases(Mapping):
    """The short names of the task in use (:func:`wamhand_warp.sweep.keys.active`), name -> SweepParam."""

    def __getitem__(self, name: str) -> SweepParam:
        return keys.active().aliases[name]

    def __iter__(self):
        return iter(keys.active().aliases)

    def __len__(self) -> int:
        return len(keys.active().aliases)


#: The short sweep names of the task in use (its descriptor's ``sweep_params``), aliases of its keys.
REGISTRY: Mapping[str, SweepParam] = _Aliases()


#: The nuisance sources a replicate draws (what a real repeat of the experiment varies), and what each
#: sets. Replicate 0 keeps the base config's (the run ``wamhand run`` makes); replicate r >= 1 draws
#: its own seed per source (:func:`nuisance_seeds`).
NUISANCE_SOURCES = {
    "noise": "sensor noise (encoders, F/T, tactile): the noise stream key of the variant's world",
    "person": "the person's excursions: order, directions, timing and jitter (scenario.push.seed)",
    "handover": "the person's let-go: the end of the hand-over release ramp, drawn within +- "
                "scenario.handover.release_jitter",
}


def _registry_help() -> str:
    return keys.active().alias_help() + ", or any dotted config key (`wamhand sweep params`)"


def registry_param(name: str) -> SweepParam:
    """The parameter ``name``: a short name of the task in use, or any dotted key of its config."""
    return keys.active().get(name)


# ---------------------------------------------------------------------------------------------- spec


@dataclass(kw_only=True, frozen=True)
class ParamValues:
    """The values of one swept parameter."""

    name: str
    """A short name (:data:`REGISTRY`) or a dotted config key."""
    kind: Kind = "list"
    """"list" (``values``), "grid" (``count`` points from ``low`` to ``high``), "uniform" / "loguniform"
    (random mode only)."""
    values: tuple = ()
    """The values of a "list" (numbers; booleans, strings or tuples for such keys)."""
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
            if not p.numeric:
                for v in self.values:
                    _check_other(p, v)
                return
            ends = list(self.values)
        elif not p.numeric:
            raise ValueError(f"{self.name}: {self.kind}(...) takes numbers; give a list of values ({_kind_text(p)})")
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
            if not registry_param(self.name).numeric:
                out = np.empty(len(self.values), dtype=object)
                out[:] = list(self.values)
                return out
            return np.asarray(self.values, dtype=np.float64)
        if self.kind == "grid":
            return np.linspace(self.low, self.high, self.count)
        raise ValueError(f"{self.name}: {self.kind}(...) has no discrete points; use mode = 'random'")

    def expr(self):
        """The TOML form: a list of numbers or a string ``grid(a, b, n)`` / ``uniform(a, b)``."""
        if self.kind == "list":
            return [_plain(v) for v in self.values]
        if self.kind == "grid":
            return f"grid({self.low!r}, {self.high!r}, {self.count})"
        return f"{self.kind}({self.low!r}, {self.high!r})"


_CALL = re.compile(r"^\s*(grid|uniform|loguniform|list)\s*\((.*)\)\s*$")


def parse_values(name: str, value) -> ParamValues:
    """``[0.2, 0.3]`` / ``"0.2,0.3"`` / ``"grid(0.3, 1, 8)"`` / ``"uniform(2, 20)"`` -> ParamValues;
    ``[static, full]``, ``[true, false]``, ``[[0.1, 0.1, 0.1], [0.08, 0.1, 0.12]]`` for keys of
    such values."""
    p = registry_param(name)
    if not p.numeric:
        return ParamValues(name=name, values=_other_values(p, value))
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
    mode: Mode = "grid"
    """"grid": cartesian product of the (discrete) values; "random": ``samples`` draws; "sobol": a
    Saltelli design of ``samples`` base points over each parameter's range (SALib; ``samples`` x
    (parameters + 2) points), for first-order and total Sobol indices (:mod:`~wamhand_warp.sweep.design`)."""
    samples: int = 0
    """Variants drawn in random mode, base samples in sobol mode (a power of 2 is best), >= 1 there."""
    seed: int = 0
    """Seed of the random draws and of every variant's own seed, >= 0."""
    overrides: tuple[str, ...] = ()
    """Config overrides (``scene.object_size=[0.1,0.12,0.1]``) applied to the base config of every variant."""
    replicates: int = 1
    """Replicates per parameter point, >= 1: replicate r of point i is its own row. Replicate r draws the
    nuisance sources ``vary`` names from seeds of (``seed``, r) alone, the same at every point (matched,
    common random numbers); replicate 0 keeps the base config's."""
    vary: tuple[str, ...] = tuple(NUISANCE_SOURCES)
    """The nuisance sources replicates draw (:data:`NUISANCE_SOURCES`; default all): a source not named
    keeps the base config's value in every row."""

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
            raise ValueError(f"samples: {self.mode} mode needs samples >= 1, got {self.samples!r}")
        if self.mode == "sobol":
            from wamhand_warp.sweep.design import param_bounds

            param_bounds(self.params)  # every parameter needs a range
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        if isinstance(self.replicates, bool) or not isinstance(self.replicates, int) or self.replicates < 1:
            raise ValueError(f"replicates: expected an integer >= 1, got {self.replicates!r}")
        bad = [v for v in self.vary if v not in NUISANCE_SOURCES]
        if bad or len(set(self.vary)) != len(self.vary):
            raise ValueError(f"vary: expected distinct names from {', '.join(NUISANCE_SOURCES)}, got {list(self.vary)!r}")
        for o in self.overrides:
            if not isinstance(o, str) or "=" not in o:
                raise ValueError(f"overrides: expected 'dotted.key=value' strings, got {o!r}")

    # ---- construction

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepSpec:
        allowed = ("mode", "samples", "seed", "overrides", "replicates", "vary", "params")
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
            vary=_vary(data.get("vary", tuple(NUISANCE_SOURCES))),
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
                 overrides: Iterable[str] = (), replicates: int = 1, vary=None) -> SweepSpec:  # fmt: skip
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
        if vary is not None:
            data["vary"] = vary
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
        # always written: a sweep made before replicates were matched (noise keyed by the row's seed, the
        # person fixed) has another hash, so a resume never mixes the two kinds of rows
        out["vary"] = list(self.vary)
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
        if self.mode == "sobol":
            return int(self.samples) * (len(self.params) + 2)
        return math.prod(p.point_count for p in self.params)

    @property
    def variant_count(self) -> int:
        """Rows of the sweep: points x replicates."""
        return self.point_count * self.replicates


def _vary(value) -> tuple[str, ...]:
    """``vary``: a list of source names, or one string ``"noise,person"`` (``""`` / ``"none"``: none)."""
    if isinstance(value, str):
        text = value.strip()
        return () if text in ("", "none") else tuple(v.strip() for v in text.split(",") if v.strip())
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise ValueError(f"vary: expected a list of names from {', '.join(NUISANCE_SOURCES)}, got {value!r}")


# ------------------------------------------------------------------------------------------ variants


def nuisance_seeds(spec: SweepSpec, replicate: int) -> dict[str, int | None]:
    """The nuisance seeds of replicate ``replicate``, one per :data:`NUISANCE_SOURCES` entry: None where
    the base config's value holds (replicate 0, or a source ``spec.vary`` does not name), else a 31-bit
    draw of SeedSequence([spec.seed, 0x4E55, replicate, source index]). The point is not in the key:
    replicate r carries the same seeds at every parameter point (common random numbers)."""
    out: dict[str, int | None] = {}
    for k, name in enumerate(NUISANCE_SOURCES):
        if replicate == 0 or name not in spec.vary:
            out[name] = None
        else:
            key = [int(spec.seed), 0x4E55, int(replicate), k]
            out[name] = int(np.random.SeedSequence(key).generate_state(1)[0] & 0x7FFFFFFF)
    return out


def variant_seed(sweep_seed: int, index: int, replicate: int = 0) -> int:
    """Seed of replicate ``replicate`` of point ``index``: a 31-bit draw of SeedSequence([sweep_seed,
    index]) (replicate 0, so a sweep without replicates keeps its seeds) or of SeedSequence([sweep_seed,
    index, replicate]). It is the row's ``seed`` column and keys the variant's own draws (those of
    ``scenario.randomize.enabled``); the nuisance sources are keyed by :func:`nuisance_seeds`."""
    key = [int(sweep_seed), int(index)] + ([int(replicate)] if replicate else [])
    return int(np.random.SeedSequence(key).generate_state(1)[0] & 0x7FFFFFFF)


def variants(spec: SweepSpec) -> Variants:
    """Every variant: ``{"id", "point", "replicate", "seed", "nuisance", "params": {name: value}}``
    (``nuisance``: :func:`nuisance_seeds` of its replicate), in a fixed order
    (grid: the last parameter varies fastest; random: ``samples`` draws from ``spec.seed``; each point
    ``replicates`` times in a row, ``id = point * replicates + replicate``). A :class:`Variants`
    sequence: each dict is made when read, from the grid's axes or one array of the drawn points, so
    10^6 variants cost neither memory nor time before their chunk runs."""
    if spec.mode == "grid":
        return Variants(spec, axes=[p.points() for p in spec.params])
    if spec.mode == "sobol":
        from wamhand_warp.sweep.design import saltelli_table

        return Variants(spec, table=saltelli_table(spec.params, spec.samples, spec.seed))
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
    return Variants(spec, table=np.stack(cols, -1))


class Variants:
    """The variants of a spec, a read-only sequence (``len``, index, slice, iterate, ``==`` a list): the
    points are the grid's axes (a row from its index) or one ``(points, params)`` array, and a variant's
    dict, seeds included, is made on access. Pickles as its spec alone (a worker rebuilds the points)."""

    def __init__(self, spec: SweepSpec, *, axes=None, table=None):
        self.spec, self.axes, self.table = spec, axes, table
        self.shape = tuple(len(a) for a in axes) if axes is not None else None
        self.point_count = math.prod(self.shape) if axes is not None else len(table)
        self.k = spec.replicates
        self._nuisance = [nuisance_seeds(spec, r) for r in range(self.k)]

    def __reduce__(self):
        return (variants, (self.spec,))

    def __len__(self) -> int:
        return self.point_count * self.k

    def row(self, point: int) -> list:
        """The parameter values of ``point``, in the spec's order."""
        if self.axes is None:
            return list(self.table[point])
        return [a[i] for a, i in zip(self.axes, np.unravel_index(point, self.shape))]

    def values_to_check(self, j: int) -> list:
        """Values of parameter ``j`` that bound all its points: every listed value of a discrete
        parameter, the least and greatest drawn value of a continuous one."""
        p = self.spec.params[j]
        if p.discrete:
            return list(p.points())
        col = self.table[:, j]
        return [float(np.min(col)), float(np.max(col))]

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        i = int(i) + (n if int(i) < 0 else 0)
        if not 0 <= i < n:
            raise IndexError(f"variant {i} of {n}")
        point, r = divmod(i, self.k)
        return {"id": i, "point": point, "replicate": r, "seed": variant_seed(self.spec.seed, point, r),
                "nuisance": dict(self._nuisance[r]), "params": dict(zip(self.spec.names, map(_tidy, self.row(point))))}  # fmt: skip

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def __eq__(self, other) -> bool:
        if isinstance(other, (Variants, list, tuple)):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]


def _tidy(v):
    """12 significant digits: grid points print as 0.4, not 0.39999999999999997 (other values as they are)."""
    if isinstance(v, (bool, str, tuple, list)):
        return tuple(v) if isinstance(v, list) else v
    return float(f"{float(v):.12g}")


def _plain(v):
    """A value as TOML writes it (tuples as lists)."""
    return [_plain(x) for x in v] if isinstance(v, (tuple, list)) else v


def _kind_text(p: SweepParam) -> str:
    if p.kind == "choice":
        return "one of " + ", ".join(map(str, p.choices))
    if p.kind == "bool":
        return "true or false"
    return f"tuples of {p.length} numbers in [{p.low:g}, {p.high:g}] {p.unit}".rstrip()


def _check_other(p: SweepParam, v) -> None:
    """A value of a boolean / choice / tuple key: its kind, then the config's own check."""
    if p.kind == "bool":
        ok = isinstance(v, bool)
    elif p.kind == "choice":
        ok = v in p.choices and type(v) is type(p.choices[0])
    else:
        ok = (isinstance(v, (tuple, list)) and len(v) == p.length
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))  # fmt: skip
    if not ok:
        raise ValueError(f"{p.name}: value {v!r}: expected {_kind_text(p)}")
    keys.active().check_value(p, tuple(v) if isinstance(v, list) else v)


def _other_values(p: SweepParam, value) -> tuple:
    """The values of a boolean / choice / tuple key from a list or its text (``[static, full]``)."""
    if isinstance(value, str):
        text = value.strip()
        try:
            value = config.parse_value(text)
        except ValueError:
            if not (text.startswith("[") and text.endswith("]")):
                raise ValueError(f"{p.name}: cannot parse values {value!r}; expected a list of {_kind_text(p)}") from None
            value = [config.parse_value(t.strip()) for t in text[1:-1].split(",") if t.strip()]
    if not isinstance(value, (list, tuple)) or (p.kind == "tuple" and value and not isinstance(value[0], (list, tuple))):
        value = [value]
    return tuple(tuple(v) if isinstance(v, list) else v for v in value)


def _scaled(value, factor: float):
    if isinstance(value, (tuple, list)):
        return tuple(_scaled(v, factor) for v in value)
    return float(value) * factor


def apply_variant(cfg, params: Mapping[str, Any], *, scenario=None):
    """Apply a variant's parameter values to the base config; returns ``(cfg, scenario)``.

    ``scenario`` (optional): a ``scenario`` table held apart from ``cfg`` (a RunCfg without one); the
    paths under ``scenario.`` go to it, else to ``cfg.scenario``. A path the config lacks, or a value
    it refuses, raises ``ValueError`` naming the parameter."""
    for name, value in params.items():
        p = registry_param(name)
        for path in p.paths:
            head, _, rest = path.partition(".")
            apart = head == "scenario" and scenario is not None
            root = scenario if apart else cfg
            sub = rest if apart else path
            try:
                current = config.get_path(root, sub)
                if p.apply == "set":
                    new = _set_value(p, value)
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
            if apart:
                scenario = root
            else:
                cfg = root
    return cfg, scenario


def _set_value(p: SweepParam, value):
    if p.kind == "number":
        return float(value)
    if p.kind == "integer":
        if float(value) != int(value):
            raise ValueError(f"expected an integer, got {value!r}")
        return int(value)
    if p.kind == "tuple":
        return tuple(float(v) for v in value)
    return value


# ------------------------------------------------------------------------------------------- storage
