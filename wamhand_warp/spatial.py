"""Host-side rotations and poses (NumPy, float64), the one home of these helpers.

Conventions: quaternions are (x, y, z, w) (Warp's order) unless a name says ``wxyz`` (MuJoCo's);
poses are (..., 7) [position, quaternion xyzw] or (..., 4, 4) homogeneous matrices. The device-side
counterparts are the @wp.func helpers of :mod:`wamhand_warp.kernels.spatial`.
"""

from __future__ import annotations


import numpy as np

__all__ = [
    "matrix_to_quat",
    "pose7",
    "quat_error_vector",
    "quat_multiply",
    "quat_to_matrix",
    "rotation_angle",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]




def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) xyzw quaternions (broadcast)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        -1,
    )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation -> (..., 4) xyzw with w >= 0 (Shepperd's method, vectorized)."""
    r = np.asarray(r, dtype=np.float64)
    shape = r.shape[:-2]
    m = r.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    d0, d1, d2 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    k = np.argmax(np.stack([tr, d0, d1, d2], axis=1), axis=1)
    out = np.empty((m.shape[0], 4))
    with np.errstate(invalid="ignore", divide="ignore"):
        s0 = 2.0 * np.sqrt(np.maximum(1.0 + tr, 0.0))
        s1 = 2.0 * np.sqrt(np.maximum(1.0 + d0 - d1 - d2, 0.0))
        s2 = 2.0 * np.sqrt(np.maximum(1.0 + d1 - d0 - d2, 0.0))
        s3 = 2.0 * np.sqrt(np.maximum(1.0 + d2 - d0 - d1, 0.0))
        q0 = np.stack([(m[:, 2, 1] - m[:, 1, 2]) / s0, (m[:, 0, 2] - m[:, 2, 0]) / s0, (m[:, 1, 0] - m[:, 0, 1]) / s0, 0.25 * s0], 1)
        q1 = np.stack([0.25 * s1, (m[:, 0, 1] + m[:, 1, 0]) / s1, (m[:, 0, 2] + m[:, 2, 0]) / s1, (m[:, 2, 1] - m[:, 1, 2]) / s1], 1)
        q2 = np.stack([(m[:, 0, 1] + m[:, 1, 0]) / s2, 0.25 * s2, (m[:, 1, 2] + m[:, 2, 1]) / s2, (m[:, 0, 2] - m[:, 2, 0]) / s2], 1)
        q3 = np.stack([(m[:, 0, 2] + m[:, 2, 0]) / s3, (m[:, 1, 2] + m[:, 2, 1]) / s3, 0.25 * s3, (m[:, 1, 0] - m[:, 0, 1]) / s3], 1)
    for i, q in enumerate((q0, q1, q2, q3)):
        sel = k == i
        out[sel] = q[sel]
    out = np.where(out[:, 3:4] < 0, -out, out)
    return out.reshape(*shape, 4)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) MuJoCo (w, x, y, z) -> (x, y, z, w)."""
    return np.asarray(q)[..., [1, 2, 3, 0]]


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) (x, y, z, w) -> MuJoCo (w, x, y, z)."""
    return np.asarray(q)[..., [3, 0, 1, 2]]


def quat_error_vector(q_d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Vector part of ``q_d * q^-1`` (xyzw), sign chosen for the shortest rotation, (..., 3)."""
    q_inv = np.asarray(q, dtype=np.float64) * np.array([-1.0, -1.0, -1.0, 1.0])
    e = quat_multiply(q_d, q_inv)
    return np.where(e[..., 3:4] < 0, -e[..., :3], e[..., :3])


def pose7(t: np.ndarray) -> np.ndarray:
    """(..., 4, 4) homogeneous -> (..., 7) [p, q xyzw]."""
    t = np.asarray(t, dtype=np.float64)
    return np.concatenate([t[..., :3, 3], matrix_to_quat(t[..., :3, :3])], -1)


def rotation_angle(r: np.ndarray) -> np.ndarray:
    """Angle [rad] of (..., 3, 3) rotations (atan2 form: accurate for small angles, unlike acos of the trace)."""
    r = np.asarray(r, dtype=np.float64)
    vee = 0.5 * np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    return np.arctan2(np.linalg.norm(vee, axis=-1), 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0))
