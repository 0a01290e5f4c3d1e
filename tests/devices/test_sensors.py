"""Tests of the sensor models (wamhand_warp.devices.sensors, kernels/sensors.py, wamhand_warp.model.tactile).

Each kernel is checked against a separately written NumPy reference (plain loops) on random
64-world batches, plus analytic cases. Everything runs on "cpu".
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import warp as wp

from wamhand_warp.model import robot

from wamhand_warp.model import tactile
from wamhand_warp.kernels import sensors as k
from wamhand_warp.devices.sensors import (
    ARM_ENCODER_RESOLUTION,
    CLOCK_ARM,
    CLOCK_FT,
    CLOCK_HAND,
    CLOCK_TACTILE,
    HAND_ENCODER_RESOLUTION,
    SensorCfg,
    Sensors,
)
from wamhand_warp.engines.signals import MAX_CONTACTS, PAD_COUNT, PAD_FINGER1, PAD_NONE, PAD_PALM, EngineSignals

wp.config.quiet = True
DEVICE = "cpu"
CELLS = tactile.CELL_COUNT
#: Sensors with every noise source off (encoder noise is off by default).
QUIET = dict(tactile_noise_sigma_n_cm2=0.0, ft_noise_sigma=(0.0,) * 6)


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion in Warp's (x, y, z, w) order."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_poses(rng: np.random.Generator, shape: tuple[int, ...], reach: float = 0.5) -> np.ndarray:
    """Random transforms (p, q) as float32 (..., 7) arrays, |p_i| <= reach [m]."""
    q = rng.normal(size=(*shape, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    p = rng.uniform(-reach, reach, size=(*shape, 3))
    return np.concatenate([p, q], axis=-1).astype(np.float32)


def identity_poses(shape: tuple[int, ...]) -> np.ndarray:
    out = np.zeros((*shape, 7), dtype=np.float32)
    out[..., 6] = 1.0
    return out


def apply_pose(pose: np.ndarray, x: np.ndarray) -> np.ndarray:
    pose = pose.astype(np.float64)
    return quat_to_matrix(pose[3:]) @ x + pose[:3]


def make_signals(world_count: int, **arrays) -> EngineSignals:
    """EngineSignals with identity pad / sensor poses, then each named field assigned from NumPy."""
    sig = EngineSignals.allocate(world_count, DEVICE)
    sig.pad_pose.assign(identity_poses((world_count, PAD_COUNT)))
    sig.sensor_pose.assign(identity_poses((world_count,)))
    fill(sig, **arrays)
    return sig


def fill(sig: EngineSignals, **arrays) -> None:
    for name, value in arrays.items():
        getattr(sig, name).assign(np.asarray(value))


def single_contact(world_count: int, pad: int, point, force: float, pose=None) -> EngineSignals:
    """Signals with one contact (slot 0) on ``pad`` in every world; ``point`` in the pad frame."""
    pose = identity_poses((7,))[0] if pose is None else np.asarray(pose, dtype=np.float32)
    pad_pose = identity_poses((world_count, PAD_COUNT))
    pad_pose[:, pad] = pose
    cp = np.full((world_count, MAX_CONTACTS), PAD_NONE, np.int32)
    cp[:, 0] = pad
    pts = np.zeros((world_count, MAX_CONTACTS, 3), np.float32)
    pts[:, 0] = apply_pose(pose, np.asarray(point, dtype=np.float64))
    f = np.zeros((world_count, MAX_CONTACTS), np.float32)
    f[:, 0] = force
    return make_signals(
        world_count,
        contact_count=np.ones(world_count, np.int32),
        contact_pad=cp,
        contact_point=pts,
        contact_force_n=f,
        pad_pose=pad_pose,
    )


def random_contacts(rng: np.random.Generator, world_count: int) -> dict[str, np.ndarray]:
    """Random seam contacts: near cells of random pads, some far off, some in unused slots."""
    count = rng.integers(0, MAX_CONTACTS + 1, size=world_count).astype(np.int32)
    count[:4] = (0, 1, MAX_CONTACTS, 5)
    pad = rng.integers(-1, PAD_COUNT, size=(world_count, MAX_CONTACTS)).astype(np.int32)
    # Pads near the origin: 1e-5 agreement needs float32 world points with ~1e-9 m rounding (at 0.5 m
    # the float32 rounding of the seam's contact point alone moves a 2 mm-sigma weight by ~1e-4).
    pad_pose = random_poses(rng, (world_count, PAD_COUNT), reach=0.02)
    point = np.zeros((world_count, MAX_CONTACTS, 3), np.float32)
    force = rng.uniform(0.0, 4.0, size=(world_count, MAX_CONTACTS)).astype(np.float32)
    force[rng.random(force.shape) < 0.1] = 0.0
    for w in range(world_count):
        for c in range(MAX_CONTACTS):
            p = max(int(pad[w, c]), 0)
            local = tactile.CELL_POS[p, rng.integers(CELLS)] + rng.normal(0.0, 0.004, 3)
            if rng.random() < 0.15:
                local += rng.normal(0.0, 0.03, 3)  # mostly off the pad
            point[w, c] = apply_pose(pad_pose[w, p], local)
    return dict(contact_count=count, contact_pad=pad, contact_point=point, contact_force_n=force,
                pad_pose=pad_pose)  # fmt: skip


def round_half_away(x: np.ndarray) -> np.ndarray:
    """Round like C roundf (halfway away from zero), exactly, for float32 input."""
    x64 = np.asarray(x, dtype=np.float64)
    return (np.sign(x64) * np.floor(np.abs(x64) + 0.5)).astype(np.float32)


def quantize_f32(x, res):
    """Float32 emulation of the kernels' round(x / res) * res."""
    x = np.asarray(x, np.float32)
    res = np.asarray(res, np.float32)
    return round_half_away(x / res) * res


# --------------------------------------------------------------------------------------------------
# NumPy references (written independently of the kernels)
# --------------------------------------------------------------------------------------------------


def ref_synthesize(contacts, sigma, margin):
    """True cell pressures [N/cm^2] (world, pad, cell), float64, by plain loops."""
    count, pads, points, forces, poses = (contacts[n] for n in ("contact_count", "contact_pad",
                                          "contact_point", "contact_force_n", "pad_pose"))  # fmt: skip
    world_count = len(count)
    out = np.zeros((world_count, PAD_COUNT, CELLS))
    area_cm2 = tactile.CELL_AREA * 1e4
    for w in range(world_count):
        for c in range(min(int(count[w]), MAX_CONTACTS)):
            p = int(pads[w, c])
            if p < 0 or forces[w, c] <= 0.0:
                continue
            pose = poses[w, p].astype(np.float64)
            rot = quat_to_matrix(pose[3:])
            x = rot.T @ (points[w, c].astype(np.float64) - pose[:3])
            outside = np.maximum(np.maximum(tactile.PAD_LO[p] - x, x - tactile.PAD_HI[p]), 0.0)
            if np.linalg.norm(outside) > margin[w]:
                continue
            d2 = [float(np.sum((x - tactile.CELL_POS[p, i]) ** 2)) for i in range(CELLS)]
            g = [math.exp(-d / (2.0 * sigma[w, p] ** 2)) for d in d2]
            total = sum(g)
            for i in range(CELLS):
                out[w, p, i] += forces[w, c] * g[i] / total / area_cm2[p, i]
    return out


def ref_integrate(pressure, tare, poses, threshold):
    """Force [N], centroid pad frame, centroid world, contact flag per (world, pad), float64."""
    world_count = pressure.shape[0]
    force = np.zeros((world_count, PAD_COUNT))
    c_pad = np.zeros((world_count, PAD_COUNT, 3))
    c_world = np.zeros((world_count, PAD_COUNT, 3))
    flag = np.zeros((world_count, PAD_COUNT), np.int32)
    for w in range(world_count):
        for p in range(PAD_COUNT):
            moment = np.zeros(3)
            positive = 0.0
            for i in range(CELLS):
                f_i = (float(pressure[w, p, i]) - float(tare[w, p, i])) * tactile.CELL_AREA[p, i] * 1e4
                force[w, p] += f_i  # signed: the tare is the mean unloaded reading
                positive += max(f_i, 0.0)
                moment += max(f_i, 0.0) * tactile.CELL_POS[p, i]
            if positive > 0.0 and force[w, p] > 0.0 and force[w, p] >= threshold[w, p]:
                c_pad[w, p] = moment / positive
                c_world[w, p] = apply_pose(poses[w, p], c_pad[w, p])
                flag[w, p] = 1
    return force, c_pad, c_world, flag


def ref_ft_unquantized(wrench, poses, bias):
    """F/T reading before quantisation: [R^T f, R^T m] + bias, float64, (world, 6)."""
    out = np.zeros(wrench.shape)
    for w in range(wrench.shape[0]):
        rot = quat_to_matrix(poses[w, 3:].astype(np.float64))
        out[w, :3] = rot.T @ wrench[w, :3] + bias[w, :3]
        out[w, 3:] = rot.T @ wrench[w, 3:] + bias[w, 3:]
    return out


class RefClock:
    """Reference sensor clock: sample at once after reset, then on a grid of 1/rate (1 % tolerance)."""

    def __init__(self):
        self.count, self.next, self.last, self.dt = 0, 0.0, 0.0, np.float32(0.0)

    def tick(self, t32: np.float32, rate32: np.float32) -> bool:
        t = float(t32)
        period = 1.0 / float(rate32)
        tol = 0.01 * period
        n = self.count
        if n > 0 and t < self.last:
            n = 0
        if n > 0 and t < self.next - tol:
            return False
        tick = self.next if n > 0 else t
        self.dt = np.float32(t - self.last) if n > 0 else np.float32(0.0)
        self.next = tick + (math.floor((t - tick + tol) / period) + 1.0) * period
        self.last, self.count = t, n + 1
        return True


def ref_encoders(times, q_true, rate, res, cutoff):
    """Reference encoder outputs over a time series: q (float32-exact) and qd, each (steps, world, dof)."""
    steps, world_count, dof = q_true.shape
    q_out = np.zeros((steps, world_count, dof), np.float32)
    qd_out = np.zeros((steps, world_count, dof))
    for w in range(world_count):
        clock = RefClock()
        q = np.zeros(dof, np.float32)
        v_raw = np.zeros(dof)
        qd = np.zeros(dof)
        for s in range(steps):
            if clock.tick(times[s], rate[w]):
                q_new = quantize_f32(q_true[s, w], res[w])
                if clock.count == 1:
                    v_raw[:], qd[:] = 0.0, 0.0
                else:
                    dt = float(clock.dt)
                    v = (q_new.astype(np.float64) - q) / dt
                    if cutoff[w] > 0.0:
                        a = float(cutoff[w]) * dt
                        qd = (a * (v + v_raw) - (a - 2.0) * qd) / (a + 2.0)
                    else:
                        qd = v
                    v_raw = v
                q = q_new
            q_out[s, w], qd_out[s, w] = q, qd
    return q_out, qd_out


# --------------------------------------------------------------------------------------------------
# Layout
# --------------------------------------------------------------------------------------------------


def test_layout_tables_match_facts():
    """Check the pad tables against facts 3.2 / 3.3 and the +y side convention of frame 3."""
    pos_mm = tactile.CELL_POS * 1e3
    for pad in range(3):
        np.testing.assert_allclose(pos_mm[pad, 0], [22.25, 9.50, 5.2], atol=1e-12)
        np.testing.assert_allclose(pos_mm[pad, 4], [28.25, 9.50, 0.0], atol=1e-12)
        np.testing.assert_allclose(pos_mm[pad, 23], [55.42, 2.13, -5.2], atol=1e-12)
    np.testing.assert_allclose(tactile.CELL_AREA[0, :15] * 1e6, 5.5 * 4.7)
    np.testing.assert_allclose(tactile.CELL_AREA[0, 15:] * 1e6, 2.98 * 4.7)
    np.testing.assert_allclose(tactile.CELL_AREA[PAD_PALM] * 1e6, 97.0)
    np.testing.assert_allclose(tactile.PAD_AREA * 1e6, [513.804, 513.804, 513.804, 2328.0])
    # Flat part faces +y; the tip normal turns towards +x (tilt 74.5 deg).
    np.testing.assert_allclose(tactile.CELL_NORMAL[0, 0], [0.0, 1.0, 0.0], atol=1e-12)
    t = math.radians(74.5)
    np.testing.assert_allclose(tactile.CELL_NORMAL[1, 22], [math.sin(t), math.cos(t), 0.0], atol=1e-12)
    # The normal is perpendicular to the chord between neighbouring rows of the curved tip.
    for row in range(5, 7):
        chord = tactile.CELL_POS[0, 3 * row + 4] - tactile.CELL_POS[0, 3 * row + 1]
        mean_n = tactile.CELL_NORMAL[0, 3 * row + 1] + tactile.CELL_NORMAL[0, 3 * row + 4]
        assert abs(np.dot(chord / np.linalg.norm(chord), mean_n / np.linalg.norm(mean_n))) < 0.05
    # Palm: 5-7-7-5, in the plane z = PALM_SURFACE_Z, normal +z, box x +-38, y +-20.75 mm.
    np.testing.assert_allclose(pos_mm[PAD_PALM, [0, 5, 12, 19], 1], [15.9, 5.3, -5.3, -15.9])
    np.testing.assert_allclose(pos_mm[PAD_PALM, [4, 11, 18, 23], 0], [-22.0, -33.0, -33.0, -22.0])
    np.testing.assert_allclose(tactile.CELL_POS[PAD_PALM, :, 2], robot.PALM_SURFACE_Z)
    np.testing.assert_allclose(tactile.CELL_NORMAL[PAD_PALM], np.tile([0.0, 0.0, 1.0], (CELLS, 1)))
    np.testing.assert_allclose(tactile.PAD_LO[PAD_PALM] * 1e3, [-38.0, -20.75, 77.5])
    np.testing.assert_allclose(tactile.PAD_HI[PAD_PALM] * 1e3, [38.0, 20.75, 77.5])
    np.testing.assert_allclose(tactile.PAD_LO[0] * 1e3, [19.5, 2.13 - 1.49 * math.sin(t), -7.55], atol=1e-9)
    assert k.__all__ == [] and "kernels" not in sys.modules


# --------------------------------------------------------------------------------------------------
# Tactile pressure: synthesis, sampling, integration
# --------------------------------------------------------------------------------------------------


def test_synthesis_matches_reference():
    """Compare the true cell pressures of 64 random worlds with the NumPy reference."""
    rng = np.random.default_rng(1)
    n = 64
    contacts = random_contacts(rng, n)
    s = Sensors(SensorCfg(**QUIET), n, device=DEVICE)
    finger_sigma = rng.uniform(0.002, 0.008, n)
    palm_sigma = rng.uniform(0.004, 0.010, n)
    margin = rng.uniform(0.0, 0.006, n)
    s.set_world_param("tactile_spread_sigma_finger_m", finger_sigma)
    s.set_world_param("tactile_spread_sigma_palm_m", palm_sigma)
    s.set_world_param("tactile_margin_m", margin)
    s.step(make_signals(n, **contacts))
    sigma = np.stack([finger_sigma] * 3 + [palm_sigma], axis=1).astype(np.float32)
    expected = ref_synthesize(contacts, sigma, margin.astype(np.float32))
    got = s.tactile_true_pressure.numpy()
    assert np.count_nonzero(expected) > 2000 and np.count_nonzero(expected.sum(axis=2) == 0) > 20
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6 * expected.max())


def test_sampling_matches_reference_without_noise():
    """Compare sampled readings (offset, quantisation, saturation) with a float32 NumPy reference."""
    rng = np.random.default_rng(2)
    n = 64
    s = Sensors(SensorCfg(**QUIET), n, device=DEVICE)
    offset = rng.uniform(-0.5, 0.5, (n, PAD_COUNT, CELLS))
    res = rng.choice([1.0 / 256.0, 1.0 / 128.0, 0.01], n)
    top = rng.uniform(4.0, 16.0, n)
    s.set_world_param("tactile_offset_n_cm2", offset)
    s.set_world_param("tactile_resolution_n_cm2", res)
    s.set_world_param("tactile_range_n_cm2", top)
    contacts = random_contacts(rng, n)
    contacts["contact_force_n"] *= 3.0  # drive some cells into saturation
    s.step(make_signals(n, **contacts))
    true = s.tactile_true_pressure.numpy()
    x = true + offset.astype(np.float32)
    expected = np.clip(quantize_f32(x, res.astype(np.float32)[:, None, None]),
                       0.0, top.astype(np.float32)[:, None, None])  # fmt: skip
    got = s.tactile_pressure.numpy()
    assert np.any(got == top.astype(np.float32)[:, None, None]) and np.any(got == 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(s.tactile_pad_pose.numpy(), contacts["pad_pose"])


def launch_integrate(pressure, tare, poses, threshold, sample_time):
    n = pressure.shape[0]
    lay = tactile.bake_tactile_layout(DEVICE)
    arr = lambda a, dt=wp.float32: wp.array(a, dtype=dt, device=DEVICE)  # noqa: E731
    out = dict(
        force=wp.zeros((n, PAD_COUNT), dtype=wp.float32, device=DEVICE),
        centroid_pad=wp.zeros((n, PAD_COUNT), dtype=wp.vec3, device=DEVICE),
        centroid=wp.zeros((n, PAD_COUNT), dtype=wp.vec3, device=DEVICE),
        contact=wp.zeros((n, PAD_COUNT), dtype=wp.int32, device=DEVICE),
        estimate_time=wp.zeros((n, PAD_COUNT), dtype=wp.float32, device=DEVICE),
    )
    wp.launch(
        k.integrate_pad_pressure_kernel,
        dim=(n, PAD_COUNT),
        inputs=[lay.cell_pos, lay.cell_area_cm2,
                arr(pressure.astype(np.float32)), arr(tare.astype(np.float32)),
                arr(poses, wp.transform), arr(sample_time.astype(np.float32)),
                arr(threshold.astype(np.float32)), CLOCK_TACTILE],  # fmt: skip
        outputs=list(out.values()),
        device=DEVICE,
    )
    return {name: a.numpy() for name, a in out.items()}


def test_integration_matches_reference():
    """Compare the force / centre-of-pressure estimate of 64 random worlds with the NumPy reference."""
    rng = np.random.default_rng(3)
    n = 64
    pressure = rng.uniform(0.0, 4.0, (n, PAD_COUNT, CELLS)) * (rng.random((n, PAD_COUNT, CELLS)) < 0.5)
    pressure[:3] = 0.0  # empty pads
    tare = rng.uniform(0.0, 0.5, (n, PAD_COUNT, CELLS))
    poses = random_poses(rng, (n, PAD_COUNT))
    threshold = rng.uniform(0.0, 8.0, (n, PAD_COUNT))
    sample_time = rng.uniform(0.0, 10.0, (n, 4))
    got = launch_integrate(pressure, tare, poses, threshold, sample_time)
    force, c_pad, c_world, flag = ref_integrate(pressure.astype(np.float32), tare.astype(np.float32), poses,
                                                threshold.astype(np.float32))  # fmt: skip
    assert 0 < flag.sum() < flag.size
    np.testing.assert_allclose(got["force"], force, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(got["contact"], flag)
    np.testing.assert_allclose(got["centroid_pad"], c_pad, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(got["centroid"], c_world, rtol=1e-5, atol=1e-6)
    tactile_time = sample_time[:, CLOCK_TACTILE].astype(np.float32)
    np.testing.assert_array_equal(got["estimate_time"], np.repeat(tactile_time[:, None], PAD_COUNT, 1))


def test_uniform_pressure_integrates_to_total_area():
    """Integrate a uniform 2.5 N/cm^2 on every cell into 2.5 x total pad area, centred on the palm."""
    n = 2
    pressure = np.full((n, PAD_COUNT, CELLS), 2.5)
    got = launch_integrate(pressure, np.zeros_like(pressure), identity_poses((n, PAD_COUNT)),
                           np.zeros((n, PAD_COUNT)), np.zeros((n, 4)))  # fmt: skip
    # 2.5 N/cm^2 x 5.13804 cm^2 = 12.8451 N per fingertip, x 23.28 cm^2 = 58.2 N on the palm.
    np.testing.assert_allclose(got["force"], [[12.8451, 12.8451, 12.8451, 58.2]] * n, rtol=1e-6)
    palm_centre = [[0.0, 0.0, robot.PALM_SURFACE_Z]] * n
    np.testing.assert_allclose(got["centroid_pad"][:, PAD_PALM], palm_centre, atol=1e-7)
    assert got["contact"].all()


@pytest.mark.parametrize(
    ("pad", "point", "force", "yaw"),
    [
        (PAD_FINGER1, (0.035, 0.0095, 0.001), 3.0, 0.7),
        (PAD_PALM, (0.005, -0.003, robot.PALM_SURFACE_Z), 10.0, -1.2),
    ],
)
def test_single_contact_force_recovered(pad, point, force, yaw):
    """Recover a contact's normal force through synthesis, sampling and integration within quantisation."""
    pose = [0.1, -0.2, 0.3, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    sig = single_contact(2, pad, point, force, pose)
    s = Sensors(SensorCfg(**QUIET), 2, device=DEVICE)
    s.step(sig)
    # Round-to-nearest errs by at most res/2 per cell: |F_est - F| <= sum_i A_i / 512.
    bound = tactile.PAD_AREA[pad] * 1e4 / 512.0  # 0.0100 N fingertip, 0.0455 N palm
    est = s.tactile_force.numpy()[:, pad]
    cell_force = s.tactile_true_pressure.numpy()[:, pad] * (tactile.CELL_AREA[pad] * 1e4)
    np.testing.assert_allclose(cell_force.sum(axis=1), force, rtol=1e-6)
    assert np.all(np.abs(est - force) <= bound + 1e-6 * force)
    assert np.all(np.abs(est - force) > 0.0)  # quantisation is really applied
    other_pads = [p for p in range(PAD_COUNT) if p != pad]
    assert np.all(s.tactile_contact.numpy()[:, pad] == 1)
    assert s.tactile_force.numpy()[:, other_pads].max() == 0
    # The centre of pressure lies within 1.5 mm of the contact, in the pad frame and in the world.
    np.testing.assert_allclose(s.tactile_centroid_pad.numpy()[:, pad], [point] * 2, atol=1.5e-3)
    world_point = apply_pose(np.array(pose), np.array(point))
    np.testing.assert_allclose(s.tactile_centroid.numpy()[:, pad], [world_point] * 2, atol=1.5e-3)


def test_contact_off_pad_gives_zero():
    """Give zero pressure for contacts on the back of a finger, beside the palm pad, or with pad -1."""
    n = 4
    sig = make_signals(n)
    cp = np.full((n, MAX_CONTACTS), PAD_NONE, np.int32)
    pts = np.zeros((n, MAX_CONTACTS, 3), np.float32)
    f = np.zeros((n, MAX_CONTACTS), np.float32)
    cp[0, 0], pts[0, 0] = PAD_FINGER1, (0.035, -0.0095, 0.0)  # back of the finger (19 mm from the pad)
    cp[1, 0], pts[1, 0] = PAD_PALM, (0.0415, 0.0, robot.PALM_SURFACE_Z)  # 3.5 mm beyond the palm box
    cp[2, 0], pts[2, 0] = PAD_NONE, (0.0, 0.0, robot.PALM_SURFACE_Z)  # on the palm pad, but no pad id
    cp[3, 0], pts[3, 0] = PAD_PALM, (0.0, 0.0, robot.PALM_SURFACE_Z)  # valid, but beyond contact_count
    f[:, 0] = 5.0
    count = np.array([1, 1, 1, 0], np.int32)
    fill(sig, contact_count=count, contact_pad=cp, contact_point=pts, contact_force_n=f)
    s = Sensors(SensorCfg(**QUIET), n, device=DEVICE)
    s.step(sig)
    assert np.all(s.tactile_true_pressure.numpy() == 0.0) and np.all(s.tactile_force.numpy() == 0.0)
    # Inside the margin (2.5 mm outside the box) the same palm contact counts.
    pts[1, 0] = (0.0405, 0.0, robot.PALM_SURFACE_Z)
    fill(sig, contact_point=pts)
    s.reset()
    s.step(sig)
    assert s.tactile_true_pressure.numpy()[1, PAD_PALM].sum() > 0.0


@pytest.mark.parametrize(
    ("pad", "point"),
    [(PAD_PALM, (0.0405, 0.0, robot.PALM_SURFACE_Z)), (PAD_PALM, (-0.030, 0.022, robot.PALM_SURFACE_Z)),
     (PAD_FINGER1, (0.017, 0.0095, 0.009)), (PAD_FINGER1, (0.057, 0.0, 0.0))],
)  # fmt: skip
def test_force_conserved_near_pad_edge(pad, point):
    """Conserve the contact force (sum of cell forces) for contacts at and just beyond the pad's edge."""
    sig = single_contact(1, pad, point, 4.0)
    s = Sensors(SensorCfg(**QUIET, tactile_margin_m=0.004), 1, device=DEVICE)
    s.step(sig)
    cell_force = s.tactile_true_pressure.numpy()[0, pad] * tactile.CELL_AREA[pad] * 1e4
    np.testing.assert_allclose(cell_force.sum(), 4.0, rtol=2e-6)
    assert cell_force.max() > 0.5


def test_tare_removes_offset():
    """Remove a per-cell offset by the start-up tare; report drift until the next tare."""
    n = 2
    s = Sensors(SensorCfg(**QUIET, tactile_offset_n_cm2=0.5), n, device=DEVICE)
    sig = make_signals(n)
    s.step(sig)
    np.testing.assert_allclose(s.tactile_pressure.numpy(), 0.5)
    np.testing.assert_array_equal(s.tactile_force.numpy(), 0.0)
    s.set_world_param("tactile_offset_n_cm2", np.array([0.75, 0.5]))  # world 0 drifts by 0.25 N/cm^2
    fill(sig, time=np.full(n, 0.025, np.float32))
    s.step(sig)
    np.testing.assert_allclose(s.tactile_force.numpy()[0], 0.25 * tactile.PAD_AREA * 1e4, rtol=1e-6)
    np.testing.assert_array_equal(s.tactile_force.numpy()[1], 0.0)
    s.tare(from_reading=True)
    fill(sig, time=np.full(n, 0.05, np.float32))
    s.step(sig)
    np.testing.assert_array_equal(s.tactile_force.numpy(), 0.0)


def test_unloaded_pad_reads_zero_on_average():
    """Tare at start-up on unloaded, noisy pads (zero offset: the reading clips at 0): the force reads 0 +- noise."""
    n = 256
    s = Sensors(SensorCfg(), n, device=DEVICE, seed=11)  # default noise 0.05 N/cm^2, offset 0
    sig = make_signals(n)
    forces = []
    for tick in range(8):
        fill(sig, time=np.full(n, 0.025 * tick, np.float32))
        s.step(sig)
        forces.append(s.tactile_force.numpy().copy())
    f = np.stack(forces)  # (8, n, 4)
    # The clip at 0 makes each cell's mean sigma/sqrt(2 pi) = 0.01995 N/cm^2; the tare is that mean.
    np.testing.assert_allclose(s.tactile_tare.numpy(), 0.05 / math.sqrt(2 * math.pi), rtol=2e-3)
    for p in range(PAD_COUNT):
        x = f[:, :, p].ravel()
        sem = x.std() / math.sqrt(x.size)
        assert abs(x.mean()) < 4 * sem + 1e-3, (p, x.mean(), sem)
    # the old estimate, sum_i max(0, p_i - offset) A_i, read high by ~ sigma / sqrt(2 pi) x pad area
    old = (np.maximum(s.tactile_pressure.numpy() - 0.0, 0.0) * tactile.CELL_AREA * 1e4).sum(axis=2).mean(axis=0)
    assert old[0] > 0.08 and old[PAD_PALM] > 0.35


def test_tactile_noise_level():
    """Give per-cell reading noise of the configured sigma, unbiased, on an offset pad."""
    n = 64
    s = Sensors(SensorCfg(tactile_offset_n_cm2=2.0, tactile_noise_sigma_n_cm2=0.05), n, device=DEVICE, seed=5)
    s.step(make_signals(n))
    x = s.tactile_pressure.numpy() - 2.0
    assert abs(x.mean()) < 0.003 and abs(x.std() / 0.05 - 1.0) < 0.05
    assert np.count_nonzero(x[0] != x[1]) > 80  # worlds draw independent noise


# --------------------------------------------------------------------------------------------------
# Wrist F/T
# --------------------------------------------------------------------------------------------------


def ft_reading(wrench, pose=None, **cfg) -> np.ndarray:
    n = 1
    sig = make_signals(n, wrist_wrench=np.asarray([wrench], np.float32))
    if pose is not None:
        fill(sig, sensor_pose=np.asarray([pose], np.float32))
    s = Sensors(SensorCfg(**{**QUIET, **cfg}), n, device=DEVICE)
    s.step(sig)
    return s.ft_wrench.numpy()[0]


def test_ft_quantization_and_saturation():
    """Round each axis to its resolution and clip it to the datasheet range."""
    got = ft_reading([0.123, -0.123, 200.0, 0.00224, -5.0, -0.0030])
    # 0.123 / 0.05 = 2.46 -> 0.10; 200 N -> 135 N; 0.00224 / 0.0015 = 1.49 -> 0.0015; -5 -> -2.75.
    np.testing.assert_allclose(got, [0.10, -0.10, 135.0, 0.0015, -2.75, -0.0030], rtol=1e-6)
    got = ft_reading([0.123, 0.0, -135.05, 0.0, 0.0, 0.0], ft_bias=(0.5, 0.0, -10.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(got, [0.60, 0.0, -135.0, 0.0, 0.0, 0.0], rtol=1e-6)


def test_ft_rotation_of_sensor_frame():
    """Rotate the reading by R^T when the sensing frame is rotated (90 deg about z, and at random)."""
    h = math.sqrt(0.5)
    # Values on the quantisation grid (0.05 N, 0.08 N, 1.5 mN m) so only the rotation shows.
    got = ft_reading([1.0, 2.0, 3.2, 0.15, 0.3, 0.45], pose=[0, 0, 0, 0, 0, h, h])
    np.testing.assert_allclose(got, [2.0, -1.0, 3.2, 0.3, -0.15, 0.45], atol=1e-6)
    rng = np.random.default_rng(4)
    pose = random_poses(rng, (1,))[0]
    wrench = np.array([10.0, -20.0, 30.0, 0.5, -1.0, 1.5])
    expected = ref_ft_unquantized(wrench[None], pose[None], np.zeros((1, 6)))[0]
    assert np.all(np.abs(ft_reading(wrench, pose=pose) - expected) <= robot.FT_RESOLUTION / 2 + 1e-5)


def test_ft_matches_reference():
    """Compare 64 random F/T readings (rotation, bias, quantisation, saturation) with the reference."""
    rng = np.random.default_rng(5)
    n = 64
    wrench = rng.uniform(-1.3, 1.3, (n, 6)) * robot.FT_RANGE
    poses = random_poses(rng, (n,))
    bias = rng.uniform(-0.1, 0.1, (n, 6)) * robot.FT_RANGE
    res = robot.FT_RESOLUTION * rng.choice([1.0, 0.5, 2.0], (n, 1))
    s = Sensors(SensorCfg(**QUIET), n, device=DEVICE)
    s.set_world_param("ft_bias", bias)
    s.set_world_param("ft_resolution", res)
    s.step(make_signals(n, wrist_wrench=wrench.astype(np.float32), sensor_pose=poses))
    x = ref_ft_unquantized(wrench.astype(np.float32).astype(np.float64), poses, bias.astype(np.float32))
    res32 = res.astype(np.float32).astype(np.float64)
    top = robot.FT_RANGE.astype(np.float32).astype(np.float64)
    expected = np.clip(np.round(x / res32) * res32, -top, top)
    got = s.ft_wrench.numpy()
    # float32 vs float64 rotation may flip a value lying within 1e-3 LSB of a rounding boundary.
    near_boundary = np.abs(np.abs(x / res32) % 1.0 - 0.5) < 1e-3
    one_lsb = near_boundary & (np.abs(got - expected) <= 1.001 * res32)
    ok = np.isclose(got, expected, rtol=1e-5, atol=1e-7) | one_lsb
    assert ok.all(), np.argwhere(~ok)
    assert np.any(np.abs(got) == top) and np.count_nonzero(np.abs(got) < top) > n * 4


# --------------------------------------------------------------------------------------------------
# Encoders and clocks
# --------------------------------------------------------------------------------------------------


def test_encoders_match_reference():
    """Compare sampled q and the velocity estimate of 64 worlds at random rates with the reference."""
    rng = np.random.default_rng(6)
    n, steps, dt = 64, 40, 1e-3
    arm_rate = rng.uniform(60.0, 1000.0, n)
    arm_rate[:2] = (500.0, 1000.0)
    hand_rate = rng.uniform(40.0, 400.0, n)
    hand_rate[:2] = (100.0, 250.0)
    cutoff = rng.choice([180.0, 60.0, 0.0], n)
    s = Sensors(SensorCfg(), n, device=DEVICE)
    s.set_world_param("arm_encoder_rate_hz", arm_rate)
    s.set_world_param("hand_encoder_rate_hz", hand_rate)
    s.set_world_param("arm_velocity_cutoff_rad_s", cutoff)
    times = np.array([np.float32(i * dt) for i in range(steps)], np.float32)
    t = times.astype(np.float64)[:, None, None]
    arm = (rng.uniform(-2, 2, (n, 7)) + rng.uniform(-1, 1, (n, 7)) * np.sin(rng.uniform(5, 30, (n, 7)) * t))
    hand = (rng.uniform(0, 2, (n, 8)) + rng.uniform(-1, 1, (n, 8)) * np.sin(rng.uniform(5, 30, (n, 8)) * t))
    arm, hand = arm.astype(np.float32), hand.astype(np.float32)
    sig = make_signals(n)
    got = {name: np.zeros((steps, n, dof), np.float32) for name, dof in
           (("arm_q", 7), ("arm_qd", 7), ("hand_q", 8), ("hand_qd", 8))}  # fmt: skip
    for i in range(steps):
        fill(sig, time=np.full(n, times[i], np.float32), arm_q=arm[i], hand_q=hand[i])
        s.step(sig)
        for name in got:
            got[name][i] = getattr(s, name).numpy()
    arm_res = np.tile(np.array(ARM_ENCODER_RESOLUTION, np.float32), (n, 1))
    hand_res = np.tile(np.array(HAND_ENCODER_RESOLUTION, np.float32), (n, 1))
    q_ref, qd_ref = ref_encoders(times, arm, arm_rate.astype(np.float32), arm_res, cutoff.astype(np.float32))
    no_filter = np.zeros(n, np.float32)
    hq_ref, hqd_ref = ref_encoders(times, hand, hand_rate.astype(np.float32), hand_res, no_filter)
    np.testing.assert_array_equal(got["arm_q"], q_ref)
    np.testing.assert_array_equal(got["hand_q"], hq_ref)
    scale = np.abs(qd_ref).max()
    np.testing.assert_allclose(got["arm_qd"], qd_ref, rtol=1e-5, atol=1e-5 * scale)
    np.testing.assert_allclose(got["hand_qd"], hqd_ref, rtol=1e-5, atol=1e-5 * np.abs(hqd_ref).max())
    assert np.count_nonzero(qd_ref) > steps * n * 7 // 2


def test_sample_and_hold_clocks():
    """Change a 40 Hz reading exactly at multiples of 25 ms (1 ms steps), timestamped at the sample."""
    n, steps = 2, 101
    s = Sensors(SensorCfg(**QUIET), n, device=DEVICE)
    s.set_world_param("tactile_rate_hz", np.array([40.0, 100.0]))
    sig = single_contact(n, PAD_PALM, (0.0, 0.0, robot.PALM_SURFACE_Z), 1.0)
    names = ("tactile_force", "tactile_time", "tactile_estimate_time", "arm_q", "arm_time",
             "hand_q", "hand_time", "ft_wrench", "ft_time")  # fmt: skip
    hist = {name: [] for name in names}
    times = np.array([np.float32(i * 1e-3) for i in range(steps)], np.float32)
    for i in range(steps):
        f = np.zeros((n, MAX_CONTACTS), np.float32)
        f[:, 0] = 1.0 + 0.1 * i
        wrench = np.zeros((n, 6), np.float32)
        wrench[:, 0] = 0.1 * i
        ramp = np.float32(0.01 * i)
        fill(sig, time=np.full(n, times[i], np.float32), contact_force_n=f, wrist_wrench=wrench,
             arm_q=np.full((n, 7), ramp, np.float32), hand_q=np.full((n, 8), ramp, np.float32))  # fmt: skip
        s.step(sig)
        for name in hist:
            hist[name].append(getattr(s, name).numpy().copy())
    h = {name: np.array(v) for name, v in hist.items()}

    def sample_steps(value, world):
        changed = np.any((value[1:, world] != value[:-1, world]).reshape(steps - 1, -1), axis=1)
        return [0] + list(np.nonzero(changed)[0] + 1)

    for world, period_steps in ((0, 25), (1, 10)):
        expected = list(range(0, steps, period_steps))
        assert sample_steps(h["tactile_force"], world) == expected
        held_time = times[np.array(expected)].repeat(period_steps)[:steps]
        np.testing.assert_array_equal(h["tactile_time"][:, world], held_time)
        np.testing.assert_array_equal(h["tactile_estimate_time"][:, world, PAD_PALM], held_time)
    for name, time_name, period_steps in (
        ("arm_q", "arm_time", 2), ("hand_q", "hand_time", 10), ("ft_wrench", "ft_time", 2)
    ):  # fmt: skip
        expected = list(range(0, steps, period_steps))
        assert sample_steps(h[name], 0) == expected, name
        held_time = times[np.array(expected)].repeat(period_steps)[:steps]
        np.testing.assert_array_equal(h[time_name][:, 0], held_time)
    np.testing.assert_allclose(h["tactile_force"][25, 0, PAD_PALM], 3.5, atol=0.05)
    # reset(): the next step samples at once, whatever the time.
    s.reset()
    fill(sig, time=np.full(n, 0.2003, np.float32))
    s.step(sig)
    np.testing.assert_array_equal(s.sample_count.numpy(), 1)
    np.testing.assert_array_equal(s.tactile_time.numpy(), np.float32(0.2003))


# --------------------------------------------------------------------------------------------------
# Determinism and batching
# --------------------------------------------------------------------------------------------------

NOISY = dict(arm_encoder_noise_sigma_rad=1e-3, hand_encoder_noise_sigma_rad=1e-3)
OUTPUTS = ("arm_q", "arm_qd", "hand_q", "hand_qd", "ft_wrench",
           "tactile_pressure", "tactile_force", "tactile_centroid")  # fmt: skip


def noisy_inputs(rng: np.random.Generator, world_count: int) -> dict[str, np.ndarray]:
    """Random seam inputs for every sensor."""
    return dict(random_contacts(rng, world_count),
                wrist_wrench=rng.uniform(-20, 20, (world_count, 6)).astype(np.float32),
                sensor_pose=random_poses(rng, (world_count,)),
                arm_q=rng.uniform(-1, 1, (world_count, 7)).astype(np.float32),
                hand_q=rng.uniform(0, 1, (world_count, 8)).astype(np.float32))  # fmt: skip


def run_noisy(arrays: dict[str, np.ndarray], seed: int, steps: int = 3, sigma=None):
    """Run Sensors with every noise source on; return the outputs as NumPy after each step."""
    world_count = len(arrays["contact_count"])
    s = Sensors(SensorCfg(**NOISY), world_count, device=DEVICE, seed=seed)
    if sigma is not None:
        s.set_world_param("tactile_noise_sigma_n_cm2", sigma)
    sig = make_signals(world_count, **arrays)
    out = []
    for i in range(steps):
        fill(sig, time=np.full(world_count, np.float32(0.025 * i), np.float32))
        s.step(sig)
        out.append({name: getattr(s, name).numpy().copy() for name in OUTPUTS})
    return out


def test_same_seed_is_bit_identical_and_seed_matters():
    """Give bit-identical outputs for the same seed, and different noise for another seed."""
    arrays = noisy_inputs(np.random.default_rng(7), 8)
    a, b, c = run_noisy(arrays, seed=11), run_noisy(arrays, seed=11), run_noisy(arrays, seed=12)
    for step_a, step_b, step_c in zip(a, b, c):
        for name in OUTPUTS:
            np.testing.assert_array_equal(step_a[name], step_b[name])
        for name in ("arm_q", "hand_q", "ft_wrench", "tactile_pressure"):
            assert np.any(step_a[name] != step_c[name]), name
    # Successive samples draw fresh noise.
    assert np.any(a[1]["tactile_pressure"] != a[2]["tactile_pressure"])


def test_perturbing_world_k_changes_only_world_k():
    """Change only world 3's outputs when world 3's inputs and noise level change."""
    kw = 3
    arrays = noisy_inputs(np.random.default_rng(8), 8)
    arrays["contact_count"][kw] = 6
    arrays["contact_pad"][kw, :6] = (0, 1, 2, 3, 0, 3)
    moved = {name: v.copy() for name, v in arrays.items()}
    moved["contact_force_n"][kw] += 0.5
    for name in ("wrist_wrench", "arm_q", "hand_q"):
        moved[name][kw] += 0.05
    sigma = np.full(8, 0.05)
    sigma[kw] = 0.2
    base, pert = run_noisy(arrays, seed=3), run_noisy(moved, seed=3, sigma=sigma)
    others = [w for w in range(8) if w != kw]
    for step_base, step_pert in zip(base, pert):
        for name in OUTPUTS:
            np.testing.assert_array_equal(step_base[name][others], step_pert[name][others])
        for name in ("arm_q", "hand_q", "ft_wrench", "tactile_pressure", "tactile_force"):
            assert np.any(step_base[name][kw] != step_pert[name][kw]), name


def test_world_noise_independent_of_world_count():
    """Give worlds 0-3 the same noisy outputs in a batch of 4 and in a batch of 8."""
    arrays8 = noisy_inputs(np.random.default_rng(9), 8)
    arrays4 = {name: v[:4].copy() for name, v in arrays8.items()}
    big, small = run_noisy(arrays8, seed=5), run_noisy(arrays4, seed=5)
    for step_big, step_small in zip(big, small):
        for name in OUTPUTS:
            np.testing.assert_array_equal(step_big[name][:4], step_small[name])


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("tactile_rate_hz", -1.0, r"tactile_rate_hz: expected a finite number > 0 and <= 100000 Hz, got -1.0"),
        ("arm_encoder_rate_hz", 0.0, r"arm_encoder_rate_hz: expected a finite number > 0 and <= 100000 Hz, got 0.0"),
        ("ft_rate_hz", float("nan"), r"ft_rate_hz: expected a finite number"),
        ("tactile_noise_sigma_n_cm2", -0.01, r"tactile_noise_sigma_n_cm2: expected a finite number >= 0 and <= 100 N/cm\^2, got -0.01"),
        ("ft_noise_sigma", (-0.1, 0, 0, 0, 0, 0), r"ft_noise_sigma\[0\]: expected a finite number >= 0 and <= 1000 N, N m, got -0.1"),
        ("ft_bias", (0.0,) * 5, r"ft_bias: expected length 6, got 5"),
        ("arm_encoder_resolution_rad", (1e-4,) * 6, r"arm_encoder_resolution_rad: expected length 7, got 6"),
        ("tactile_spread_sigma_palm_m", 0.0, r"tactile_spread_sigma_palm_m: expected a finite number > 0 and <= 0.1 m, got 0.0"),
        ("tactile_margin_m", -1e-3, r"tactile_margin_m: expected a finite number >= 0 and <= 0.1 m, got -0.001"),
    ],
)
def test_cfg_validation(field, value, match):
    """Reject bad SensorCfg values with a ValueError naming the field, the bound and the value."""
    with pytest.raises(ValueError, match=match):
        SensorCfg(**{field: value})


def test_world_param_validation():
    """Reject unknown names, wrong shapes and out-of-bound per-world values; accept broadcast shapes."""
    s = Sensors(SensorCfg(), 4, device=DEVICE)
    with pytest.raises(ValueError, match=r"tactile_rate_hz: expected shape \(4,\), got \(3,\)"):
        s.set_world_param("tactile_rate_hz", np.ones(3))
    with pytest.raises(ValueError, match=r"tactile_rate_hz: expected > 0, got -5.0"):
        s.set_world_param("tactile_rate_hz", np.array([40.0, -5.0, 40.0, 40.0]))
    with pytest.raises(ValueError, match=r"ft_noise_sigma: expected >= 0, got -1.0"):
        s.set_world_param("ft_noise_sigma", -np.ones(4))
    with pytest.raises(ValueError, match=r"ft_bias: expected shape \(4,\) or \(4, 6\), got \(4, 5\)"):
        s.set_world_param("ft_bias", np.zeros((4, 5)))
    with pytest.raises(ValueError, match=r"name: expected one of .*got 'tactile_rate'"):
        s.set_world_param("tactile_rate", np.ones(4))
    with pytest.raises(ValueError, match=r"world_count: expected an integer >= 1, got 0"):
        Sensors(SensorCfg(), 0, device=DEVICE)
    with pytest.raises(ValueError, match=r"signals.world_count: expected 4, got 2"):
        s.step(EngineSignals.allocate(2, DEVICE))
    s.set_world_param("ft_bias", np.arange(4.0))
    np.testing.assert_array_equal(s.get_world_param("ft_bias")[:, 5], np.arange(4.0))
    s.set_world_param("tactile_spread_sigma_finger_m", np.full(4, 0.004))
    np.testing.assert_allclose(s.get_world_param("tactile_spread_sigma_finger_m"), 0.004)
    np.testing.assert_allclose(s._tactile_spread.numpy(), [[0.004, 0.004, 0.004, 0.006]] * 4)
    np.testing.assert_allclose(s._clock_rate.numpy()[:, [CLOCK_ARM, CLOCK_HAND, CLOCK_FT, CLOCK_TACTILE]],
                               [[500.0, 100.0, 500.0, 40.0]] * 4)  # fmt: skip
