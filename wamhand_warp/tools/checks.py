"""The result type of a physics cross-check, its table, and the small NumPy (float64) helpers the checks share."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wamhand_warp.model import robot
from wamhand_warp.spatial import quat_to_matrix, rotation_angle


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one cross-check."""

    name: str
    """Short identifier, e.g. ``"hcomp_force"``."""
    description: str
    """What was compared with what."""
    error: float
    """Measured error (or measured value for ``bound`` ``">="`` / ``"=="``)."""
    tolerance: float
    """Tolerance (or the bound to reach / the exact value)."""
    unit: str
    """Unit of ``error`` and ``tolerance`` ("m", "N", "rel", ...)."""
    passed: bool
    """Whether the check passed."""
    bound: str = "<="
    """How ``error`` is compared with ``tolerance``: ``"<="``, ``">="`` or ``"=="``."""


def _result(name, description, error, tolerance, unit, bound="<=") -> CheckResult:
    error = float(error)
    if bound == "<=":
        ok = math.isfinite(error) and error <= tolerance
    elif bound == ">=":
        ok = math.isfinite(error) and error >= tolerance
    elif bound == "==":
        ok = error == tolerance
    else:  # pragma: no cover - programming error
        raise ValueError(f"bound: expected '<=', '>=' or '==', got {bound!r}")
    return CheckResult(name, description, error, float(tolerance), unit, bool(ok), bound)


def format_table(results) -> str:
    """Return a plain-text table with one row per check: check, measured error, tolerance, pass/fail."""
    header = ("check", "measured error", "tolerance", "pass/fail")
    rows = []
    for r in results:
        rows.append(
            (
                r.name,
                f"{r.error:.3g} {r.unit}".rstrip(),
                f"{r.bound} {r.tolerance:.3g} {r.unit}".rstrip(),
                "PASS" if r.passed else "FAIL",
            )
        )
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    out = [line(header), line(["-" * w for w in widths])]
    out += [line(row) for row in rows]
    n_fail = sum(not r.passed for r in results)
    out.append(f"{len(results) - n_fail}/{len(results)} checks passed")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------------
# small NumPy helpers (float64)
# --------------------------------------------------------------------------------------------------


def _vee(m: np.ndarray) -> np.ndarray:
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def _quat_xyzw_to_matrix(q) -> np.ndarray:
    return quat_to_matrix(np.asarray(q, dtype=np.float64))


def _rotation_angle(r: np.ndarray) -> float:
    return float(rotation_angle(r))


def _w_pose_np(q) -> np.ndarray:
    """Hand base frame W in arm frame 0 by the DH table (4x4)."""
    return robot.wam_forward_kinematics(q)[6] @ robot.hand_base_in_tool_plate()


def _random_arm(rng, n, margin=0.2) -> np.ndarray:
    return rng.uniform(robot.WAM_JOINT_LOWER + margin, robot.WAM_JOINT_UPPER - margin, (n, robot.ARM_DOF_COUNT))


def _random_hand(rng, n) -> np.ndarray:
    hq = np.zeros((n, robot.HAND_DOF_COUNT))
    for i in robot.SPREAD_INDEX:
        hq[:, i] = rng.uniform(*robot.SPREAD_RANGE, n)
    for i in robot.FINGER_INNER_INDEX:
        hq[:, i] = rng.uniform(*robot.INNER_RANGE, n)
    for i in robot.FINGER_OUTER_INDEX:
        hq[:, i] = rng.uniform(*robot.OUTER_RANGE, n)
    return hq


def _second_order_response(t, kv, ke):
    """x'' + kv x' + ke x = 0, x(0) = 1, x'(0) = 0."""
    disc = kv * kv - 4 * ke
    s = -kv / 2
    if disc < 0:
        om = math.sqrt(-disc) / 2
        return np.exp(s * t) * (np.cos(om * t) - s / om * np.sin(om * t))
    if disc == 0:
        return np.exp(s * t) * (1 - s * t)
    r1, r2 = s + math.sqrt(disc) / 2, s - math.sqrt(disc) / 2
    return (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)
