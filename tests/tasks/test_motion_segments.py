"""The motion as segments: the default is the paper's single segment; a three-segment plan from TOML."""

import math

import numpy as np
import pytest

from wamhand_warp import config
from wamhand_warp.spatial import quat_to_matrix
from wamhand_warp.tasks.case_study import scenario as sc
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.scenario import MotionCfg, MotionSegment, ScenarioCfg

P0 = np.array([0.45, 0.0, 0.85])

THREE = """
[scenario.motion]
start = 24.0
end = 40.0

[[scenario.motion.segments]]   # lift 0.2 m in 2 s
start = 24.0
end = 26.0
displacement = [0.0, 0.0, 0.2]

[[scenario.motion.segments]]   # (hold 3 s), then turn 45 deg about z in 4 s
start = 29.0
end = 33.0
rotation = "axis_angle"
axis = [0.0, 0.0, 1.0]
angle = 0.7853981633974483

[scenario.table]
enabled = false
"""


def _start(yaw=0.35):
    c, s = math.cos(yaw), math.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    from wamhand_warp.spatial import matrix_to_quat

    return np.concatenate([P0, matrix_to_quat(r)])


def test_default_is_the_papers_single_segment_bit_for_bit():
    """Evaluate the default transport: it equals the paper's formula written out (p0 + s d, exp(s theta a)
    q0 with (a, theta) turning the object's x onto world x), bit for bit, and an explicit one-segment
    list that says the same."""
    cfg = ScenarioCfg()
    t = np.linspace(20.0, 42.0, 901)[:, None]
    pose = _start()[None]
    d = sc.object_desired_pose(cfg, t, pose)
    u = np.clip((t - 24.0) / 16.0, 0.0, 1.0)
    s = (u**3 * (10.0 - 15.0 * u + 6.0 * u * u))[..., None]
    q0 = pose[:, 3:] / np.linalg.norm(pose[:, 3:], axis=-1, keepdims=True)
    axis, angle = sc.alignment_rotation(q0)
    half = 0.5 * s * angle[..., None]
    q = sc.quat_multiply(np.concatenate([axis * np.sin(half), np.cos(half)], -1), q0)
    np.testing.assert_array_equal(d.position, P0 + s * np.array([0.3, 0.0, -0.5]))
    np.testing.assert_array_equal(d.quaternion, q)
    explicit = ScenarioCfg(motion=MotionCfg(segments=(MotionSegment(start=24.0, end=40.0, displacement=(0.3, 0.0, -0.5),
                                                                    rotation="align", object_axis="x", world_axis="x"),)))  # fmt: skip
    e = sc.object_desired_pose(explicit, t, pose)
    for a, b in zip(d, e):
        np.testing.assert_array_equal(a, b)
    # the end orientation: the object's x axis on world x
    np.testing.assert_allclose(quat_to_matrix(d.quaternion[-1, 0])[:, 0], [1.0, 0.0, 0.0], atol=1e-12)


def test_three_segments_from_toml():
    """Load "lift 0.2 m in 2 s, hold 3 s, turn 45 deg about z in 4 s" with the table off from TOML: the
    pose at each milestone, rest during the hold, the final turn Rz(45 deg) R0, and velocities that
    match finite differences of the pose."""
    cfg = config.loads_toml(ExperimentCfg, THREE)
    assert cfg.scenario.table.enabled is False and len(cfg.scenario.motion.segments) == 2
    pose = _start()[None]
    sc_cfg = cfg.scenario
    at = lambda t: sc.object_desired_pose(sc_cfg, np.array([[t]]), pose)  # noqa: E731
    np.testing.assert_allclose(at(24.0).position[0, 0], P0, atol=1e-15)
    np.testing.assert_allclose(at(26.0).position[0, 0], P0 + [0, 0, 0.2], atol=1e-15)
    np.testing.assert_allclose(at(25.0).position[0, 0], P0 + [0, 0, 0.1], atol=1e-15)  # the quintic's middle
    for t in (26.5, 28.0, 28.99):  # the hold
        h = at(t)
        assert not h.linear_velocity.any() and not h.angular_velocity.any()
        np.testing.assert_allclose(h.quaternion[0, 0], pose[0, 3:], atol=1e-15)
    end = at(40.0)
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(quat_to_matrix(end.quaternion[0, 0]), rz @ quat_to_matrix(pose[0, 3:]), atol=1e-12)
    np.testing.assert_allclose(end.position[0, 0], P0 + [0, 0, 0.2], atol=1e-15)
    # derivatives against central differences
    h = 1e-5
    for t in (24.7, 25.5, 30.2, 31.0, 32.6):
        a, b, m = at(t - h), at(t + h), at(t)
        np.testing.assert_allclose(m.linear_velocity[0, 0], (b.position - a.position)[0, 0] / (2 * h), atol=1e-7)
        dq = quat_to_matrix(b.quaternion[0, 0]) @ quat_to_matrix(a.quaternion[0, 0]).T
        w = np.array([dq[2, 1] - dq[1, 2], dq[0, 2] - dq[2, 0], dq[1, 0] - dq[0, 1]]) / (2 * 2 * h)
        np.testing.assert_allclose(m.angular_velocity[0, 0], w, atol=1e-6)


def test_align_any_object_axis_with_any_world_axis():
    """Turn the object's z axis (down at the start) onto world +x: at the end its z column is +x."""
    seg = MotionSegment(start=24.0, end=30.0, rotation="align", object_axis="z", world_axis="x")
    cfg = ScenarioCfg(motion=MotionCfg(segments=(seg,)))
    d = sc.object_desired_pose(cfg, np.array([[31.0]]), _start()[None])
    np.testing.assert_allclose(quat_to_matrix(d.quaternion[0, 0])[:, 2], [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    "segments, match",
    [
        ([MotionSegment(start=24.0, end=30.0), MotionSegment(start=29.0, end=31.0)], r"segments\[1\]\.start: expected >= 30"),
        ([MotionSegment(start=23.0, end=30.0)], r"segments\[0\]\.start: expected >= 24"),
        ([MotionSegment(start=30.0, end=41.0)], r"segments\[0\]\.end: expected <= motion.end = 40"),
        ([], "at least one segment"),
    ],
)
def test_bad_segment_lists_are_refused(segments, match):
    """Refuse overlapping, out-of-window and empty segment lists in one line naming the segment."""
    with pytest.raises(ValueError, match=match):
        MotionCfg(segments=tuple(segments))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(start=25.0, end=24.0), "end: expected > start"),
        (dict(start=24.0, end=26.0, rotation="axis_angle", axis=(0.0, 0.0, 0.0)), "axis: expected a non-zero vector"),
        (dict(start=24.0, end=26.0, world_axis="w"), "world_axis: expected one of 'x', 'y', 'z'"),
        (dict(start=24.0, end=26.0, rotation="spin"), "rotation: expected one of"),
    ],
)
def test_bad_segments_are_refused(kwargs, match):
    """Refuse a bad segment in one line naming the field."""
    with pytest.raises(ValueError, match=match):
        MotionSegment(**kwargs)


def test_segments_set_the_table_height_for_contact():
    """Plan a descent in two segments: the table height that gives contact at contact_time follows the
    planned z of both, and contact_time() finds that time again."""
    segs = (MotionSegment(start=24.0, end=28.0, displacement=(0.0, 0.0, -0.2)),
            MotionSegment(start=30.0, end=36.0, displacement=(0.1, 0.0, -0.3)))  # fmt: skip
    cfg = ScenarioCfg(motion=MotionCfg(segments=segs))  # contact at 32.0 s, inside the second segment
    z0, half = 0.85, 0.05
    h = sc.table_height_for_contact(cfg, z0, half)
    u = (32.0 - 30.0) / 6.0
    assert h == pytest.approx(z0 - 0.2 - 0.3 * u**3 * (10 - 15 * u + 6 * u * u) - half, abs=1e-12)
    assert sc.contact_time(cfg, h, z0, half) == pytest.approx(32.0, abs=1e-9)
