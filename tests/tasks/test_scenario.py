"""The case-study timeline: quintic motion, orientation, pushes, table height, phases."""

import math

import numpy as np
import pytest

from wamhand_warp.tasks.case_study import scenario as sc
from wamhand_warp.tasks.case_study.scenario import (
    GraspPhaseCfg,
    MotionCfg,
    PersonCfg,
    PushCfg,
    PushPulse,
    RandomizeCfg,
    ScenarioCfg,
    TableCfg,
)

P0 = np.array([0.55, 0.0, 0.47])


def _start_pose(yaw=0.35, p=P0):
    pose = np.eye(4)
    pose[:3, :3] = sc.case_study_start_rotation(yaw)
    pose[:3, 3] = p
    return pose


def test_defaults_are_the_papers_numbers():
    cfg = ScenarioCfg()
    assert (cfg.grasp.end, cfg.motion.start, cfg.motion.end, cfg.duration) == (24.0, 24.0, 40.0, 40.0)
    assert cfg.grasp.desired_normal_forces == (5.0, 5.0, 10.0) and cfg.grasp.spread == 0.0
    assert cfg.motion.displacement == (0.3, 0.0, -0.5)
    assert cfg.motion.wrist_selection == (1.0, 0.0, 1.0, 1.0, 0.0, 1.0)
    assert cfg.table.contact_time == 32.0


def test_quintic_against_the_closed_form():
    cfg = ScenarioCfg()
    d = np.array(cfg.motion.displacement)
    length = cfg.motion.end - cfg.motion.start  # 16 s
    u = np.array([0.0, 0.5, 1.0])
    out = sc.object_desired_pose(cfg, cfg.motion.start + u * length, _start_pose())
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / length
    dds = (60 * u - 180 * u**2 + 120 * u**3) / length**2
    np.testing.assert_allclose(out.position, P0 + s[:, None] * d, atol=1e-12)
    np.testing.assert_allclose(out.linear_velocity, ds[:, None] * d, atol=1e-12)
    np.testing.assert_allclose(out.linear_acceleration, dds[:, None] * d, atol=1e-12)
    # mid-motion: half the displacement at peak speed 15/8 * d / T
    np.testing.assert_allclose(out.position[1], P0 + 0.5 * d)
    np.testing.assert_allclose(out.linear_velocity[1], 1.875 * d / length)
    # an off-centre point, to test acceleration where it is not zero
    u1 = 0.25
    a = sc.object_desired_pose(cfg, 24.0 + u1 * length, _start_pose()).linear_acceleration
    np.testing.assert_allclose(a, (60 * u1 - 180 * u1**2 + 120 * u1**3) / length**2 * d)


def test_total_displacement_and_rest_outside_the_motion():
    cfg = ScenarioCfg()
    out = sc.object_desired_pose(cfg, np.array([0.0, 23.9, 40.0, 45.0]), _start_pose())
    np.testing.assert_allclose(out.position[0], P0)
    np.testing.assert_allclose(out.position[1], P0)
    np.testing.assert_allclose(out.position[2] - out.position[0], [0.3, 0.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(out.position[3], out.position[2])
    for v in (out.linear_velocity, out.angular_velocity, out.linear_acceleration, out.angular_acceleration):
        assert np.all(v[[0, 1, 2, 3]] == 0.0)


def test_final_object_x_axis_is_parallel_to_world_x():
    cfg = ScenarioCfg()
    out = sc.object_desired_pose(cfg, np.array([24.0, 32.0, 40.0]), _start_pose(0.35))
    r = sc.quat_to_matrix(out.quaternion)
    np.testing.assert_allclose(r[0], sc.case_study_start_rotation(0.35), atol=1e-12)  # starts where it is
    np.testing.assert_allclose(r[2][:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(r[2][:, 2], [0.0, 0.0, -1.0], atol=1e-12)  # still palm-down (turned about z)
    # as printed, the turn runs over the whole quintic (24-40 s): half done at 32 s
    assert cfg.motion.rotation_end_time == 40.0
    x_half = r[1][:, 0]
    assert math.atan2(x_half[1], x_half[0]) == pytest.approx(0.175, abs=1e-12)
    # 28 s: u = 0.25, s = 0.103515625, ds/du = 1.0546875
    mid = sc.object_desired_pose(cfg, 28.0, _start_pose(0.35))
    x_mid = sc.quat_to_matrix(mid.quaternion)[:, 0]
    assert math.atan2(x_mid[1], x_mid[0]) == pytest.approx(0.35 * (1 - 0.103515625), abs=1e-12)
    np.testing.assert_allclose(mid.angular_velocity, [0.0, 0.0, -0.35 * 1.0546875 / 16.0], atol=1e-12)
    # the turn can end at the table contact instead (the earlier default)
    early = ScenarioCfg(motion=MotionCfg(rotation_end=32.0))
    x_end = sc.quat_to_matrix(sc.object_desired_pose(early, 32.0, _start_pose(0.35)).quaternion)[:, 0]
    assert math.atan2(x_end[1], x_end[0]) == pytest.approx(0.0, abs=1e-12)


def test_tilted_table_top_passes_through_its_centre():
    """Tilt the table by (0.02, -0.03) rad: the MJCF box's top face has normal Ry Rx z and passes through
    (centre, table height); a flat table's top is at the table height."""
    import mujoco

    from wamhand_warp.model.scene import SceneCfg, environment_mjcf, table_rotation

    for tilt in ((0.0, 0.0), (0.02, -0.03)):
        scene = sc.scene_for_scenario(ScenarioCfg(table=TableCfg(tilt=tilt)), SceneCfg())
        assert scene.table_tilt == tilt
        m = mujoco.MjModel.from_xml_string(environment_mjcf(scene))
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        g = m.geom("table")
        rot = d.geom_xmat[g.id].reshape(3, 3)
        np.testing.assert_allclose(rot, table_rotation(scene), atol=1e-9)
        top = d.geom_xpos[g.id] + rot @ np.array([0.0, 0.0, g.size[2]])
        np.testing.assert_allclose(top, [*scene.table_center_xy, scene.table_height], atol=1e-9)
        n = rot[:, 2]
        assert math.degrees(math.acos(n[2])) == pytest.approx(math.degrees(math.hypot(*tilt)), abs=0.01)
    with pytest.raises(ValueError, match=r"tilt\[0\]"):
        ScenarioCfg(table=TableCfg(tilt=(0.3, 0.0)))


def test_angular_velocity_is_the_derivative_of_the_orientation():
    cfg = ScenarioCfg()
    rot = np.eye(4)
    rot[:3, :3] = sc.quat_to_matrix(np.array([0.3, -0.2, 0.4, 0.8]) / np.linalg.norm([0.3, -0.2, 0.4, 0.8]))
    t, h = 29.0, 1e-5
    out = sc.object_desired_pose(cfg, np.array([t - h, t, t + h]), rot)
    r = sc.quat_to_matrix(out.quaternion)
    wx = (r[2] - r[0]) / (2 * h) @ r[1].T  # skew(omega)
    np.testing.assert_allclose([wx[2, 1], wx[0, 2], wx[1, 0]], out.angular_velocity[1], atol=1e-7)
    final = sc.quat_to_matrix(sc.object_desired_pose(cfg, 40.0, rot).quaternion)
    np.testing.assert_allclose(final[:, 0], [1.0, 0.0, 0.0], atol=1e-12)


def test_vectorized_over_time_and_worlds():
    cfg = ScenarioCfg()
    starts = np.stack([_start_pose(y, P0 + [0.0, 0.1 * i, 0.0]) for i, y in enumerate((0.0, 0.35, -0.2))])
    t = np.linspace(20.0, 42.0, 5)[:, None]
    out = sc.object_desired_pose(cfg, t, starts)
    assert out.position.shape == (5, 3, 3) and out.quaternion.shape == (5, 3, 4)
    single = sc.object_desired_pose(cfg, t[3, 0], starts[2])
    np.testing.assert_allclose(out.quaternion[3, 2], single.quaternion)
    np.testing.assert_allclose(out.position[3, 2], single.position)


def test_push_profile_is_deterministic_and_covers_the_axes():
    cfg = ScenarioCfg()
    a, b, c = sc.push_profile(cfg, 3), sc.push_profile(cfg, 3), sc.push_profile(cfg, 4)
    np.testing.assert_array_equal(a.start, b.start)
    np.testing.assert_array_equal(a.direction, b.direction)
    assert not np.allclose(a.start, c.start)
    assert a.count == 6
    assert np.all((a.duration >= 0.8) & (a.duration <= 2.0))
    axis_scale = np.asarray(cfg.push.axis_scale)[np.argmax(np.abs(a.direction), axis=1)]
    lo, hi = cfg.push.force_range
    assert np.all((a.peak_force >= lo * axis_scale - 1e-12) & (a.peak_force <= hi * axis_scale + 1e-12))
    assert np.all(a.start >= 24.5) and np.all(a.start + a.duration <= 31.5 + 1e-12)
    # every signed base axis once: pushes and pulls along x, z (compliant) and y (stiff)
    dominant = np.argmax(np.abs(a.direction), axis=1) * 2 + (a.direction[np.arange(6), np.argmax(np.abs(a.direction), 1)] < 0)
    assert sorted(dominant.tolist()) == [0, 1, 2, 3, 4, 5]
    np.testing.assert_allclose(np.linalg.norm(a.direction, axis=1), 1.0)


def test_pulses_are_smooth_with_zero_force_at_their_ends():
    cfg = ScenarioCfg()
    for shape in sc.PUSH_SHAPES:
        prof = sc.push_profile(ScenarioCfg(push=PushCfg(shape=shape)), 0)
        ends = np.concatenate([prof.start, prof.start + prof.duration])
        np.testing.assert_allclose(sc.push_force(prof, ends), 0.0, atol=1e-12)
        # peak at the middle of each pulse = peak_force along its direction (pulses do not overlap)
        mid = sc.push_force(prof, prof.start + 0.5 * prof.duration)
        np.testing.assert_allclose(mid, prof.peak_force[:, None] * prof.direction, atol=1e-9)
        # the force rate is continuous: near each end the force is O(dt^2)
        dt = 1e-3
        near = np.linalg.norm(sc.push_force(prof, np.concatenate([prof.start + dt, prof.start + prof.duration - dt])), axis=1)
        assert np.all(near < 15.0 * 50 * dt**2)
    assert np.all(sc.push_force(sc.push_profile(cfg, 0), np.array([0.0, 24.0, 33.0, 40.0])) == 0.0)


def test_explicit_pulses_scale_and_yaw():
    pulses = (PushPulse(start=25.0, duration=1.0, peak_force=10.0, direction=(2.0, 0.0, 0.0)),)
    cfg = ScenarioCfg(push=PushCfg(pulses=pulses, amplitude_scale=1.5, yaw=math.pi / 2), person=PersonCfg(model="force"))
    prof = sc.push_profile(cfg, 123)  # the seed is unused with explicit pulses
    np.testing.assert_allclose(sc.push_force(prof, 25.5), [0.0, 15.0, 0.0], atol=1e-12)
    assert sc.push_profile(ScenarioCfg(push=PushCfg(pulses=pulses, enabled=False), person=PersonCfg(model="force"))).count == 0


def test_wrench_moment_is_r_cross_f_at_the_handle():
    cfg = ScenarioCfg(person=PersonCfg(handle_point=(0.085, 0.01, -0.02)))
    prof = sc.push_profile(cfg, 5)
    pose = _start_pose(0.35)
    t = prof.start + 0.3 * prof.duration
    w = sc.push_wrench(cfg, prof, t, pose)
    f = sc.push_force(prof, t)
    r = pose[:3, :3] @ np.array(cfg.person.handle_point)
    np.testing.assert_allclose(w[:, :3], f)
    np.testing.assert_allclose(w[:, 3:], np.cross(r, f), atol=1e-12)
    # one explicit case by hand: handle at +x (object = world frame), force +y 10 N -> moment +z 0.85 N m
    one = ScenarioCfg(push=PushCfg(pulses=(PushPulse(start=25.0, duration=1.0, peak_force=10.0, direction=(0.0, 1.0, 0.0)),)),
                      person=PersonCfg(model="force"))
    w1 = sc.push_wrench(one, sc.push_profile(one), 25.5, np.array([0, 0, 0, 0, 0, 0, 1.0]))
    np.testing.assert_allclose(w1, [0.0, 10.0, 0.0, 0.0, 0.0, 0.85], atol=1e-12)


def test_per_world_wrench_shapes():
    cfg = ScenarioCfg(randomize=RandomizeCfg(enabled=True))
    prof = sc.world_push_profiles(cfg, 4, seed=1)
    assert prof.start.shape == (4, 6)
    poses = np.tile(np.array([0, 0, 0, 0, 0, 0, 1.0]), (4, 1))
    w = sc.push_wrench(cfg, prof, np.linspace(24, 32, 7)[:, None], poses)
    assert w.shape == (7, 4, 6)
    # world 0 is the nominal profile
    np.testing.assert_allclose(prof.start[0], sc.push_profile(cfg, cfg.push.seed).start)
    assert not np.allclose(prof.start[1], prof.start[0])


def test_table_height_gives_contact_at_32_s():
    cfg = ScenarioCfg()
    z0, half = 0.47, 0.05
    h = sc.table_height_for_contact(cfg, z0, half)
    # s(0.5) = 0.5: half of the 0.5 m descent
    assert h == pytest.approx(z0 - 0.25 - half, abs=1e-12)
    assert sc.contact_time(cfg, h, z0, half) == pytest.approx(32.0, abs=1e-9)
    bottom = sc.object_desired_pose(cfg, np.array([31.9, 32.0, 32.1]), _start_pose(p=[0.55, 0.0, z0])).position[:, 2] - half
    assert bottom[0] > h and bottom[1] == pytest.approx(h, abs=1e-12) and bottom[2] < h
    later = ScenarioCfg(table=TableCfg(contact_time=36.0))
    assert sc.contact_time(later, sc.table_height_for_contact(later, z0, half), z0, half) == pytest.approx(36.0)


def test_phases():
    cfg = ScenarioCfg(duration=45.0)
    codes = sc.phase(cfg, np.array([0.0, 23.99, 24.0, 31.99, 32.0, 39.99, 40.0, 44.0]))
    assert [sc.PHASES[c] for c in codes] == ["grasp", "grasp", "move", "move", "press", "press", "hold", "hold"]
    assert sc.phase_name(cfg, 10.0) == "grasp"


def test_randomization_is_off_by_default():
    r = sc.world_randomization(ScenarioCfg(), 3, seed=9)
    assert np.all(r["object_mass_scale"] == 1.0) and np.all(r["push_seed"] == 0)
    on = sc.world_randomization(ScenarioCfg(randomize=RandomizeCfg(enabled=True)), 8, seed=9)
    assert on["object_mass_scale"][0] == 1.0 and np.all((on["object_mass_scale"] >= 0.7) & (on["object_mass_scale"] <= 1.3))
    assert len(set(on["push_seed"].tolist())) == 8
    again = sc.world_randomization(ScenarioCfg(randomize=RandomizeCfg(enabled=True)), 8, seed=9)
    np.testing.assert_array_equal(on["friction_scale"], again["friction_scale"])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(motion=MotionCfg(end=20.0)), "motion.start"),
        (dict(table=TableCfg(contact_time=41.0)), "table.contact_time"),
        (dict(grasp=dict(desired_normal_forces=(5.0, 5.0))), "desired_normal_forces"),
        (dict(grasp=dict(desired_normal_forces=(5.0, -5.0, 10.0))), r"desired_normal_forces\[1\]"),
        (dict(motion=dict(wrist_selection=(1, 0, 1, 1, 0.5, 1))), "wrist_selection"),
        (dict(push=dict(shape="square")), "shape"),
        (dict(push=dict(force_range=(15.0, 5.0))), "force_range"),
    ],
)
def test_validation(kwargs, match):
    parts = {"grasp": GraspPhaseCfg, "motion": MotionCfg, "push": PushCfg}
    with pytest.raises(ValueError, match=match):
        ScenarioCfg(**{k: parts[k](**v) if isinstance(v, dict) else v for k, v in kwargs.items()})
