"""The issue-9 summary metrics (twist in the grasp, minimum normal force, steady orientation error)."""

import math

import numpy as np

from wamhand_warp.tasks.case_study.metrics import STEADY_AFTER_CONTACT_S, _issue9_metrics
from wamhand_warp.tasks.case_study.scenario import matrix_to_quat


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_metrics_on_a_synthetic_record():
    """Twist the object 3 deg in the palm, dip thumb force to 2 N in the motion, leave a 1.5 deg error after contact."""
    t = np.linspace(0.0, 40.0, 401)
    T = t.size
    palm = np.tile([0.4, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], (T, 1, 1))
    twist = np.radians(3.0) * np.clip((t - 25.0) / 5.0, 0.0, 1.0)
    obj = np.stack([np.concatenate([[0.4, 0.0, 0.9], matrix_to_quat(_rz(a))]) for a in twist])[:, None]
    force = np.tile([5.0, 5.0, 10.0, 0.0], (T, 1, 1))
    force[(t > 30) & (t < 31), 0, 2] = 2.0
    err = np.zeros((T, 1, 6))
    half = math.radians(1.5) / 2
    err[t >= 33.0, 0, 3:6] = [0.0, math.sin(half), 0.0]
    record = {"palm_pose": palm, "object_pose": obj, "true_force": force, "object_pose_error": err}
    carry = (t >= 24.0) & (t <= 40.0)
    hit = np.nonzero(t >= 32.0)[0]
    m = _issue9_metrics(record, t, 0, carry, hit)
    assert m["object_twist_deg_max"] == np.float64(m["object_twist_deg_max"])
    assert abs(m["object_twist_deg_max"] - 3.0) < 1e-6
    assert m["min_normal_force_motion_n"] == {"finger1": 5.0, "finger2": 5.0, "thumb": 2.0}
    assert t[hit[0]] + STEADY_AFTER_CONTACT_S == 34.0
    assert abs(m["steady_orientation_error_deg"] - 1.5) < 1e-9
