"""The person as a human arm: the Warp kernel against its NumPy reference, world independence, a
static pull (f = K d), the unit excursion profile and the per-world sweep parameters."""

import dataclasses

import numpy as np
import pytest
import warp as wp
from wamhand_warp.kernels import person as person_k

from wamhand_warp.spatial import matrix_to_quat
from wamhand_warp.tasks.case_study import person as pm
from wamhand_warp.tasks.case_study.scenario import PersonCfg, ScenarioCfg


def _random_rot(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _batch(rng, w=64, block=4):
    b = {
        "shape": rng.normal(size=(block, w, 3)),
        "rate": rng.normal(size=(block, w, 3)),
        "engaged": rng.integers(0, 4, size=(block, w)),
        "hd": rng.normal(scale=0.3, size=(block, w, 3)),
        "hvd": rng.normal(scale=0.1, size=(block, w, 3)),
        "obj": np.concatenate([rng.normal(scale=0.3, size=(w, 3)), _random_rot(rng, w)], 1),
        "twist": rng.normal(scale=0.2, size=(w, 6)),
        "palm": np.concatenate([rng.normal(scale=0.3, size=(w, 3)), _random_rot(rng, w)], 1),
        "k": rng.uniform(100, 800, w), "d": rng.uniform(5, 25, w), "e": rng.uniform(0.0, 0.05, w),
        "grab": rng.normal(scale=0.01, size=(w, 3)), "grab_id": rng.integers(0, 4, size=w),
    }  # fmt: skip
    b["in_palm"], b["handle"] = np.array([0.01, -0.02, 0.12]), np.array([0.085, 0.0, 0.0])
    # put half the objects near their grasp place (held), the rest far (the person lets go)
    from wamhand_warp.spatial import quat_to_matrix

    place = b["palm"][:, :3] + np.einsum("wij,j->wi", quat_to_matrix(b["palm"][:, 3:]), b["in_palm"])
    near = np.arange(w) % 2 == 0
    b["obj"][near, :3] = place[near] + rng.normal(scale=0.005, size=(near.sum(), 3))
    return b


def _kernel(b, row, release=0.03):
    f32 = lambda x: wp.array(np.asarray(x, np.float32), dtype=wp.float32)
    w = b["k"].size
    grab = wp.array(b["grab"].astype(np.float32), dtype=wp.vec3)
    grab_id = wp.array(b["grab_id"].astype(np.int32), dtype=wp.int32)
    wrench = wp.zeros((w, 6), dtype=wp.float32)
    off = wp.zeros(w, dtype=wp.vec3)
    wp.launch(person_k.person_arm_kernel, dim=w, inputs=[
        f32(b["shape"]), f32(b["rate"]), wp.array(b["engaged"].astype(np.int32), dtype=wp.int32), f32(b["hd"]),
        f32(b["hvd"]), wp.array([row], dtype=wp.int32), wp.array(b["obj"].astype(np.float32), dtype=wp.transform),
        f32(b["twist"]), wp.array(b["palm"].astype(np.float32), dtype=wp.transform), wp.vec3(*b["in_palm"]),
        wp.vec3(*b["handle"]), release, f32(b["k"]), f32(b["d"]), f32(b["e"]), grab, grab_id,
    ], outputs=[wrench, off], device="cpu")  # fmt: skip
    return wrench.numpy(), off.numpy(), grab.numpy(), grab_id.numpy()


def _reference(b, row, release=0.03):
    return pm.arm_wrench(b["shape"][row], b["rate"][row], b["engaged"][row], b["hd"][row], b["hvd"][row], b["obj"],
                         b["twist"], b["palm"], b["in_palm"], b["handle"], release, b["k"], b["d"], b["e"], b["grab"],
                         b["grab_id"])  # fmt: skip


def test_arm_kernel_matches_numpy_reference_on_64_random_worlds():
    rng = np.random.default_rng(12)
    b = _batch(rng)
    for row in range(4):
        got = _kernel(b, row)
        ref = _reference(b, row)
        np.testing.assert_allclose(got[0], ref[0], rtol=2e-4, atol=2e-4)
        np.testing.assert_allclose(got[1], ref[1], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(got[2], ref[2], rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(got[3], ref[3])
    # the batch exercises every branch: holding, letting go (far), not engaged, a new grab
    f = np.linalg.norm(ref[0][:, :3], axis=1)
    eng = b["engaged"][3] > 0
    assert (f[eng & (np.arange(64) % 2 == 0)] > 0).all() and (f[~eng] == 0).all() and (f[np.arange(64) % 2 == 1] == 0).all()
    assert ((b["grab_id"] != b["engaged"][3]) & eng).any()


def test_arm_kernel_world_independence():
    """Perturbing world 4's inputs changes world 4's outputs only."""
    rng = np.random.default_rng(3)
    b = _batch(rng)
    before = _kernel(b, 1)
    b2 = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in b.items()}
    b2["k"][4] *= 2.0
    b2["obj"][4, :3] += 0.002
    b2["shape"][:, 4] += 0.3
    b2["engaged"][:, 4] = 2
    after = _kernel(b2, 1)
    for x, y in zip(before, after):
        diff = np.nonzero(np.any(np.asarray(x).reshape(64, -1) != np.asarray(y).reshape(64, -1), axis=1))[0]
        assert set(diff.tolist()) <= {4}
    assert np.any(before[0][4] != after[0][4])


def test_static_pull_gives_k_times_d():
    """Handle held still at its planned place, grabbed there, target offset d along a unit direction:
    the hand pulls with exactly K d along it, torque (R h) x f."""
    w = 3
    k = np.array([100.0, 300.0, 800.0])
    d = np.array([0.01, 0.02, 0.04])
    direction = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])
    rot = np.eye(3)
    obj = np.tile([0.5, 0.1, 0.8, *matrix_to_quat(rot)], (w, 1))
    handle = np.array([0.085, 0.0, 0.0])
    hd = obj[:, :3] + handle
    b = {"shape": direction[None], "rate": np.zeros((1, w, 3)), "engaged": np.ones((1, w), int), "hd": hd[None],
         "hvd": np.zeros((1, w, 3)), "obj": obj, "twist": np.zeros((w, 6)), "palm": obj.copy(), "k": k,
         "d": np.full(w, 15.0), "e": d, "grab": np.zeros((w, 3)), "grab_id": np.zeros(w, int),
         "in_palm": np.zeros(3), "handle": handle}  # fmt: skip
    wrench, off, grab, gid = _kernel(b, 0)
    np.testing.assert_allclose(wrench[:, :3], (k * d)[:, None] * direction, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(wrench[:, 3:], np.cross(handle, (k * d)[:, None] * direction), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(off, d[:, None] * direction, rtol=1e-6)
    np.testing.assert_allclose(grab, 0.0, atol=1e-6)
    assert (gid == 1).all()
    # a moving handle against a still target: damping force -D v
    b["twist"][:, :3] = [0.1, 0.0, 0.0]
    b["e"] = np.zeros(w)
    wrench, *_ = _kernel(b, 0)
    np.testing.assert_allclose(wrench[:, :3], np.tile([-1.5, 0.0, 0.0], (w, 1)), rtol=1e-5, atol=1e-6)


def test_unit_profile_has_the_force_pulses_timing_and_directions():
    cfg = ScenarioCfg()
    force = pm.push_profile(cfg, 4)
    unit = pm.push_profile(cfg, 4, unit=True)
    np.testing.assert_array_equal(unit.start, force.start)
    np.testing.assert_array_equal(unit.direction, force.direction)
    np.testing.assert_array_equal(unit.peak_force, 1.0)
    mid = unit.start + 0.5 * unit.duration
    shape, rate, engaged = pm.excursion_shape(unit, mid)
    np.testing.assert_allclose(np.linalg.norm(shape, axis=-1), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(engaged, np.arange(1, 7))
    # the rate is the time derivative of the shape (finite differences)
    t = unit.start[2] + 0.3 * unit.duration[2]
    h = 1e-6
    fd = (pm.excursion_shape(unit, t + h)[0] - pm.excursion_shape(unit, t - h)[0]) / (2 * h)
    np.testing.assert_allclose(pm.excursion_shape(unit, t)[1], fd, rtol=1e-6, atol=1e-8)
    for shape_name in pm.PUSH_SHAPES:
        u = np.linspace(0.01, 0.99, 7)
        fd = (pm.bump(u + h, shape_name) - pm.bump(u - h, shape_name)) / (2 * h)
        np.testing.assert_allclose(pm.bump_rate(u, shape_name), fd, rtol=1e-6, atol=1e-8)


def test_person_config_validation_and_world_params():
    with pytest.raises(ValueError, match="model: expected one of 'arm', 'force'"):
        PersonCfg(model="robot")
    with pytest.raises(ValueError, match="stiffness"):
        PersonCfg(stiffness=1.0)
    from wamhand_warp.sweep.spec import REGISTRY
    from wamhand_warp.tasks.case_study.variants import world_param

    assert REGISTRY["person_excursion"].paths == ("scenario.person.excursion",)
    assert REGISTRY["person_stiffness"].paths == ("scenario.person.stiffness",)
    assert world_param("scenario.person.excursion") == "person.excursion"
    with pytest.raises(ValueError, match="scenario.person.model: cannot vary per world"):
        world_param("scenario.person.model")
    assert dataclasses.replace(ScenarioCfg(), person=PersonCfg(model="force")).person.model == "force"


def test_sweep_variants_set_the_person_per_world_without_a_rebuild():
    """Two variants differing in person_excursion / person_stiffness: one batch, per-world arrays."""
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.variants import batch_of_variants

    base = ExperimentCfg(duration=0.05, record_scene=False)
    variants = [dataclasses.replace(base, scenario=dataclasses.replace(base.scenario, person=PersonCfg(excursion=e, stiffness=k)))
                for e, k in ((0.01, 300.0), (0.03, 800.0))]  # fmt: skip
    case = batch_of_variants(base, variants)
    np.testing.assert_allclose(case.person_params["excursion"].numpy(), [0.01, 0.03], rtol=1e-6)
    np.testing.assert_allclose(case.person_params["stiffness"].numpy(), [300.0, 800.0], rtol=1e-6)
    np.testing.assert_allclose(case.person_params["damping"].numpy(), [15.0, 15.0], rtol=1e-6)
    assert case.pushes.peak_force.shape == (2, 6) and np.all(case.pushes.peak_force == 1.0)  # unit excursion profile
    with pytest.raises(ValueError, match=r"scenario.person.excursion: expected numbers in \[0, 0.2\]"):
        case.set_world_param("person.excursion", [0.01, 0.5])
