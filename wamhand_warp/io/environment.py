"""The environment variables wamhand reads, each checked before a command does anything.

:data:`VARIABLES` lists every one (a test checks that the code and the README name no other): what it
accepts and how its value is checked. :func:`check_environment` refuses a bad value in one line naming
the variable, its value and what it accepts; an empty ``WARP_CACHE_PATH`` / ``WAMHAND_CACHE`` (Warp
would compile its kernels into the working folder) is named with what happens instead: the default
cache is used (:func:`wamhand_warp.io.limits.ensure_caches` then checks that it is writable).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable

_ONOFF = ("0", "1", "on", "off", "yes", "no", "true", "false")


def _int_ge1(v: str) -> bool:
    return re.fullmatch(r"\s*\+?\d+\s*", v) is not None and int(v) >= 1


def _positive(v: str) -> bool:
    try:
        x = float(v)
    except ValueError:
        return False
    return x > 0 and x != float("inf")


def _phase_hook(v: str) -> bool:
    at, _, sig = v.partition(":")
    return bool(at) and sig in ("", "SIGINT", "SIGTERM", "SIGSTOP")


def _fault_hook(v: str) -> bool:
    at, _, code = v.rpartition(":")
    return bool(at) and code in ("ENOSPC", "EIO")


#: name -> (what it accepts, check of a non-empty value). An empty value is the same as unset.
VARIABLES: dict[str, tuple[str, Callable[[str], bool]]] = {
    "WAMHAND_THREADS": ("an integer >= 1 (physics threads of the mujoco_c engine; unset: one per core)", _int_ge1),
    "WAMHAND_STEP_TIMEOUT": ("a number of seconds > 0 (the longest one physics step may take)", _positive),
    "WAMHAND_NATIVE": (f"one of {', '.join(_ONOFF)} (off: never build or load the native engine)",
                       lambda v: v.strip().lower() in _ONOFF),  # fmt: skip
    "WAMHAND_STARTUP_CACHE": (f"one of {', '.join(_ONOFF)} (0/off: build every scene from source)",
                              lambda v: v.strip().lower() in _ONOFF),  # fmt: skip
    "WAMHAND_OUTPUTS_AHEAD": ("0 or 1 (unset: decided by the free cores)", lambda v: v in ("0", "1")),
    "WAMHAND_FIGURES_INLINE": ("0 or 1 (1: figures drawn in this process)", lambda v: v in ("0", "1")),
    "WAMHAND_TIMING": ("0 or 1 (1: a timing line per phase on stderr)", lambda v: v in ("0", "1")),
    "WAMHAND_CACHE": ("a writable folder (the native engine's cache)", lambda v: True),
    "WARP_CACHE_PATH": ("a writable folder (Warp's kernel cache)", lambda v: True),
    "WAMHAND_TEST_SIGNAL_AT": ("<phase>[:SIGINT|SIGTERM|SIGSTOP] (a test hook)", _phase_hook),
    "WAMHAND_TEST_FAULT_AT": ("<phase>:ENOSPC|EIO or write<N>:ENOSPC|EIO (a test hook)", _fault_hook),
    "WAMHAND_TEST_WRITES_LOG": ("a file path (a test hook)", lambda v: True),
}

#: The caches whose empty value is replaced by the default (Warp reads "" as the working folder).
_CACHES = {"WARP_CACHE_PATH": "warp", "WAMHAND_CACHE": "wamhand_warp"}


def check_environment(warn: Callable[[str], None] | None = None, environ=None) -> list[str]:
    """Check every variable of :data:`VARIABLES` that is set; raise ``ValueError`` naming each bad one
    (one line), and ``warn`` (returned too) for an empty cache path replaced by the default."""
    env = os.environ if environ is None else environ
    bad = []
    for name, (accepts, ok) in VARIABLES.items():
        value = env.get(name)
        if value is None or value == "" or name in _CACHES:
            continue
        if not ok(value):
            bad.append(f"{name}={value!r}: expected {accepts}")
    if bad:
        raise ValueError("environment: " + "; ".join(bad))
    said = []
    for name, sub in _CACHES.items():
        value = env.get(name)
        if value is not None and value.strip() == "":
            home = env.get("HOME") or ""
            xdg = env.get("XDG_CACHE_HOME") or (os.path.join(home, ".cache") if home else "")
            default = os.path.join(xdg, sub) if xdg else ""
            if default:
                env[name] = default
                line = (f"{name} is empty (Warp would compile into the working folder): using {default} instead; "
                        f"unset it or set it to a folder")  # fmt: skip
            else:
                del env[name]
                line = f"{name} is empty and there is no HOME: a cache in the temp folder is used instead"
            said.append(line)
            if warn is not None:
                warn(line)
    return said


__all__ = ["VARIABLES", "check_environment"]
