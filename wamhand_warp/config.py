"""Config files: any nested ``@dataclass(kw_only=True, frozen=True)`` to and from TOML, and the one
validator family of every config field.

Generic over the dataclass tree (``RunCfg``, ``ExperimentCfg`` and whatever they nest):

- **Declared ranges.** A field states its unit and physical range on its type,
  ``object_mass: Annotated[float, Bounds(gt=0.0, le=20.0, unit="kg")] = 0.3``; a closed set is a
  ``Literal``. :func:`check_fields` (the first line of every config ``__post_init__``) checks every
  declared field: type, finiteness, range (element-wise for tuples), fixed tuple lengths, Literal
  choices. Each ``__post_init__`` keeps only its cross-field checks. ``config show`` lists the same
  declarations (:func:`describe`). The declarations and the validator live in
  :mod:`wamhand_warp.config_fields` (re-exported here).
- **Derived keys.** A dataclass may declare ``DERIVED_KEYS: ClassVar[dict[str, Derived]]``: keys of its
  tree that another key sets (the case study sets ``scene.palm_yaw`` from
  ``scenario.motion.initial_yaw``). They are not user keys: setting one (TOML, ``--set``, Python) is
  refused with one line naming the key to set instead, and they are neither written nor listed.

- :func:`to_dict` / :func:`dumps_toml` / :func:`dump_toml`: plain TOML-able dict (tuples -> lists,
  nested dataclasses -> tables, ``None`` omitted when the field's default is ``None`` too, else
  written as the string ``"none"``, which :func:`from_dict` reads back for optional fields).
- :func:`config_hash`: sha256 of the canonical TOML (keys sorted), stable across runs and machines.
- :func:`from_dict` / :func:`load_toml`: build the dataclass; unknown keys and wrong types raise
  ``ValueError`` naming the dotted key.
- :func:`apply_overrides`: ``["scene.object_mass=0.5", "sim.world_count=4"]``, values parsed as TOML;
  :func:`set_values`: the same from ``(key, value)`` pairs.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import tempfile
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from wamhand_warp.config_fields import (  # noqa: F401  (re-exported: the config classes import them from here)
    _MISSING,
    Bounds,
    Derived,
    Pattern,
    _default_of,
    _derived_map,
    _hints,
    _init_fields,
    _is_int_hint,
    check_fields,
    default_instance,
    derived_keys,
    derived_message,
    field_bounds,
    field_docs,
    field_meta,
    literal_choices,
    table_array_element,
)
from wamhand_warp.config_migration import moved_hint

T = TypeVar("T")


#: How a ``None`` is written for a field whose default is not ``None`` (TOML has no null).
NONE_STRING = "none"


# --------------------------------------------------------------------------------------------- dump


def _plain(value, hint=Any):
    """A TOML-able copy of ``value``; ints in float-typed slots become floats (canonical hash)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_dict(value)
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, int):
        return float(value) if _wants_float(hint) else value
    if isinstance(value, float):
        return value
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        hints = _element_hints(hint, len(value))
        return [_plain(v, h) for v, h in zip(value, hints)]
    if hasattr(value, "tolist"):  # numpy scalars / arrays
        return _plain(value.tolist(), hint)
    raise ValueError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


def _wants_float(hint) -> bool:
    if hint is float:
        return True
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return float in args and int not in args
    return False


def _element_hints(hint, n: int) -> list:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        for a in args:
            if typing.get_origin(a) in (tuple, list):
                return _element_hints(a, n)
        return [Any] * n
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return [args[0]] * n
        if len(args) == n:
            return list(args)
        if args and all(a == args[0] for a in args):
            return [args[0]] * n
    if origin is list and args:
        return [args[0]] * n
    return [Any] * n


def to_dict(cfg, _omit: frozenset[str] = frozenset()) -> dict[str, Any]:
    """Plain dict of a dataclass (nested dataclasses -> dicts, tuples -> lists, ``None`` omitted; derived
    keys, ``DERIVED_KEYS``, omitted: they are not user keys)."""
    if not (dataclasses.is_dataclass(cfg) and not isinstance(cfg, type)):
        raise TypeError(f"to_dict: expected a dataclass instance, got {type(cfg).__name__}")
    hints = _hints(type(cfg))
    omit = set(_omit) | set(_derived_map(type(cfg)))
    out: dict[str, Any] = {}
    for f in _init_fields(cfg):
        if f.name in omit:
            continue
        value = getattr(cfg, f.name)
        if value is None:
            if _default_of(f) is not None:
                out[f.name] = NONE_STRING
            continue
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            sub = frozenset(k.split(".", 1)[1] for k in omit if k.startswith(f.name + "."))
            out[f.name] = to_dict(value, sub)
            continue
        out[f.name] = _plain(value, hints.get(f.name, Any))
    return out


def _sorted(d):
    if isinstance(d, dict):
        return {k: _sorted(d[k]) for k in sorted(d)}
    if isinstance(d, list):
        return [_sorted(v) for v in d]
    return d


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _toml_scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_scalar(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"cannot write {v!r} to TOML")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps_dict(d: dict[str, Any], _prefix: str = "") -> str:
    """TOML text of a plain dict: inline arrays, one ``[table]`` per nested dict, ``[[array]]`` of tables."""
    lines = [f"{_toml_key(k)} = {_toml_scalar(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not _is_table_array(v)]  # fmt: skip
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in d.items():
        name = f"{_prefix}.{_toml_key(k)}" if _prefix else _toml_key(k)
        if isinstance(v, dict):
            out += f"\n[{name}]\n" + dumps_dict(v, name)
        elif _is_table_array(v):
            for item in v:
                out += f"\n[[{name}]]\n" + dumps_dict(item, name)
    return out


def dumps_toml(cfg, *, sort_keys: bool = False) -> str:
    """TOML text of ``cfg`` (field order, or sorted keys: the canonical form)."""
    d = to_dict(cfg)
    return dumps_dict(_sorted(d) if sort_keys else d)


def config_hash(cfg) -> str:
    """sha256 (hex) of the canonical TOML of ``cfg`` (sorted keys, floats as Python repr)."""
    return hashlib.sha256(dumps_toml(cfg, sort_keys=True).encode()).hexdigest()


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to a temporary file beside ``path``, then ``os.replace`` it into place (a reader
    sees the old file or the new one, never half of one), with the mode a plain ``open`` would give
    (``mkstemp`` makes its file 0600)."""
    from wamhand_warp.phases import before_write

    path = Path(path)
    before_write(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def dump_toml(cfg, path: str | os.PathLike) -> Path:
    """Write the resolved config (field order) to ``path`` atomically; returns the path."""
    return write_text_atomic(path, dumps_toml(cfg))


# --------------------------------------------------------------------------------------------- load


def _type_name(hint) -> str:
    if hint is type(None):
        return "none"
    if isinstance(hint, type) and not typing.get_args(hint):
        return hint.__name__
    return str(hint).replace("typing.", "")


def _bad(key: str, value, hint) -> ValueError:
    got = f"{value!r} ({type(value).__name__})"
    return ValueError(f"config key '{key}': expected {_type_name(hint)}, got {got}")


def _coerce(value, hint, key: str):
    """Check ``value`` (from TOML / an override) against ``hint``; returns the value to store."""
    if hint is Any or hint is object:
        return _tuplify(value)
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        optional = type(None) in args
        if value is None or (optional and value == NONE_STRING and str not in args):
            if optional:
                return None
            raise _bad(key, value, hint)
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, key)
            except ValueError as exc:
                errors.append(exc)
        if len(errors) == 1:
            raise errors[0]
        raise _bad(key, value, hint)
    if origin is typing.Literal:
        if any(value == a and type(value) is type(a) for a in args):
            return value
        raise ValueError(f"{key}: expected one of {', '.join(map(repr, args))}, got {value!r}")
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if dataclasses.is_dataclass(value) and isinstance(value, hint):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"config key '{key}': expected a table ({hint.__name__}), got {value!r}{moved_hint(key)}")
        return from_dict(hint, value, key)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _bad(key, value, hint)
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _bad(key, value, hint)
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise _bad(key, value, hint)
        return value
    if hint is str:
        if not isinstance(value, str):
            raise _bad(key, value, hint)
        return value
    if hint is tuple or origin is tuple or hint is list or origin is list:
        if not isinstance(value, (list, tuple)):
            raise _bad(key, value, hint)
        if not args:
            return _tuplify(value) if (hint is tuple or origin is tuple) else list(value)
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            homogeneous = all(a == args[0] for a in args)
            if len(args) != len(value) and not homogeneous:
                raise ValueError(
                    f"config key '{key}': expected {len(args)} entries, got {len(value)}: {value!r}"
                )
        hints = _element_hints(hint, len(value))
        items = [_coerce(v, h, f"{key}[{i}]") for i, (v, h) in enumerate(zip(value, hints))]
        return tuple(items) if origin is tuple else items
    if hint is dict or origin is dict:
        if not isinstance(value, dict):
            raise _bad(key, value, hint)
        return dict(value)
    if isinstance(hint, type):
        if isinstance(value, hint):
            return value
        raise _bad(key, value, hint)
    return _tuplify(value)


def _tuplify(value):
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


def _unknown_key(cls, key: str, path: str) -> ValueError:
    dotted = f"{path}.{key}" if path else key
    names = [f.name for f in _init_fields(cls)]
    close = difflib.get_close_matches(key, names, n=1)
    hint = moved_hint(dotted) or (f" (did you mean '{close[0]}'?)" if close else "")
    return ValueError(f"unknown config key '{dotted}'{hint}; allowed: {', '.join(names)}")


def from_dict(cls: type[T], data: dict[str, Any], path: str = "", base=None) -> T:
    """Build ``cls`` from a plain dict, recursing into nested dataclass fields.

    Keys not given keep the value of ``base`` (default: the default instance ``cls()``), so a partial
    nested table keeps its parent's defaults (``[controller.impedance] mass = ...`` keeps the
    ControllerCfg's stiffness, not WristImpedanceCfg's). ``path`` is the dotted prefix used in error
    messages. Unknown keys, wrong types, derived keys and the dataclass's own ``__post_init__``
    errors raise ``ValueError`` naming the dotted key.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"from_dict: expected a dataclass type, got {cls!r}")
    if not isinstance(data, dict):
        raise ValueError(f"config key '{path or cls.__name__}': expected a table, got {data!r}")
    fields = {f.name: f for f in _init_fields(cls)}
    hints = _hints(cls)
    prefix = f"{path}." if path else ""
    for key, d in _derived_map(cls).items():
        node = data
        for part in key.split("."):
            node = node.get(part, _MISSING) if isinstance(node, dict) else _MISSING
        if node is not _MISSING:
            raise ValueError(derived_message(prefix + key, d, prefix))
    if base is None:
        base = default_instance(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise _unknown_key(cls, key, path)
        dotted = f"{path}.{key}" if path else key
        hint = hints.get(key, Any)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and isinstance(value, dict):
            kwargs[key] = from_dict(hint, value, dotted, base=getattr(base, key, None) if base is not None else None)
        else:
            kwargs[key] = _coerce(value, hint, dotted)
    if base is not None:
        kwargs = {**{n: getattr(base, n) for n in fields if n not in kwargs}, **kwargs}
    missing = [n for n, f in fields.items() if n not in kwargs and _default_of(f) is _MISSING]
    if missing:
        where = f" in '{path}'" if path else ""
        raise ValueError(f"missing config key(s) {', '.join(missing)}{where}")
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{path}.{exc}" if path else str(exc)) from exc


def from_file_dict(cls: type[T], data: dict[str, Any], source: str = "config", warn=None) -> T:
    """``cls`` from a parsed config file: moved to the current schema version first
    (:func:`wamhand_warp.config_migration.migrate`, one warning through ``warn`` listing the migrated
    keys), then refused naming every unknown key at once when there are several."""
    from wamhand_warp import config_migration

    config_migration.migrate(data, source, warn)
    unknown = config_migration.unknown_keys(cls, data)
    if len(unknown) > 1:
        raise ValueError(f"{source}: {len(unknown)} unknown config keys: {', '.join(unknown)} "
                         "(`wamhand config show` lists the keys)")  # fmt: skip
    return from_dict(cls, data)


def loads_toml(cls: type[T], text: str, source: str = "config", warn=None) -> T:
    """Parse TOML text into ``cls`` (an older schema version migrated, see :func:`from_file_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"invalid TOML: {exc}") from exc
    return from_file_dict(cls, data, source, warn)


def load_toml(cls: type[T], path: str | os.PathLike, warn=None) -> T:
    """Read a TOML file into ``cls`` (keys not given keep their defaults; an older schema version
    migrated, see :func:`from_file_dict`)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from exc
    return from_file_dict(cls, data, str(path), warn)


def dumps_config_file(cfg) -> str:
    """The text of a ``config.toml``: the schema version line, then :func:`dumps_toml`."""
    from wamhand_warp.config_migration import header

    return header() + dumps_toml(cfg)


# ---------------------------------------------------------------------------------------- overrides


def parse_value(text: str):
    """A TOML value (``0.5``, ``[0.1, 0.2]``, ``"cpu"``, ``true``); a bare word is taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        stripped = text.strip()
        if stripped and all(c.isalnum() or c in "_-:./" for c in stripped) and not stripped[0].isdigit():
            return stripped  # e.g. sim.device=cuda:0
        raise ValueError(f"cannot parse {text!r} as a TOML value") from None


def get_path(cfg, dotted: str):
    """The value at a dotted path (``scene.object_mass``); unknown keys raise ``ValueError``."""
    obj = cfg
    done = ""
    for part in dotted.split("."):
        if not (dataclasses.is_dataclass(obj) and not isinstance(obj, type)):
            raise ValueError(f"config key '{done}' is not a table; cannot select '{dotted}'")
        if part not in {f.name for f in _init_fields(obj)}:
            raise _unknown_key(type(obj), part, done)
        obj = getattr(obj, part)
        done = f"{done}.{part}" if done else part
    return obj


def replace_path(cfg: T, dotted: str, value, _prefix: str = "") -> T:
    """A copy of ``cfg`` with the field at ``dotted`` set (type-checked), via ``dataclasses.replace``
    at each level so that every ``__post_init__`` on the way re-validates."""
    if not (dataclasses.is_dataclass(cfg) and not isinstance(cfg, type)):
        raise ValueError(f"config key '{_prefix}' is not a table; cannot set '{_prefix}.{dotted}'")
    head, _, rest = dotted.partition(".")
    if not head:
        raise ValueError(f"empty config key in '{_prefix}{dotted}'")
    names = {f.name for f in _init_fields(cfg)}
    if head not in names:
        raise _unknown_key(type(cfg), head, _prefix)
    prefix = f"{_prefix}." if _prefix else ""
    derived = _derived_map(type(cfg))
    for key_, d in derived.items():
        if dotted == key_ or dotted.startswith(key_ + "."):
            raise ValueError(derived_message(prefix + key_, d, prefix))
    key = f"{_prefix}.{head}" if _prefix else head
    if rest:
        new = replace_path(getattr(cfg, head), rest, value, key)
    else:
        new = _coerce(value, _hints(type(cfg)).get(head, Any), key)
    try:
        return dataclasses.replace(cfg, **{head: new})
    except ValueError as exc:
        raise ValueError(f"{_prefix}.{exc}" if _prefix else str(exc)) from exc


def apply_overrides(cfg: T, overrides: typing.Iterable[str]) -> T:
    """Apply ``key=value`` strings (``"scene.object_size=[0.1,0.12,0.1]"``, values as TOML) with :func:`set_values`."""
    pairs = []
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"override {item!r}: expected dotted.key=value")
        pairs.append((key.strip(), parse_value(text)))
    return set_values(cfg, pairs)


def set_values(cfg: T, pairs: typing.Iterable[tuple[str, Any]]) -> T:
    """Set ``(dotted key, value)`` pairs (a later one of a key wins) all at once, validated together, so
    keys that must agree (``scene.object_shape``, ``scene.object_mesh``) come in any order; a new cfg."""
    tree: dict[str, Any] = {}
    for key, value in pairs:
        for i in range(1, len(parts := key.split("."))):  # every prefix a table (named as replace_path names it)
            if not (parts[i - 1] and dataclasses.is_dataclass(get_path(cfg, ".".join(parts[:i])))):
                raise ValueError(f"config key '{'.'.join(parts[:i])}' is not a table; cannot set '{key}'")
        node = tree
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return from_dict(type(cfg), tree, base=cfg) if tree else cfg


# ------------------------------------------------------------------------------------------ describe


_UNIT = re.compile(r"\[([^\]\[]{1,24})\]")
_RANGE = re.compile(r"(?:(?:>=|<=|>|<|!=)\s*-?[0-9.]+(?:e-?[0-9]+)?(?:\s*(?:s|Hz|N|m|kg|rad))?|in \[[^\]]+\]|in \([^)]+\))")


def describe(cls, prefix: str = "", _default=_MISSING, _omit: frozenset[str] = frozenset()) -> list[dict[str, str]]:
    """Every user key of a config tree: ``{"key", "type", "default", "unit", "allowed", "doc"}`` per leaf
    field, nested dataclasses flattened to dotted keys. ``default`` is the value of the default
    instance ``cls()`` (a nested table's default is its parent's, e.g. ControllerCfg's impedance gains,
    not WristImpedanceCfg's), so it is what a default run uses. Unit and range come from the field's
    :class:`Bounds` (else from its docstring), choices from its ``Literal``; derived keys
    (``DERIVED_KEYS``) are left out (:func:`derived_keys` lists them)."""
    rows: list[dict[str, str]] = []
    docs = field_docs(cls)
    hints = _hints(cls)
    bounds = field_bounds(cls)
    inst = default_instance(cls) if _default is _MISSING else _default
    omit = set(_omit) | set(_derived_map(cls))
    for f in _init_fields(cls):
        if f.name in omit:
            continue
        key = f"{prefix}{f.name}"
        hint = hints.get(f.name, Any)
        default = getattr(inst, f.name) if inst is not None else _default_of(f)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            sub = frozenset(k.split(".", 1)[1] for k in omit if k.startswith(f.name + "."))
            rows.extend(describe(hint, key + ".", default if default is not _MISSING else None, sub))
            continue
        doc = docs.get(f.name, "")
        b = bounds.get(f.name)
        choices = literal_choices(hint)
        if b is not None and b.unit:
            unit = b.unit
        else:
            unit = next((u for u in _UNIT.findall(doc) if not u.replace(".", "").replace(",", "").strip(" -0123456789e")
                         == "" or any(c.isalpha() for c in u)), "")  # fmt: skip
        pattern = field_meta(cls, Pattern).get(f.name)
        if choices is not None:
            allowed = " | ".join(map(str, choices))
        elif hint is bool:
            allowed = "true | false"
        elif pattern is not None:
            allowed = pattern.text
        elif b is not None:
            allowed = b.allowed() or ("finite" if b.finite else "")
        else:
            allowed = "; ".join(m.strip().rstrip(".") for m in _RANGE.findall(doc))
        if default is _MISSING:
            shown = "(required)"
        elif dataclasses.is_dataclass(default) and not isinstance(default, type):
            shown = "(table)"
        else:
            shown = "none" if default is None else json.dumps(_plain(default, hint))
        rows.append({"key": key, "type": _type_name(hint), "default": shown, "unit": unit, "allowed": allowed,
                     "doc": doc})  # fmt: skip
        if (elem := table_array_element(hint)) is not None:  # [[key]] tables: each entry's keys, as key[].name
            rows.extend(describe(elem, key + "[].", None))
    return rows
