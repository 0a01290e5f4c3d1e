"""Finger dynamic planner, paper eq. (22) projected along each contact normal (section IV).

Per world ``w`` and finger ``j`` (finger 1, finger 2, thumb), a scalar mass-damper-spring

    M_df nu_dot + K_df nu + K_pf (x_d - x_s) = K_pf x_f,
    x_f = C_f (f_Id - f_I) + C_I int_0^t (f_Id - f_I) dsigma,

with rest ``x_s = 0``, gives the fingertip reference displacement ``x_d`` along the contact normal
(from the finger into the object, relative to the palm; positive squeezes), its velocity ``nu`` and
acceleration ``nu_dot``, for the IK of eq. (26). ``f_Id`` is the desired and ``f_I`` the measured
internal normal force of the finger on the object [N]. Integrated by semi-implicit Euler at the hand
rate (100 Hz) with the latest held tactile sample (40 Hz).

On a contact of stiffness ``k_e`` (``f = k_e (x_d - x_c)``, the finger tracking ``x_d``), the closed
loop is ``M s^3 + K_d s^2 + K_p (1 + C_f k_e) s + K_p C_I k_e = 0`` and ``f -> f_Id`` with no steady-
state error (integral action). Anti-windup and the contact-lost re-approach are described in
:class:`FingerPlanner`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from wamhand_warp._checks import check_array
from wamhand_warp.config import Bounds, check_fields

__all__ = ["FingerPlanner", "FingerPlannerCfg"]

FINGER_COUNT = 3
_Triple = tuple[float, float, float]


def _triple(name: str, value, *, positive: bool = False, nonneg: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected 3 numbers (finger 1, finger 2, thumb), got {value!r}") from exc
    if arr.shape != (FINGER_COUNT,):
        raise ValueError(f"{name}: expected length 3 (finger 1, finger 2, thumb), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values, got {value!r}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name}: expected values > 0 (positive definite gain), got {arr.tolist()}")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"{name}: expected values >= 0, got {arr.tolist()}")
    return arr


def _filter_spectral_radius(m, kd, kp, dt) -> np.ndarray:
    """Spectral radius of the semi-implicit Euler update of ``m x'' + kd x' + kp x = 0``, per entry."""
    m, kd, kp = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (m, kd, kp))
    out = np.empty_like(m)
    for i in range(len(m)):
        a, b = kd[i] * dt / m[i], kp[i] * dt / m[i]
        # [nu; x]_{k+1} = [[1 - a, -b], [dt (1 - a), 1 - b dt]] [nu; x]_k
        mat = np.array([[1.0 - a, -b], [dt * (1.0 - a), 1.0 - b * dt]])
        out[i] = np.max(np.abs(np.linalg.eigvals(mat)))
    return out


@dataclass(kw_only=True, frozen=True)
class FingerPlannerCfg:
    """Gains and limits of the finger planner; every entry is per finger (finger 1, finger 2, thumb).

    The same values start in every world; :meth:`FingerPlanner.set_world_param` changes them per world.
    """

    dt: Annotated[float, Bounds(gt=0.0, le=0.1, unit="s")] = 0.01
    """Planner period [s] (the hand loop runs at 100 Hz), > 0."""
    mass: Annotated[_Triple, Bounds(gt=0.0, le=1e4, unit="N s^2/m")] = (1.0, 1.0, 1.0)
    """``M_df`` [N s^2/m] (virtual: only ``M/K_p`` and ``K_d/K_p`` matter), > 0, length 3."""
    damping: Annotated[_Triple, Bounds(gt=0.0, le=1e6, unit="N s/m")] = (40.0, 40.0, 40.0)
    """``K_df`` [N s/m], > 0, length 3."""
    stiffness: Annotated[_Triple, Bounds(gt=0.0, le=1e7, unit="N/m")] = (400.0, 400.0, 400.0)
    """``K_pf`` [N/m], > 0, length 3."""
    force_gain: Annotated[_Triple, Bounds(ge=0.0, le=1.0, unit="m/N")] = (1e-4, 1e-4, 1e-4)
    """``C_f``, proportional force-to-displacement gain [m/N], >= 0, length 3; 0: the proportional term
    off (integral action alone)."""
    integral_gain: Annotated[_Triple, Bounds(ge=0.0, le=1.0, unit="m/(N s)")] = (5e-4, 5e-4, 5e-4)
    """``C_I``, integral gain [m/(N s)], >= 0, length 3; 0: the integral term off (proportional alone,
    which leaves a steady force error). Both 0: no force feedback in the planner."""
    integral_limit: Annotated[_Triple, Bounds(gt=0.0, le=1e6, unit="N s")] = (100.0, 100.0, 100.0)
    """Clamp of the force-error integral [N s], > 0; ``C_I * limit`` is the largest steady offset of
    ``x_d`` (default 0.05 m = reference_max)."""
    reference_min: Annotated[_Triple, Bounds(ge=-0.2, le=0.0, unit="m")] = (-0.02, -0.02, -0.02)
    """Lower bound of ``x_d`` [m] (opening), <= 0, length 3."""
    reference_max: Annotated[_Triple, Bounds(gt=0.0, le=0.2, unit="m")] = (0.05, 0.05, 0.05)
    """Upper bound of ``x_d`` [m] (closing), > 0 and > reference_min, length 3."""
    contact_threshold: Annotated[_Triple, Bounds(ge=0.0, le=100.0, unit="N")] = (0.2, 0.2, 0.2)
    """Contact when the measured normal force is >= this [N], >= 0, length 3."""
    contact_timeout: Annotated[_Triple, Bounds(ge=0.0, le=3600.0, unit="s")] = (0.25, 0.25, 0.25)
    """Contact is lost after this long without a sample in contact [s], >= 0, length 3."""
    approach_speed: Annotated[_Triple, Bounds(gt=0.0, le=1.0, unit="m/s")] = (0.01, 0.01, 0.01)
    """Speed of the re-approach toward the object while contact is lost [m/s], > 0, length 3."""

    def __post_init__(self) -> None:
        check_fields(self)
        rho = _filter_spectral_radius(self.mass, self.damping, self.stiffness, self.dt)
        if np.any(rho >= 1.0):
            raise ValueError(
                f"stiffness: semi-implicit Euler at dt={self.dt} is unstable for mass/damping/stiffness "
                f"(spectral radius {rho.tolist()}, expected < 1): lower K_pf/M_df or dt"
            )


_check_input = check_array


class FingerPlanner:
    """Batched finger dynamic planner (22), projected on the contact normals; one launch per step.

    Per world and finger: ``nu_dot = (K_p (x_f - x_d) - K_d nu)/M``, ``nu += dt nu_dot``,
    ``x_d += dt nu``, ``x_f = C_f e + C_I z``, ``z += dt e``, ``e = f_Id - f_I``.

    Anti-windup: ``|z| <= integral_limit``; ``x_d`` is clamped to ``[reference_min, reference_max]``
    with its outward velocity zeroed, and ``z`` is held while saturated and the error pushes further
    out (conditional integration).

    Contact lost: when no tactile sample with ``f_measured >= contact_threshold`` arrived for longer
    than ``contact_timeout`` (this includes a tactile sensor that stops sending), ``z`` is frozen (no
    run-away) and ``nu`` relaxes to ``+approach_speed`` with the time constant ``M/K_d``, so the finger
    closes toward the object at a bounded speed (``x_d`` still stops at ``reference_max``). The first
    sample in contact resumes (22) from the current ``x_d`` and ``nu``, with ``z`` re-initialized so
    that ``x_f = x_d`` (bumpless transfer, clamped to ``integral_limit``). ``C_I * integral_limit``
    is the largest steady reference offset, so keep it >= ``reference_max``. After
    :meth:`reset` the last contact time is ``t0``: a finger not touching starts approaching after
    ``contact_timeout``.

    Attributes (``wp.array`` float32 (world_count, 3) unless said; bind once):
        x_d [m], nu [m/s], integral [N s], contact_time [s], contact_lost (int32, 1 in the
        re-approach mode): the state (updated in place). nu_dot [m/s^2]: acceleration of the last step.
        mass, damping, stiffness, force_gain, integral_gain, integral_limit, reference_min,
        reference_max, contact_threshold, contact_timeout, approach_speed: per-world parameters.
    """

    PARAMS = (
        "mass", "damping", "stiffness", "force_gain", "integral_gain", "integral_limit",
        "reference_min", "reference_max", "contact_threshold", "contact_timeout", "approach_speed",
    )  # fmt: skip

    def __init__(self, cfg: FingerPlannerCfg, world_count: int, *, device=None) -> None:
        import warp as wp

        if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        self.cfg = cfg
        self.world_count = world_count
        self.device = wp.get_device(device)
        shape = (world_count, FINGER_COUNT)
        for name in self.PARAMS:
            row = np.asarray(getattr(cfg, name), dtype=np.float32)
            arr = wp.array(np.tile(row, (world_count, 1)), dtype=wp.float32, device=self.device)
            setattr(self, name, arr)
        z = lambda dtype=wp.float32: wp.zeros(shape, dtype=dtype, device=self.device)  # noqa: E731
        self.x_d, self.nu, self.integral, self.contact_time, self.nu_dot = z(), z(), z(), z(), z()
        self.contact_lost = z(wp.int32)

    def step(self, f_desired, f_internal, f_measured, sample_time, time, dt: float | None = None) -> None:
        """Advance every world's planner by ``dt`` (default ``cfg.dt``); one launch, no host sync.

        Args:
            f_desired: (world_count, 3) float32 [N], desired internal normal forces ``f_Id``
                (e.g. :attr:`GraspModel.desired_internal_normal`).
            f_internal: (world_count, 3) float32 [N], internal normal forces ``f_I`` of the held
                tactile sample (e.g. :attr:`GraspModel.f_internal_n`).
            f_measured: (world_count, 3) float32 [N], held measured normal forces (contact detection).
            sample_time: (world_count,) float32 [s], time of the held tactile sample.
            time: (world_count,) float32 [s], current time of each world.
            dt: step [s], > 0.
        """
        import warp as wp

        from wamhand_warp.kernels import planner as k

        w, dev = self.world_count, self.device
        shape = (w, FINGER_COUNT)
        step_dt = self.cfg.dt if dt is None else dt
        if not (step_dt > 0):
            raise ValueError(f"dt: expected > 0 [s], got {step_dt!r}")
        _check_input("f_desired", f_desired, shape, wp.float32, dev)
        _check_input("f_internal", f_internal, shape, wp.float32, dev)
        _check_input("f_measured", f_measured, shape, wp.float32, dev)
        _check_input("sample_time", sample_time, (w,), wp.float32, dev)
        _check_input("time", time, (w,), wp.float32, dev)
        wp.launch(
            k.integrate_finger_reference_kernel,
            dim=shape,
            inputs=[f_desired, f_internal, f_measured, sample_time, time]
            + [getattr(self, name) for name in self.PARAMS]
            + [float(step_dt)],
            outputs=[self.x_d, self.nu, self.integral, self.contact_time, self.nu_dot, self.contact_lost],
            device=dev,
        )

    def set_world_param(self, name: str, values) -> None:
        """Set a per-world parameter from values of shape (world_count, 3) or (world_count,) (all fingers).

        The rules of :class:`FingerPlannerCfg` apply to every world (positive gains, ordered limits, a
        stable discretization at ``cfg.dt``), checked against the other current parameters.
        """
        if name not in self.PARAMS:
            raise ValueError(f"name: expected one of {self.PARAMS}, got {name!r}")
        try:
            arr = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected numbers, got {values!r}") from exc
        w = self.world_count
        if arr.shape == (w,):
            arr = np.repeat(arr[:, None], FINGER_COUNT, axis=1)
        if arr.shape != (w, FINGER_COUNT):
            raise ValueError(f"{name}: expected shape ({w}, 3) or ({w},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: expected finite values")
        cur = {n: getattr(self, n).numpy().astype(np.float64) for n in self.PARAMS}
        cur[name] = arr
        if name in ("contact_threshold", "contact_timeout"):
            if np.any(arr < 0):
                raise ValueError(f"{name}: expected values >= 0, got min {arr.min()}")
        elif name in ("force_gain", "integral_gain"):
            if np.any(arr < 0):
                raise ValueError(f"{name}: expected values >= 0 (0: that term off), got min {arr.min()}")
        elif name not in ("reference_min", "reference_max") and np.any(arr <= 0):
            raise ValueError(f"{name}: expected values > 0 (positive definite gain), got min {arr.min()}")
        if np.any(cur["reference_min"] > 0):
            top = cur["reference_min"].max()
            raise ValueError(f"reference_min: expected <= 0 (the rest x_s = 0 inside), got max {top}")
        if np.any(cur["reference_max"] <= np.maximum(cur["reference_min"], 0.0)):
            raise ValueError("reference_max: expected > 0 and > reference_min in every world")
        if name in ("mass", "damping", "stiffness"):
            rho = _filter_spectral_radius(cur["mass"], cur["damping"], cur["stiffness"], self.cfg.dt)
            if np.any(rho >= 1.0):
                raise ValueError(
                    f"{name}: semi-implicit Euler at dt={self.cfg.dt} is unstable in some world "
                    f"(spectral radius up to {rho.max():.4f}, expected < 1)"
                )
        getattr(self, name).assign(arr.astype(np.float32))

    def reset(self, t0: float = 0.0) -> None:
        """Zero the state (``x_d = x_s = 0``, ``nu = 0``, integral 0); last contact time := ``t0``."""
        for a in (self.x_d, self.nu, self.integral, self.nu_dot, self.contact_lost):
            a.zero_()
        self.contact_time.fill_(float(t0))
