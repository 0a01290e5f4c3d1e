"""What a sweep may vary: a task's parameter catalogue (its short aliases and every dotted key of its config).

The task layer installs the catalogue of the task being swept (:func:`use`); the spec resolves names
through it (:func:`active`). A name is either an alias (``friction``: the task's
:class:`~wamhand_warp.sweep.spec.SweepParam` with its range and how it applies) or any dotted key of
the task's config whose value is a number, a boolean, a string of a ``Literal`` or a tuple of numbers
(``controller.h_comp_mode``, ``scene.object_size``): its range, unit and choices come from the
field's ``Bounds`` / ``Literal``, and a value is checked by building the config with it (the field's
own one-line error). Whether a key varies per world (one batch) or per build (one build per distinct
value) is the task's rule (its descriptor's ``world_param``).
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from wamhand_warp import config
from wamhand_warp.config_fields import _fixed_length

@dataclass(frozen=True)
class SweepParam:
    """A sweepable parameter: where it goes, how, and its allowed range."""

    name: str
    paths: tuple[str, ...]
    """Dotted keys of the task's config the value goes to."""
    low: float
    high: float
    unit: str
    doc: str
    apply: Literal["set", "scale", "force3", "torque3"] = "set"
    """"set": the value replaces the field; "scale": the field (number or nested tuple) is multiplied
    by the value; "force3": a 6-vector gets (v, v, v, 0, 0, 0); "torque3": (0, 0, 0, v, v, v)."""
    kind: Literal["number", "integer", "bool", "choice", "tuple"] = "number"
    """What a value is: a number in [low, high] (an integer), a boolean, one of ``choices`` (a
    ``Literal``), a tuple of ``length`` numbers each in [low, high]."""
    choices: tuple = ()
    length: int = 0

    @property
    def numeric(self) -> bool:
        return self.kind in ("number", "integer")


#: The catalogue the spec resolves names through (:func:`use`).
_ACTIVE: list = []


def _leaf(cls, dotted: str):
    """(hint, Bounds or None, doc) of the leaf field at ``dotted`` of the dataclass tree ``cls``;
    ``ValueError`` naming the key for an unknown one or a table."""
    import dataclasses

    node, parts = cls, dotted.split(".")
    for i, part in enumerate(parts):
        hints = config._hints(node)
        if part not in hints or part in config._derived_map(node):
            raise ValueError(f"unknown sweep key {dotted!r} (no key {'.'.join(parts[: i + 1])!r}); "
                             "see `wamhand sweep params`")  # fmt: skip
        hint = hints[part]
        if i < len(parts) - 1:
            if not (isinstance(hint, type) and dataclasses.is_dataclass(hint)):
                raise ValueError(f"unknown sweep key {dotted!r} ({'.'.join(parts[: i + 1])} is not a table)")
            node = hint
            continue
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            raise ValueError(f"sweep key {dotted!r} is a table; give one of its keys (see `wamhand sweep params`)")
        return hint, config.field_bounds(node).get(part), config.field_docs(node).get(part, "")
    raise ValueError(f"unknown sweep key {dotted!r}")


def _base(hint):
    """The hint without Annotated / Optional."""
    if typing.get_origin(hint) is typing.Annotated:
        hint = typing.get_args(hint)[0]
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return _base(args[0])
    return hint


def key_param(cls, dotted: str):
    """The :class:`~wamhand_warp.sweep.spec.SweepParam` of a dotted config key (kind, range, unit,
    choices from the field's type); ``ValueError`` for a key whose values cannot be swept."""
    hint, b, doc = _leaf(cls, dotted)
    doc = " ".join(doc.split())[:120]
    unit = b.unit if b is not None and b.unit else ""
    lo = -math.inf if b is None else (b.ge if b.ge is not None else (b.gt if b.gt is not None else -math.inf))
    hi = math.inf if b is None else (b.le if b.le is not None else (b.lt if b.lt is not None else math.inf))
    choices = config.literal_choices(hint)
    base = _base(hint)
    if choices is not None:
        return SweepParam(dotted, (dotted,), lo, hi, unit, doc, kind="choice", choices=tuple(choices))
    if base is bool:
        return SweepParam(dotted, (dotted,), lo, hi, unit, doc, kind="bool", choices=(False, True))
    if config._is_int_hint(base):
        return SweepParam(dotted, (dotted,), lo, hi, unit, doc, kind="integer")
    if base is float:
        return SweepParam(dotted, (dotted,), lo, hi, unit, doc)
    n = _fixed_length(hint)
    if n is not None:
        return SweepParam(dotted, (dotted,), lo, hi, unit, doc, kind="tuple", length=n)
    raise ValueError(f"sweep key {dotted!r}: its values ({getattr(base, '__name__', base)}) cannot be swept "
                     "(numbers, booleans, strings of a Literal and tuples of numbers can)")  # fmt: skip


class ParamCatalogue:
    """A task's sweepable parameters: ``aliases`` (name -> SweepParam) and every key of ``config_cls``;
    ``world_param(path)`` (the task's rule) says per world (a name or None) or per build (ValueError)."""

    def __init__(self, *, task: str, config_cls, aliases: Mapping[str, Any], world_param: Callable[[str], Any]):
        """``config_cls``: the class, or a zero-argument callable giving it (resolved on first use: the
        short names resolve without importing the task's config)."""
        self.task, self.aliases, self._world_param = task, dict(aliases), world_param
        self._config_cls = config_cls
        self._default = None

    @property
    def config_cls(self):
        import dataclasses

        if not (isinstance(self._config_cls, type) and dataclasses.is_dataclass(self._config_cls)):
            self._config_cls = self._config_cls()
        return self._config_cls

    def get(self, name: str):
        if name in self.aliases:
            return self.aliases[name]
        if "." not in name:
            raise ValueError(f"unknown sweep parameter {name!r}; allowed: {self.alias_help()}, or any dotted "
                             f"config key of the task {self.task!r} (`wamhand sweep params`)")  # fmt: skip
        return key_param(self.config_cls, name)

    def alias_help(self) -> str:
        return ", ".join(f"{p.name} [{p.low:g}, {p.high:g}] {p.unit}" for p in self.aliases.values())

    def per_world(self, param) -> bool:
        """Whether every path of ``param`` can vary between the worlds of one batch."""
        try:
            for path in param.paths:
                self._world_param(path)
        except ValueError:
            return False
        return True

    def check_value(self, param, value) -> None:
        """Refuse a value the config refuses (the field's own one-line error, prefixed by the name)."""
        if self._default is None:
            self._default = self.config_cls()
        try:
            config.replace_path(self._default, param.paths[0], value)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{param.name}: value {value!r} refused: {' '.join(str(exc).split())}") from None

    def keys(self) -> list:
        """Every sweepable key of the config (aliases first), as SweepParams."""
        out = list(self.aliases.values())
        for row in config.describe(self.config_cls):
            try:
                out.append(key_param(self.config_cls, row["key"]))
            except ValueError:
                continue
        return out


def use(catalogue: ParamCatalogue) -> ParamCatalogue:
    """Make ``catalogue`` the one the spec resolves names through (the task layer calls this)."""
    _ACTIVE[:] = [catalogue]
    return catalogue


def active() -> ParamCatalogue:
    if not _ACTIVE:
        raise ValueError("sweep: no task's parameters are in use (wamhand_warp.tasks.registry.use_task(name) sets them)")
    return _ACTIVE[0]


__all__ = ["ParamCatalogue", "SweepParam", "active", "key_param", "use"]
