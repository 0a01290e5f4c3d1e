"""The one definition of a grasp's outcome (held / dropped / twisted) and of the names its metrics use.

Owns the thresholds and the wording of the verdict line; the case study's summary
(:mod:`wamhand_warp.tasks.case_study.metrics`) and the bare scene (:mod:`wamhand_warp.tasks.bare_scene`)
both use it.

- ``dropped``: the object left the grasp: a pad's true normal force stayed below
  :data:`LOST_CONTACT_N` for longer than :data:`LOST_CONTACT_S` (lost contact), or the object moved
  more than :data:`SLID_OUT_M` from its place in the palm (slid out, or fell).
- ``twisted``: in-hand rotation (object relative to the palm) above :data:`TWIST_DEG`.
- ``held`` = neither. Both are measured from the moment the grasp is established (the case study: its
  first tare); a run that ends before it reports ``held = None`` with a reason.
"""

from __future__ import annotations

from wamhand_warp.model.names import AXIS_NAMES, FINGER_NAMES

#: Finger (= tactile pad) names and base-frame axis names, as defined in :mod:`wamhand_warp.model.names`.
FINGERS = FINGER_NAMES
AXES = AXIS_NAMES
#: Dropped: the object moved this far from its place in the palm [m] (slid out or fell).
SLID_OUT_M = 0.01
#: Twisted: in-hand rotation above this [deg] (the paper's Fig. 4 shows the object turned by less).
TWIST_DEG = 5.0
#: Lost contact: a pad's true normal force below this [N] ...
LOST_CONTACT_N = 0.05
#: ... for longer than this [s] (a short unload while a finger re-seats is not a drop).
LOST_CONTACT_S = 0.1

# Older names (the bare scene's "held" rule: slip and rotation), kept as aliases of the same values.
HELD_DISPLACEMENT_M = SLID_OUT_M
HELD_ROTATION_DEG = TWIST_DEG


def outcome(*, diverged: bool, reached: bool, end_s: float, from_s: float, slip_m: float | None,
            slip_t: float | None, rot_deg: float | None, rot_t: float | None, lost: tuple | None) -> dict:  # fmt: skip
    """``held``, ``dropped``, ``twisted``, ``held_reason`` and ``verdict`` of one world.

    Args: ``reached``: the run got to ``from_s`` (grasp established); ``slip_m`` / ``rot_deg``: the
    largest slip [m] and in-hand rotation [deg] since then, ``slip_t`` / ``rot_t`` the first time each
    exceeded its threshold (None: never); ``lost``: (finger name, start [s]) of the first lost contact
    longer than :data:`LOST_CONTACT_S`, or None.
    """
    if diverged:
        reason = "diverged: the simulation of this world blew up (NaN or exploded state)"
        return {"held": False, "dropped": None, "twisted": None, "held_reason": reason, "verdict": f"not held: {reason}"}
    if not reached:
        reason = f"run ended at {end_s:g} s, before the grasp is established at {from_s:g} s"
        return {"held": None, "dropped": None, "twisted": None, "held_reason": reason, "verdict": f"not judged: {reason}"}
    causes = []  # (time, text)
    if lost is not None:
        name, start = lost
        causes.append((start, f"dropped: {name} lost contact (< {LOST_CONTACT_N:g} N for > {LOST_CONTACT_S:g} s) at {start:.1f} s"))
    if slip_t is not None:
        causes.append((slip_t, f"dropped: slid {1000 * slip_m:.1f} mm > {1000 * SLID_OUT_M:g} mm at {slip_t:.1f} s"))
    twisted = rot_t is not None
    if twisted:
        causes.append((rot_t, f"twisted: {rot_deg:.1f} deg > {TWIST_DEG:g} deg at {rot_t:.1f} s"))
    dropped = lost is not None or slip_t is not None
    held = not dropped and not twisted
    reason = None if held else "; ".join(text for _, text in sorted(causes, key=lambda c: c[0]))
    return {"held": held, "dropped": dropped, "twisted": twisted, "held_reason": reason,
            "verdict": "held" if held else f"not held: {reason}"}  # fmt: skip
