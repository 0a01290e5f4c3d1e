"""Config schema versions, and the keys renamed or removed between them.

``config.toml`` carries ``schema_version``; a file without it is version 0 (written before the task
config was nested). Loading an older file maps its renamed keys to their new places with one warning
that lists them all; a key with no equivalent is refused, every such key named at once.

Whoever renames or removes a user key adds it here, with the version it changed in.
"""

from __future__ import annotations

#: The version this package writes.
SCHEMA_VERSION = 0

#: Per version step ``v -> v + 1``: old dotted key -> new dotted key.
RENAMED_KEYS: dict[int, dict[str, str]] = {}

#: Per version step: dotted key -> why it has no equivalent (refused, with this reason).
REMOVED_KEYS: dict[int, dict[str, str]] = {}
