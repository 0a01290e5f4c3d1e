"""Fig. 6 / Fig. 7 conversions: the object's IK error and orientation errors as rotation vectors."""

import math

import numpy as np

from wamhand_warp.tasks.case_study.figures import object_ik_error, rotation_vector
from wamhand_warp.tasks.case_study.scenario import matrix_to_quat, quat_to_matrix


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def test_rotation_vector_of_known_rotations():
    """Map the vector part of a rotation by angle a about u to a u, up to a = 3 rad; ~2 eps when small."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        a = rng.uniform(0, 3.0)
        eps = math.sin(a / 2) * u
        np.testing.assert_allclose(rotation_vector(eps), a * u, atol=1e-12)
    np.testing.assert_allclose(rotation_vector(np.array([1e-14, 0, 0])), [2e-14, 0, 0])


def test_object_ik_error_matches_direct_composition():
    """Compose wrist reference and FK poses with the object's lever directly: object_ik_error agrees to 1e-12."""
    rng = np.random.default_rng(1)
    T = 40
    r_w = np.array([0.01, -0.02, 0.11])  # object centre in W
    r_e = np.stack([_rot(rng.normal(size=3), rng.uniform(0, 3)) for _ in range(T)])
    p_e = rng.normal(size=(T, 3))
    d_r = np.stack([_rot(rng.normal(size=3), rng.uniform(0, 0.2)) for _ in range(T)])
    p_r = p_e + 0.01 * rng.normal(size=(T, 3))
    r_r = d_r @ r_e
    eps = np.array([matrix_to_quat(m) for m in d_r])  # xyzw
    eps = np.where(eps[:, 3:4] < 0, -eps, eps)[:, :3]
    clik = np.concatenate([p_r - p_e, eps, np.zeros((T, 3))], 1)
    palm = np.concatenate([p_e, np.array([matrix_to_quat(m) for m in r_e])], 1)
    obj = np.concatenate([p_e + np.einsum("tij,j->ti", r_e, r_w), palm[:, 3:]], 1)
    rec = {"time": np.arange(T), "clik_error": clik[:, None], "palm_pose": palm[:, None], "object_pose": obj[:, None]}
    e = object_ik_error(rec, 0)
    want_p = (p_r + np.einsum("tij,j->ti", r_r, r_w)) - (p_e + np.einsum("tij,j->ti", r_e, r_w))
    np.testing.assert_allclose(e[:, :3], want_p, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(palm[:, 3:]), r_e, atol=1e-12)
    angles = np.linalg.norm(e[:, 3:], axis=1)
    want_a = np.arccos(np.clip((np.trace(d_r, axis1=1, axis2=2) - 1) / 2, -1, 1))
    np.testing.assert_allclose(angles, want_a, atol=1e-9)
    # without poses it is the wrist's own error
    e0 = object_ik_error({"time": rec["time"], "clik_error": clik[:, None]}, 0)
    np.testing.assert_allclose(e0[:, :3], p_r - p_e, atol=1e-15)
