"""The person in the case study: who pushes and pulls the object's handle during the free motion.

Owns the person's input models (``scenario.person.model``) and their NumPy references:

- ``"arm"`` (default): the person's hand is a *target* that moves through smooth, seeded excursions
  along every axis (the same seeded timing and directions as the force pulses) and pulls the handle
  through a human arm's endpoint stiffness and damping, ``f = K (x_t - x_h) + D (v_t - v_h)``
  (:func:`arm_wrench`; the Warp kernel is :func:`wamhand_warp.kernels.person.person_arm_kernel`).
  The handle force then emerges from the robot's compliance, as with a real person.
- ``"force"``: a pure force source, a sum of smooth bumps of force at the handle (:func:`push_force`,
  :func:`push_wrench`); it bypasses the wrist compliance (the grasp carries the whole wrench).

Human arm endpoint impedance (published): stiffness in a held posture about 100-800 N/m
(Mussa-Ivaldi, Hogan & Bizzi 1985, J Neurosci 5(10):2732-2743; Tsuji, Morasso, Goto & Ito 1995,
Biol Cybern 72:475-485; more with co-contraction), damping of the order of 10-20 N s/m (Tsuji et al.
1995). The defaults :data:`PERSON_STIFFNESS`, :data:`PERSON_DAMPING` are ESTIMATE values inside those
ranges; :data:`PERSON_EXCURSION` is calibrated (see its comment).

NumPy only. Poses are (..., 7): position then quaternion (x, y, z, w).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wamhand_warp.spatial import matrix_to_quat, quat_to_matrix
from wamhand_warp.tasks.case_study.scenario_cfg import (  # noqa: F401 (PERSON_*, PUSH_SHAPES: re-exported)
    PERSON_DAMPING,
    PERSON_EXCURSION,
    PERSON_MODELS,
    PERSON_STIFFNESS,
    PUSH_SHAPES,
    PushPulse,
    ScenarioCfg,
)

#: The six signed base axes the generated pulses cycle through (x, z compliant; y stiff).
_SIGNED_AXES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)

def _as_pose7(pose) -> np.ndarray:
    """(..., 7) [p, q xyzw] from (..., 7) or (..., 4, 4)."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape[-2:] == (4, 4):
        return np.concatenate([pose[..., :3, 3], matrix_to_quat(pose[..., :3, :3])], -1)
    if pose.shape[-1] != 7:
        raise ValueError(
            f"pose: expected (..., 7) [position, quaternion xyzw] or (..., 4, 4), got {pose.shape}"
        )
    return pose


@dataclass(frozen=True)
class PushProfile:
    """Pulses as arrays; leading shape B = () for one world or (W,) for per-world profiles."""

    start: np.ndarray  # B + (P,) [s]
    duration: np.ndarray  # B + (P,) [s]
    peak_force: np.ndarray  # B + (P,) [N]
    direction: np.ndarray  # B + (P, 3) unit, base frame
    shape: str = "raised_cosine"

    @property
    def count(self) -> int:
        return int(self.start.shape[-1])

    def pulses(self) -> tuple[PushPulse, ...]:
        """The pulses of a one-world profile as config entries."""
        if self.start.ndim != 1:
            raise ValueError("pulses: expected a one-world profile")
        return tuple(
            PushPulse(start=float(a), duration=float(b), peak_force=float(c), direction=tuple(map(float, d)))
            for a, b, c, d in zip(self.start, self.duration, self.peak_force, self.direction)
        )


def _rot_z(yaw) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _generate(cfg: ScenarioCfg, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x9E3779B9]))
    n = cfg.push.count
    lo, hi = cfg.push.window
    slot = (hi - lo) / max(n, 1)
    dur = rng.uniform(min(cfg.push.duration_range[0], slot), min(cfg.push.duration_range[1], slot), n)
    start = lo + slot * np.arange(n) + rng.uniform(0.0, 1.0, n) * (slot - dur)
    peak = rng.uniform(*cfg.push.force_range, n)
    order = np.concatenate([rng.permutation(6) for _ in range(-(-n // 6))])[:n] if n else np.zeros(0, int)
    axes = _SIGNED_AXES[order]
    # tilt each axis by a random angle <= jitter toward a random perpendicular direction
    tilt = rng.uniform(0.0, cfg.push.direction_jitter, n)
    helper = np.where(np.abs(axes[:, :1]) > 0.5, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(axes, helper)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(axes, u)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    perp = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    direction = np.cos(tilt)[:, None] * axes + np.sin(tilt)[:, None] * perp
    return start, dur, peak, direction


def push_profile(cfg: ScenarioCfg, seed: int | None = None, *, amplitude_scale=None, yaw=None,
                 unit: bool = False) -> PushProfile:  # fmt: skip
    """The person's pulses: ``cfg.push.pulses`` if given, else generated from ``seed`` (default
    ``cfg.push.seed``); then peak forces times ``amplitude_scale`` (default ``cfg.push.amplitude_scale``)
    and directions turned by ``yaw`` about base z (default ``cfg.push.yaw``). No pulses when
    ``push.enabled`` is False. Deterministic per seed.

    ``unit`` (the arm model): the same seeded timing and directions, but each pulse's "peak" is the
    dimensionless factor ``push.axis_scale[axis] * amplitude_scale`` on the hand's excursion (the
    drawn peak forces are not used; the random stream is drawn the same way, so timing and directions
    equal the force model's); an explicit pulse's factor is its ``peak_excursion / person.excursion``."""
    if cfg.push.pulses is not None:
        ps = cfg.push.pulses
        start = np.array([p.start for p in ps], dtype=np.float64)
        dur = np.array([p.duration for p in ps], dtype=np.float64)
        # each pulse in its model's quantity (ScenarioCfg refuses the other one): a force [N], or an
        # excursion [m] as a factor on person.excursion (so a sweep of it scales them)
        peak = np.array([(p.peak_excursion / cfg.person.excursion if unit else p.peak_force) if
                         (p.peak_excursion if unit else p.peak_force) is not None else 0.0 for p in ps], dtype=np.float64)  # fmt: skip
        direction = np.array([p.direction for p in ps], dtype=np.float64).reshape(-1, 3)
        direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    else:
        start, dur, peak, direction = _generate(cfg, cfg.push.seed if seed is None else seed)
        axis = np.argmax(np.abs(direction), axis=-1)
        peak = peak * np.asarray(cfg.push.axis_scale, dtype=np.float64)[axis]
    if unit:
        peak = peak if cfg.push.pulses is not None else np.asarray(cfg.push.axis_scale, dtype=np.float64)[axis]
    if not cfg.push.enabled:
        start, dur, peak, direction = start[:0], dur[:0], peak[:0], direction[:0]
    scale = cfg.push.amplitude_scale if amplitude_scale is None else float(amplitude_scale)
    yaw = cfg.push.yaw if yaw is None else float(yaw)
    direction = direction @ _rot_z(yaw).T
    return PushProfile(
        start=start, duration=dur, peak_force=peak * scale, direction=direction, shape=cfg.push.shape
    )


def stack_profiles(profiles: list[PushProfile]) -> PushProfile:
    """Per-world profiles (same pulse count) -> one profile with a leading world axis (W, P)."""
    counts = {p.count for p in profiles}
    if len(counts) != 1:
        raise ValueError(f"stack_profiles: expected one pulse count in every world, got {sorted(counts)}")
    return PushProfile(
        start=np.stack([p.start for p in profiles]),
        duration=np.stack([p.duration for p in profiles]),
        peak_force=np.stack([p.peak_force for p in profiles]),
        direction=np.stack([p.direction for p in profiles]),
        shape=profiles[0].shape,
    )


def bump(u, shape: str = "raised_cosine") -> np.ndarray:
    """Unit bump on u in [0, 1] (0 outside), peak 1 at u = 0.5, zero value and slope at both ends."""
    u = np.asarray(u, dtype=np.float64)
    inside = (u > 0.0) & (u < 1.0)
    uc = np.clip(u, 0.0, 1.0)
    if shape == "raised_cosine":
        b = 0.5 * (1.0 - np.cos(2.0 * np.pi * uc))
    elif shape == "min_jerk":
        b = 64.0 * uc**3 * (1.0 - uc) ** 3
    else:
        raise ValueError(f"shape: expected one of {', '.join(PUSH_SHAPES)}, got {shape!r}")
    return np.where(inside, b, 0.0)


def push_force(profile: PushProfile, t) -> np.ndarray:
    """Handle force [N], base frame, shape broadcast(t, B) + (3,): the sum of the pulses at t [s]."""
    t = np.asarray(t, dtype=np.float64)[..., None]  # (..., 1) against (B..., P)
    amp = profile.peak_force * bump((t - profile.start) / profile.duration, profile.shape)  # (..., P)
    return np.sum(amp[..., None] * profile.direction, axis=-2)


def push_wrench(cfg: ScenarioCfg, pulses: PushProfile, t, object_pose) -> np.ndarray:
    """World wrench (force, moment) [N, N m] about the object origin, shape (..., 6): the handle
    force and ``r x f`` with ``r = R(object) handle_point``. ``object_pose`` (..., 7) [p, q xyzw] or
    (..., 4, 4) broadcasts against ``t`` and the profile's world axis."""
    f = push_force(pulses, t)
    pose = _as_pose7(object_pose)
    handle = np.asarray(cfg.person.handle_point, dtype=np.float64)
    r = np.einsum("...ij,j->...i", quat_to_matrix(pose[..., 3:]), handle)
    f, r = np.broadcast_arrays(f, r)
    return np.concatenate([f, np.cross(r, f)], -1)



def bump_rate(u, shape: str = "raised_cosine") -> np.ndarray:
    """d bump / du on u in [0, 1] (0 outside)."""
    u = np.asarray(u, dtype=np.float64)
    inside = (u > 0.0) & (u < 1.0)
    uc = np.clip(u, 0.0, 1.0)
    if shape == "raised_cosine":
        d = np.pi * np.sin(2.0 * np.pi * uc)
    elif shape == "min_jerk":
        d = 192.0 * uc**2 * (1.0 - uc) ** 2 * (1.0 - 2.0 * uc)
    else:
        raise ValueError(f"shape: expected one of {', '.join(PUSH_SHAPES)}, got {shape!r}")
    return np.where(inside, d, 0.0)


# ------------------------------------------------------------------------------ the arm (impedance)


def excursion_shape(profile: PushProfile, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand target's excursion per unit of ``person.excursion`` at t [s], for a ``unit`` profile:
    offset (..., 3) [-] = sum_p peak_p bump(u_p) dir_p, its rate (..., 3) [1/s], and the engaged pulse
    (...,) int32: 1 + index of the first pulse whose window contains t (the person holds the handle),
    0 when none. Leading shape broadcast(t, B)."""
    t = np.asarray(t, dtype=np.float64)[..., None]
    u = (t - profile.start) / profile.duration
    amp = profile.peak_force * bump(u, profile.shape)
    rate = profile.peak_force * bump_rate(u, profile.shape) / profile.duration
    inside = (u > 0.0) & (u < 1.0)
    first = np.argmax(inside, axis=-1)
    engaged = np.where(inside.any(axis=-1), first + 1, 0).astype(np.int32)
    return (np.sum(amp[..., None] * profile.direction, axis=-2), np.sum(rate[..., None] * profile.direction, axis=-2),
            engaged)  # fmt: skip


def arm_wrench(shape, rate, engaged, handle_d, handle_vd, object_pose, object_twist, palm_pose, object_in_palm,
               handle_point, release_distance: float, stiffness, damping, excursion, grab, grab_id):  # fmt: skip
    """NumPy reference of one step of :func:`wamhand_warp.kernels.person.person_arm_kernel`, all worlds.

    The person holds the handle while a pulse is engaged. At the first step of a pulse the hand grabs
    the handle where it is (``grab`` = handle - planned handle, latched per world with ``grab_id``).
    The hand target is then ``x_t = handle_d + grab + excursion * shape`` with velocity
    ``v_t = handle_vd + excursion * rate``, and the hand pulls with
    ``f = K (x_t - x_h) + D (v_t - v_h)``, x_h / v_h the handle point's position / velocity from the
    engine (the person is the environment). Torque ``(R h) x f`` about the object origin. Zero force
    when no pulse is engaged, or once the object is ``release_distance`` from its place in the grasp.

    Args: shape, rate, handle_d, handle_vd (W, 3); engaged (W,) int; object_pose, palm_pose (W, 7);
    object_twist (W, 6) [v origin, omega]; object_in_palm, handle_point (3,); stiffness, damping,
    excursion (W,); grab (W, 3), grab_id (W,) (state, not modified).

    Returns: wrench (W, 6), hand target offset from the grab point ``excursion * shape`` (W, 3; zero
    when not engaged), grab (W, 3), grab_id (W,) after the step.
    """
    pose, palm = np.asarray(object_pose, np.float64), np.asarray(palm_pose, np.float64)
    tw = np.asarray(object_twist, np.float64)
    lever = np.einsum("wij,j->wi", quat_to_matrix(pose[:, 3:]), np.asarray(handle_point, np.float64))
    xh = pose[:, :3] + lever
    vh = tw[:, :3] + np.cross(tw[:, 3:], lever)
    eng = np.asarray(engaged)
    grab, grab_id = np.array(grab, np.float64), np.array(grab_id)
    new = (eng > 0) & (grab_id != eng)
    grab[new] = xh[new] - np.asarray(handle_d, np.float64)[new]
    grab_id = np.where(eng > 0, eng, grab_id)
    e = np.asarray(excursion, np.float64)[:, None]
    off = e * np.asarray(shape, np.float64)
    xt = np.asarray(handle_d, np.float64) + grab + off
    vt = np.asarray(handle_vd, np.float64) + e * np.asarray(rate, np.float64)
    f = np.asarray(stiffness, np.float64)[:, None] * (xt - xh) + np.asarray(damping, np.float64)[:, None] * (vt - vh)
    in_grasp = palm[:, :3] + np.einsum("wij,j->wi", quat_to_matrix(palm[:, 3:]), np.asarray(object_in_palm, np.float64))
    hold = (eng > 0) & (np.linalg.norm(pose[:, :3] - in_grasp, axis=1) <= release_distance)
    f = np.where(hold[:, None], f, 0.0)
    off = np.where((eng > 0)[:, None], off, 0.0)
    return np.concatenate([f, np.cross(lever, f)], 1), off, grab, grab_id
