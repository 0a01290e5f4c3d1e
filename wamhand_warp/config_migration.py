"""Config schema versions, and the keys renamed or removed between them.

``config.toml`` carries ``schema_version``; a file without it is version 0 (written before the task
config was nested). Loading an older file maps its renamed keys to their new places with one warning
that lists them all; a key with no equivalent is refused, every such key named at once.

Whoever renames or removes a user key adds it here, with the version it changed in (and raises
:data:`SCHEMA_VERSION`). A whole table may be renamed too (``"scenario.motion": "motion"``). The
functions below only move keys of plain dicts; :func:`wamhand_warp.config.loads_toml` and
:func:`~wamhand_warp.config.load_toml` call :func:`migrate` on every file they read.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: The version this package writes.
SCHEMA_VERSION = 1

#: Per version step ``v -> v + 1``: old dotted key -> new dotted key, applied in this order (a key that
#: becomes a table, ``scenario.person`` -> ``scenario.person.model``, moves before the keys that go into it).
RENAMED_KEYS: dict[int, dict[str, str]] = {
    # 0 -> 1: the case study's scenario nested into grasp, handover, motion, table, person, push, randomize
    0: {
        "scenario.person": "scenario.person.model",
        "scenario.randomize": "scenario.randomize.enabled",
        "scenario.grasp_end": "scenario.grasp.end",
        "scenario.desired_normal_forces": "scenario.grasp.desired_normal_forces",
        "scenario.spread": "scenario.grasp.spread",
        "scenario.closing": "scenario.grasp.closing",
        "scenario.closing_gap": "scenario.grasp.closing_gap",
        "scenario.closing_start": "scenario.grasp.closing_start",
        "scenario.closing_rate": "scenario.grasp.closing_rate",
        "scenario.handover_release": "scenario.handover.release",
        "scenario.handover_stiffness": "scenario.handover.stiffness",
        "scenario.trajectory_start": "scenario.motion.start",
        "scenario.trajectory_end": "scenario.motion.end",
        "scenario.displacement": "scenario.motion.displacement",
        "scenario.initial_object_yaw": "scenario.motion.initial_yaw",
        "scenario.rotation_end": "scenario.motion.rotation_end",
        "scenario.wrist_selection": "scenario.motion.wrist_selection",
        "scenario.table_contact_time": "scenario.table.contact_time",
        "scenario.table_height": "scenario.table.height",
        "scenario.table_tilt": "scenario.table.tilt",
        "scenario.person_stiffness": "scenario.person.stiffness",
        "scenario.person_damping": "scenario.person.damping",
        "scenario.person_excursion": "scenario.person.excursion",
        "scenario.handle_point": "scenario.person.handle_point",
        "scenario.push_enabled": "scenario.push.enabled",
        "scenario.pushes": "scenario.push.pulses",
        "scenario.push_seed": "scenario.push.seed",
        "scenario.push_count": "scenario.push.count",
        "scenario.push_window": "scenario.push.window",
        "scenario.push_duration_range": "scenario.push.duration_range",
        "scenario.push_force_range": "scenario.push.force_range",
        "scenario.push_axis_scale": "scenario.push.axis_scale",
        "scenario.push_direction_jitter": "scenario.push.direction_jitter",
        "scenario.push_shape": "scenario.push.shape",
        "scenario.push_amplitude_scale": "scenario.push.amplitude_scale",
        "scenario.push_yaw": "scenario.push.yaw",
        "scenario.randomize_nominal_first": "scenario.randomize.nominal_first",
        "scenario.object_mass_scale_range": "scenario.randomize.object_mass_scale_range",
        "scenario.friction_scale_range": "scenario.randomize.friction_scale_range",
        "scenario.push_amplitude_scale_range": "scenario.randomize.push_amplitude_scale_range",
        "scenario.push_yaw_range": "scenario.randomize.push_yaw_range",
        "scenario.object_yaw_offset_range": "scenario.randomize.object_yaw_offset_range",
    },
}

#: Per version step: dotted key -> why it has no equivalent (refused, with this reason).
REMOVED_KEYS: dict[int, dict[str, str]] = {}

#: The key of the version in a config file (top level).
VERSION_KEY = "schema_version"

_MISSING = object()


def renamed_to(dotted: str) -> str | None:
    """The current name of a key renamed in some version step (None when it was not renamed), for the
    hint of an unknown key given in a ``--set`` or a current-version file."""
    current = None
    for step in sorted(RENAMED_KEYS):
        new = RENAMED_KEYS[step].get(current or dotted)
        if new is not None:
            current = new
    return current


def moved_hint(dotted: str) -> str:
    """`` (now 'new.name')`` for a key of an older version given where the current one is expected (a
    ``--set``, a current-version file); empty when it was not renamed."""
    new = renamed_to(dotted)
    return f" (renamed in schema version {SCHEMA_VERSION}: now '{new}')" if new else ""


def header() -> str:
    """The first line of every config file this package writes."""
    return f"{VERSION_KEY} = {SCHEMA_VERSION}\n"


def _pop(data: dict, dotted: str):
    """Remove and return the value at ``dotted`` (``_MISSING`` when absent); empty tables left behind are
    removed too."""
    head, _, rest = dotted.partition(".")
    if head not in data:
        return _MISSING
    if not rest:
        return data.pop(head)
    node = data[head]
    if not isinstance(node, dict):
        return _MISSING
    value = _pop(node, rest)
    if value is not _MISSING and not node:
        del data[head]
    return value


def _has(data: dict, dotted: str) -> bool:
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _put(data: dict, dotted: str, value) -> None:
    head, _, rest = dotted.partition(".")
    if not rest:
        if isinstance(value, dict) and isinstance(data.get(head), dict):
            for k, v in value.items():  # a renamed table merges into a table the file has at its new place
                _put(data[head], k, v)
        else:
            data[head] = value
        return
    node = data.setdefault(head, {})
    if not isinstance(node, dict):
        raise ValueError(f"config key '{head}': expected a table to hold '{rest}', got {node!r}")
    _put(node, rest, value)


def file_version(data: dict, source: str = "config") -> int:
    """The schema version a config dict declares (0 when it has none); a version this package cannot
    read (newer, negative, not an integer) is refused naming it."""
    version = data.get(VERSION_KEY, 0)
    if isinstance(version, bool) or not isinstance(version, int) or not 0 <= version <= SCHEMA_VERSION:
        raise ValueError(f"{source}: {VERSION_KEY} = {version!r}: this wamhand reads versions 0 to {SCHEMA_VERSION} "
                         "(a newer file needs a newer wamhand)")  # fmt: skip
    return version


def migrate(data: dict, source: str = "config", warn: Callable[[str], None] | None = None) -> dict:
    """``data`` (a parsed config file) moved to :data:`SCHEMA_VERSION`, in place, and returned without its
    ``schema_version`` key.

    Every step from the file's version up applies its renames (a key renamed twice ends at its last
    name); ``warn`` (default: :func:`warnings.warn`) gets one line listing every migrated key, ``old ->
    new``. Keys removed in a step, and a key given under both its old and its new name, are refused in
    one ``ValueError`` naming them all."""
    version = file_version(data, source)
    data.pop(VERSION_KEY, None)
    moved: dict[str, str] = {}  # current name -> name in the file
    refused: list[str] = []
    for step in range(version, SCHEMA_VERSION):
        for key, why in REMOVED_KEYS.get(step, {}).items():
            if _has(data, key):
                refused.append(f"'{moved.get(key, key)}' ({why})")
        for old, new in RENAMED_KEYS.get(step, {}).items():
            value = _pop(data, old)
            if value is _MISSING:
                continue
            if isinstance(value, dict) and new.startswith(old + "."):  # already the table the key became
                _put(data, old, value)
                continue
            if _has(data, new) and not isinstance(value, dict):
                refused.append(f"'{moved.get(old, old)}' and '{new}' both given (the first is the old name of the second)")
                continue
            _put(data, new, value)
            moved[new] = moved.pop(old, old)
    if refused:
        raise ValueError(f"{source}: version {version} key(s) with no equivalent in version {SCHEMA_VERSION}: "
                         + "; ".join(refused))  # fmt: skip
    if moved:
        line = (f"{source}: a version {version} config, read as version {SCHEMA_VERSION}; migrated "
                f"{len(moved)} key(s): " + ", ".join(f"{o} -> {n}" for n, o in moved.items())
                + f" (write `{VERSION_KEY} = {SCHEMA_VERSION}` and the new names to silence this)")  # fmt: skip
        if warn is None:
            import warnings

            warnings.warn(line, ConfigMigrationWarning, stacklevel=3)
        else:
            warn(line)
    return data


def unknown_keys(cls, data: dict, path: str = "") -> list[str]:
    """Every dotted key of ``data`` that the dataclass tree ``cls`` does not have (all of them, so that a
    file with several stale keys is refused once, naming each)."""
    import dataclasses

    from wamhand_warp.config_fields import _hints, _init_fields

    names = {f.name for f in _init_fields(cls)}
    hints = _hints(cls)
    out: list[str] = []
    for key, value in data.items():
        dotted = f"{path}.{key}" if path else key
        if key not in names:
            out.append(dotted)
            continue
        hint = hints.get(key)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and isinstance(value, dict):
            out.extend(unknown_keys(hint, value, dotted))
    return out


class ConfigMigrationWarning(UserWarning):
    """An older config file was read with its renamed keys moved to their new names."""


__all__ = ["REMOVED_KEYS", "RENAMED_KEYS", "SCHEMA_VERSION", "ConfigMigrationWarning", "header", "migrate", "moved_hint", "renamed_to", "unknown_keys"]
