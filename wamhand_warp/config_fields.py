"""The declarations of config fields and the one validator that reads them (see :mod:`wamhand_warp.config`).

- :class:`Bounds` (unit and physical range), :class:`Pattern` (an open set of strings), on the field's
  type as ``Annotated`` metadata; a closed set is a ``Literal``.
- :func:`check_fields`: the generic validator, the first line of every config ``__post_init__``.
- :class:`Derived` and ``DERIVED_KEYS``: keys of a config tree that another key sets.
- :func:`field_docs`: the docstring under each field (what ``config show`` prints as its meaning);
  :func:`table_array_element`: the entry class of a ``[[table]]`` array field.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from typing import Any

_MISSING = dataclasses.MISSING


def _init_fields(cls_or_obj) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls_or_obj) if f.init]


def _default_of(f: dataclasses.Field):
    if f.default is not _MISSING:
        return f.default
    if f.default_factory is not _MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return _MISSING


_HINT_CACHE: dict[type, dict[str, Any]] = {}


def _hints(cls) -> dict[str, Any]:
    if cls not in _HINT_CACHE:
        try:
            _HINT_CACHE[cls] = typing.get_type_hints(cls)
        except Exception:  # unresolvable forward references: fall back to no checks
            _HINT_CACHE[cls] = {f.name: Any for f in dataclasses.fields(cls)}
    return _HINT_CACHE[cls]


# ------------------------------------------------------------------------------------ declarations


def _fmt_num(v: float) -> str:
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 2**20:
        k = v.bit_length() - 1
        return f"2**{k}" if v == 2**k else f"{v}"
    return f"{v:g}"


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Unit and physical range of a config field, declared on its type:
    ``Annotated[float, Bounds(ge=0.0, le=0.6, unit="rad")]``.

    ``ge``/``gt``/``le``/``lt`` bound every number of the value (each element of a tuple, nested
    tuples included); numbers must be finite unless ``finite=False``; ``None`` (an optional field) is
    always allowed. An ``int`` field's bounds are its type's range, e.g. ``lt=2**31`` for a seed that
    the noise kernels take as an int32."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    unit: str = ""
    finite: bool = True

    def allowed(self) -> str:
        """The range as text: ``> 0 and <= 20`` (``''`` when unbounded)."""
        lo = f">= {_fmt_num(self.ge)}" if self.ge is not None else (f"> {_fmt_num(self.gt)}" if self.gt is not None else "")
        hi = f"<= {_fmt_num(self.le)}" if self.le is not None else (f"< {_fmt_num(self.lt)}" if self.lt is not None else "")
        return " and ".join(p for p in (lo, hi) if p)

    def ok(self, v: float) -> bool:
        if self.finite and not math.isfinite(v):
            return False
        if math.isnan(v):
            return False
        return not ((self.ge is not None and not v >= self.ge) or (self.gt is not None and not v > self.gt)
                    or (self.le is not None and not v <= self.le) or (self.lt is not None and not v < self.lt))  # fmt: skip

    def expected(self, integer: bool = False) -> str:
        what = "an integer" if integer else ("a finite number" if self.finite else "a number")
        rng = self.allowed()
        unit = f" {self.unit}" if self.unit and self.unit != "-" else ""
        return f"{what} {rng}{unit}" if rng else f"{what}{unit}"


@dataclasses.dataclass(frozen=True)
class Pattern:
    """An open set of strings, declared on the type: ``Annotated[str, Pattern(r"cpu|cuda(:[0-9]+)?",
    "cpu | cuda | cuda:N")]``; the value must match ``regex`` in full; ``text`` is what ``config show``
    lists as its choices."""

    regex: str
    text: str

    def check(self, name: str, value) -> None:
        if not isinstance(value, str) or re.fullmatch(self.regex, value) is None:
            raise ValueError(f"{name}: expected {self.text}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class Derived:
    """A key of a config tree that another key sets (see ``DERIVED_KEYS``): ``source`` is the dotted key
    (relative to the declaring dataclass) to set instead, or None when the value is fixed; ``by``
    says who sets it; ``note`` why (for ``config show``)."""

    source: str | None
    by: str
    note: str = ""


def _derived_map(cls) -> dict[str, Derived]:
    return dict(getattr(cls, "DERIVED_KEYS", None) or {})


def derived_message(key: str, d: Derived, prefix: str = "") -> str:
    """The one line that refuses setting derived key ``key`` (dotted from the root)."""
    if d.source is None:
        note = f" ({d.note})" if d.note else ""
        return f"{key} is fixed by {d.by}{note}; it is not a configuration key"
    return f"{key} is set by {d.by} from {prefix}{d.source}; set that instead"


def derived_keys(cls, prefix: str = "") -> dict[str, str]:
    """Every derived key of a config tree (dotted from the root) -> the line that refuses it."""
    out = {f"{prefix}{k}": derived_message(f"{prefix}{k}", d, prefix) for k, d in _derived_map(cls).items()}
    hints = _hints(cls)
    for f in _init_fields(cls):
        hint = hints.get(f.name, Any)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            out.update(derived_keys(hint, f"{prefix}{f.name}."))
    return out


_META_CACHE: dict[tuple[type, type], dict[str, Any]] = {}


def field_meta(cls, kind: type) -> dict[str, Any]:
    """The metadata of class ``kind`` (:class:`Bounds`, :class:`Pattern`) declared on each field of
    ``cls`` (``Annotated``; fields without one are absent)."""
    if (cls, kind) not in _META_CACHE:
        out: dict[str, Any] = {}
        try:
            hints = typing.get_type_hints(cls, include_extras=True)
        except (NameError, TypeError):  # pragma: no cover - unresolvable forward references
            hints = {}
        for name, hint in hints.items():
            for meta in _annotated_metadata(hint):
                if isinstance(meta, kind):
                    out[name] = meta
        _META_CACHE[(cls, kind)] = out
    return _META_CACHE[(cls, kind)]


def field_bounds(cls) -> dict[str, Bounds]:
    """The :class:`Bounds` declared on each field of ``cls``."""
    return field_meta(cls, Bounds)


def _annotated_metadata(hint) -> tuple:
    if typing.get_origin(hint) is typing.Annotated:
        return tuple(hint.__metadata__)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return tuple(m for a in typing.get_args(hint) for m in _annotated_metadata(a))
    return ()


def literal_choices(hint) -> tuple | None:
    """The choices of a ``Literal`` hint (also inside ``Optional``), else None."""
    if typing.get_origin(hint) is typing.Literal:
        return typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        for a in typing.get_args(hint):
            got = literal_choices(a)
            if got is not None:
                return got
    return None


def _fixed_length(hint) -> int | None:
    """n for ``tuple[X, X, X]`` (also inside Optional), None for ``tuple[X, ...]`` and the rest."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        lengths = {_fixed_length(a) for a in typing.get_args(hint) if a is not type(None)}
        return lengths.pop() if len(lengths) == 1 else None
    if origin is tuple:
        args = typing.get_args(hint)
        if args and not (len(args) == 2 and args[1] is Ellipsis):
            return len(args)
    return None


def _is_int_hint(hint) -> bool:
    if hint is int:
        return True
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return int in typing.get_args(hint) and float not in typing.get_args(hint)
    return False


def _check_numbers(name: str, value, b: Bounds, integer: bool) -> None:
    if isinstance(value, (tuple, list)) or (hasattr(value, "shape") and hasattr(value, "tolist") and getattr(value, "ndim", 0) > 0):
        for i, v in enumerate(list(value)):
            _check_numbers(f"{name}[{i}]", v, b, integer)
        return
    if hasattr(value, "item") and not isinstance(value, (int, float)):  # numpy scalar
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        raise ValueError(f"{name}: expected {b.expected(integer)}, got {value!r}")
    if not b.ok(value):
        raise ValueError(f"{name}: expected {b.expected(integer)}, got {value!r}")


_DEFAULTS: dict[type, Any] = {}
_BUILDING: set[type] = set()


def default_instance(cls):
    """``cls()`` (cached), or None when a field has no default."""
    if cls in _DEFAULTS:
        return _DEFAULTS[cls]
    if cls in _BUILDING:
        return None
    _BUILDING.add(cls)
    try:
        inst = cls()
    except TypeError:
        inst = None
    finally:
        _BUILDING.discard(cls)
    _DEFAULTS[cls] = inst
    return inst


def check_fields(obj) -> None:
    """The generic validator: raise ``ValueError`` (one line: field, value, what is allowed) for the
    first field of the dataclass ``obj`` that breaks its declaration: a ``Literal`` choice, a fixed
    tuple length, the :class:`Bounds` of every number. Then refuse a derived key (``DERIVED_KEYS``)
    holding anything but its default. Call it first in ``__post_init__``; cross-field checks follow."""
    cls = type(obj)
    hints = _hints(cls)
    bounds = field_bounds(cls)
    for f in _init_fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue
        hint = hints.get(f.name, Any)
        choices = literal_choices(hint)
        if choices is not None:
            if not any(value == c and type(value) is type(c) for c in choices):
                raise ValueError(f"{f.name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
            continue
        pattern = field_meta(cls, Pattern).get(f.name)
        if pattern is not None:
            pattern.check(f.name, value)
            continue
        n = _fixed_length(hint)
        if n is not None and isinstance(value, (tuple, list)) and len(value) != n:
            raise ValueError(f"{f.name}: expected length {n}, got {len(value)}: {tuple(value)!r}")
        b = bounds.get(f.name)
        if b is not None:
            _check_numbers(f.name, value, b, _is_int_hint(hint))
    derived = _derived_map(cls)
    if derived and cls not in _BUILDING:
        default = default_instance(cls)
        if default is not None:
            for key, d in derived.items():
                if _get(obj, key) != _get(default, key):
                    raise ValueError(derived_message(key, d))


def _get(obj, dotted: str):
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def table_array_element(hint):
    """The dataclass of a table-array field (``tuple[Cls, ...]``, optionally ``| None``), else None."""
    args = [a for a in typing.get_args(hint) if a is not type(None)] if typing.get_origin(hint) in (typing.Union, types.UnionType) else [hint]
    for a in args:
        inner = typing.get_args(a) if typing.get_origin(a) is tuple else ()
        if len(inner) == 2 and inner[1] is Ellipsis and dataclasses.is_dataclass(inner[0]):
            return inner[0]
    return None


def field_docs(cls) -> dict[str, str]:
    """The docstring under each field of a dataclass (read from its source; '' where none)."""
    if cls not in _DOC_CACHE:
        _DOC_CACHE[cls] = _field_docs(cls)
    return dict(_DOC_CACHE[cls])


_DOC_CACHE: dict[type, dict[str, str]] = {}


def _field_docs(cls) -> dict[str, str]:
    import ast
    import inspect
    import textwrap

    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:] + [None]):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                doc = ""
                if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                    doc = " ".join(nxt.value.value.split())
                out[node.target.id] = doc
    return out
