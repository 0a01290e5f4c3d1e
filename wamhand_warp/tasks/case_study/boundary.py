"""The case study's analytic held/not-held boundary for ``wamhand sweep report``'s map.

Static hold by friction: the pads' tangential forces carry the object's weight only if
``mu (f_1 + f_2 + f_thumb) >= m g`` (Coulomb at each contact, the best split among the pads; the
desired normal forces as the actual ones). It is a necessary condition with no motion, person or
torsion load, so the simulated boundary lies on its safe side; it links ``friction``, ``object_mass``
and ``internal_force`` (the factor on the desired normal forces), each other one at its base value.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wamhand_warp import config as cfgmod
from wamhand_warp.sweep.spec import REGISTRY

G = 9.81
_KEYS = ("friction", "object_mass", "internal_force")


def _base_values(base) -> dict[str, float]:
    forces = cfgmod.get_path(base, REGISTRY["internal_force"].paths[0])
    return {"friction": float(cfgmod.get_path(base, REGISTRY["friction"].paths[0])),
            "object_mass": float(cfgmod.get_path(base, REGISTRY["object_mass"].paths[0])),
            "internal_force": 1.0, "force_sum": float(np.sum(forces))}  # fmt: skip


def static_friction_boundary(base, a: str, b: str, xs: np.ndarray) -> dict[str, Any] | None:
    """Parameter ``b`` on the boundary ``mu k F = m g`` at the values ``xs`` of ``a`` (the third of
    friction / object_mass / internal_force at its base value); None for any other pair."""
    if a not in _KEYS or b not in _KEYS or a == b:
        return None
    v = _base_values(base)
    f0 = v.pop("force_sum")
    xs = np.asarray(xs, dtype=np.float64)
    vals = {k: np.full_like(xs, v[k]) for k in _KEYS}
    vals[a] = xs
    with np.errstate(divide="ignore", invalid="ignore"):
        if b == "object_mass":
            y = vals["friction"] * vals["internal_force"] * f0 / G
        elif b == "friction":
            y = vals["object_mass"] * G / (vals["internal_force"] * f0)
        else:
            y = vals["object_mass"] * G / (vals["friction"] * f0)
    return {"label": f"static friction limit mu k F = m g (F = {f0:g} N; necessary, no motion loads)",
            "y": [float(t) if np.isfinite(t) else None for t in y]}  # fmt: skip
