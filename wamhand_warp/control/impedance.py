"""Wrist impedance filter, paper eqs. (23)-(24), batched over worlds.

Conventions: twists ``[pdot; omega]`` and wrenches ``[force; moment about the wrist origin]`` in world
(base) components; quaternions Warp ``(x, y, z, w)`` (the paper's ``{eta, eps}``); ``h_h`` is the
wrench of the hand on the arm measured by the F/T sensor (``paper/ERRATA.md`` item 7, like
:attr:`EngineSignals.wrist_wrench`) and ``h_comp`` its predicted part (25), so ``h_h - h_comp`` is the
interaction wrench (a push on the object along +x gives a +x force).

Law (per world), with the error of the reference with respect to the desired trajectory:

    M_d dv_dot + K_d dv + [K_p dp; 2 (eta I + S(eps)) K_o eps] = s o (h_h - h_comp),
    dp = p_r - p_d,  {eta, eps} = Q_r * Q_d^-1,  dv = [pdot_r - pdot_d; omega_r - R(Q_rd) omega_d].

The paper writes the error as desired minus reference; with ``h_h`` the hand-on-arm wrench that sign
makes the wrist move against the push (negative compliance), so this module uses reference minus
desired: a steady force ``h`` on a compliant axis moves the reference by ``K_p^-1 h`` in the
direction of ``h``. The rotational stiffness ``K'_o = 2 E^T K_o``, ``E = eta I - S(eps)``, is the
energy-consistent quaternion form of Siciliano et al., *Robotics* (2009), ch. 9 (Caccavale et al.
1999): a moment ``mu`` about a compliant axis with stiffness ``k`` settles at ``sin(theta) = mu/k``,
``theta ~ K_o^-1 mu`` for small angles. ``s`` (0/1 per axis, base frame) removes the measured wrench
on unselected axes: the case study's ``s = (1, 0, 1, 1, 0, 1)`` is stiff along and about base y.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from wamhand_warp._checks import check_array
from wamhand_warp.config import Bounds, check_fields

__all__ = ["CASE_STUDY_SELECTION", "WristImpedance", "WristImpedanceCfg"]

#: Compliant along/about base x and z, not along/about base y (paper section IV).
CASE_STUDY_SELECTION = (1.0, 0.0, 1.0, 1.0, 0.0, 1.0)


def _matrix(name: str, value, n: int) -> np.ndarray:
    """Return an (n, n) matrix from ``n`` diagonal entries or an (n, n) nested sequence."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        msg = f"{name}: expected {n} diagonal entries or an {n}x{n} matrix, got {value!r}"
        raise ValueError(msg) from exc
    if arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(f"{name}: expected {n} diagonal entries or an {n}x{n} matrix, got shape {arr.shape}")
    _check_spd(name, arr)
    return arr


def _check_spd(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite values")
    scale = max(float(np.abs(arr).max()), 1e-300)
    if np.abs(arr - np.swapaxes(arr, -1, -2)).max() > 1e-9 * scale:
        raise ValueError(f"{name}: expected a symmetric positive definite matrix, got a non-symmetric one")
    eig = np.linalg.eigvalsh(arr)
    if np.any(eig <= 0):
        raise ValueError(
            f"{name}: expected a symmetric positive definite matrix, got eigenvalues down to {eig.min():.6g}"
        )


def _selection(name: str, value, lead: tuple[int, ...] = ()) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected 6 entries of 0 or 1, got {value!r}") from exc
    if arr.shape != (*lead, 6):
        raise ValueError(
            f"{name}: expected {(*lead, 6)} entries of 0 or 1 (x, y, z, rx, ry, rz), got shape {arr.shape}"
        )
    if not np.all((arr == 0.0) | (arr == 1.0)):
        raise ValueError(f"{name}: expected only 0 (ignore the wrench) or 1 (compliant), got {arr.tolist()}")
    return arr


@dataclass(kw_only=True, frozen=True)
class WristImpedanceCfg:
    """Gains of the wrist impedance filter; the same values start in every world.

    Matrices may be given as their diagonal. Axes are base-frame ``(x, y, z, rx, ry, rz)``.
    """

    dt: Annotated[float, Bounds(gt=0.0, le=0.1, unit="s")] = 0.002
    """Filter period [s] (the arm loop runs at 500 Hz), > 0."""
    mass: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1e4)] = (4.0, 4.0, 4.0, 0.2, 0.2, 0.2)
    """Diagonal of ``M_d`` [kg, kg, kg, kg m^2, kg m^2, kg m^2], length 6, > 0."""
    damping: Annotated[tuple, Bounds(ge=-1e6, le=1e6)] = (72.0, 72.0, 72.0, 3.6, 3.6, 3.6)
    """``K_d`` [N s/m | N m s/rad], 6 diagonal entries or 6x6, symmetric positive definite."""
    stiffness_p: Annotated[tuple, Bounds(ge=-1e6, le=1e6, unit="N/m")] = (400.0, 400.0, 400.0)
    """``K_p`` [N/m], 3 diagonal entries or 3x3, symmetric positive definite."""
    stiffness_o: Annotated[tuple, Bounds(ge=-1e6, le=1e6, unit="N m/rad")] = (20.0, 20.0, 20.0)
    """``K_o`` [N m/rad], 3 diagonal entries or 3x3, symmetric positive definite."""
    selection: Annotated[tuple[float, ...], Bounds(ge=0.0, le=1.0, unit="-")] = CASE_STUDY_SELECTION
    """Per axis 1 (compliant: the measured wrench drives the filter) or 0 (ignored), length 6."""

    def __post_init__(self) -> None:
        check_fields(self)
        if len(self.mass) != 6:
            raise ValueError(f"mass: expected 6 diagonal entries of M_d, got {len(self.mass)}")
        _matrix("damping", self.damping, 6)
        _matrix("stiffness_p", self.stiffness_p, 3)
        _matrix("stiffness_o", self.stiffness_o, 3)
        _selection("selection", self.selection)

    def matrices(self) -> dict[str, np.ndarray]:
        """Return the resolved parameters: mass (6,), damping (6, 6), stiffness_p/o (3, 3), selection (6,)."""
        return {
            "mass": np.asarray(self.mass, dtype=np.float64),
            "damping": _matrix("damping", self.damping, 6),
            "stiffness_p": _matrix("stiffness_p", self.stiffness_p, 3),
            "stiffness_o": _matrix("stiffness_o", self.stiffness_o, 3),
            "selection": np.asarray(self.selection, dtype=np.float64),
        }


_check_input = check_array


class WristImpedance:
    """Batched wrist impedance filter (23)-(24): desired wrist trajectory in, reference trajectory out.

    Per world, one semi-implicit Euler step of the error dynamics (see the module docstring):
    ``dv_dot = M_d^-1 (s o (h_h - h_comp) - K_d dv - [K_p dp; K'_o eps])``, ``dv += dt dv_dot``,
    ``dp += dt dv_lin``, ``Q_rd = exp(dt w_rd) * Q_rd`` (keeps ``|Q| = 1``); then ``p_r = p_d + dp``,
    ``Q_r = Q_rd * Q_d``, ``v_r = [pdot_d + dv_lin; w_rd + R omega_d]``,
    ``a_r = [pddot_d + dv_dot_lin; w_rd_dot + R omegadot_d + w_rd x R omega_d]``. Integrating the error
    rather than the reference makes the reference equal the desired trajectory exactly while no wrench
    acts.

    Attributes (``wp.array``; bind once):
        dp (world_count,) vec3 [m], dq (world_count,) quat, dv (world_count, 6): the error state.
        p_r (world_count,) vec3 [m], q_r (world_count,) quat, v_r (world_count, 6) [m/s; rad/s],
        a_r (world_count, 6) [m/s^2; rad/s^2]: the reference at the end of the last step.
        mass (world_count, 6), damping (world_count,) spatial_matrix, stiffness_p / stiffness_o
        (world_count,) mat33, selection (world_count, 6): per-world parameters.
    """

    PARAMS = ("mass", "damping", "stiffness_p", "stiffness_o", "selection")

    def __init__(self, cfg: WristImpedanceCfg, world_count: int, *, device=None) -> None:
        import warp as wp

        if isinstance(world_count, bool) or not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        self.cfg = cfg
        self.world_count = world_count
        self.device = wp.get_device(device)
        w, dev = world_count, self.device
        mats = cfg.matrices()
        tile = lambda a: np.tile(a.astype(np.float32), (w,) + (1,) * a.ndim)  # noqa: E731
        self.mass = wp.array(tile(mats["mass"]), dtype=wp.float32, device=dev)
        self.damping = wp.array(tile(mats["damping"]), dtype=wp.spatial_matrix, device=dev)
        self.stiffness_p = wp.array(tile(mats["stiffness_p"]), dtype=wp.mat33, device=dev)
        self.stiffness_o = wp.array(tile(mats["stiffness_o"]), dtype=wp.mat33, device=dev)
        self.selection = wp.array(tile(mats["selection"]), dtype=wp.float32, device=dev)
        self.dp = wp.zeros(w, dtype=wp.vec3, device=dev)
        self.dq = wp.zeros(w, dtype=wp.quat, device=dev)
        self.dv = wp.zeros((w, 6), dtype=wp.float32, device=dev)
        self.p_r = wp.zeros(w, dtype=wp.vec3, device=dev)
        self.q_r = wp.zeros(w, dtype=wp.quat, device=dev)
        self.v_r = wp.zeros((w, 6), dtype=wp.float32, device=dev)
        self.a_r = wp.zeros((w, 6), dtype=wp.float32, device=dev)
        self.reset()

    def step(self, p_d, q_d, v_d, a_d, h_h, h_comp, dt: float | None = None) -> None:
        """Advance all worlds by ``dt`` (default ``cfg.dt``) and write the reference; one launch.

        Args:
            p_d: (world_count,) vec3 [m], desired wrist position at the end of the step, world.
            q_d: (world_count,) quat, desired orientation, Warp (x, y, z, w), unit.
            v_d: (world_count, 6) float32, desired twist [m/s; rad/s], world components.
            a_d: (world_count, 6) float32, desired acceleration [m/s^2; rad/s^2].
            h_h: (world_count, 6) float32, measured wrench of the hand on the arm [N; N m], world,
                moment about the wrist origin.
            h_comp: (world_count, 6) float32, its compensation (25), same convention.
            dt: step [s], > 0.
        """
        import warp as wp

        from wamhand_warp.kernels import impedance as k

        w, dev = self.world_count, self.device
        step_dt = self.cfg.dt if dt is None else dt
        if not (step_dt > 0):
            raise ValueError(f"dt: expected > 0 [s], got {step_dt!r}")
        _check_input("p_d", p_d, (w,), wp.vec3, dev)
        _check_input("q_d", q_d, (w,), wp.quat, dev)
        for name, arr in (("v_d", v_d), ("a_d", a_d), ("h_h", h_h), ("h_comp", h_comp)):
            _check_input(name, arr, (w, 6), wp.float32, dev)
        wp.launch(
            k.integrate_wrist_impedance_kernel,
            dim=w,
            inputs=[p_d, q_d, v_d, a_d, h_h, h_comp, self.mass, self.damping, self.stiffness_p,
                    self.stiffness_o, self.selection, float(step_dt)],  # fmt: skip
            outputs=[self.dp, self.dq, self.dv, self.p_r, self.q_r, self.v_r, self.a_r],
            device=dev,
        )

    def set_world_param(self, name: str, values) -> None:
        """Set a per-world parameter.

        Args:
            name: ``"mass"`` (world_count, 6) > 0; ``"damping"`` (world_count, 6, 6) or (world_count, 6)
                diagonal, SPD; ``"stiffness_p"`` / ``"stiffness_o"`` (world_count, 3, 3) or
                (world_count, 3), SPD; ``"selection"`` (world_count, 6) of 0/1.
            values: array-like of that shape.
        """
        if name not in self.PARAMS:
            raise ValueError(f"name: expected one of {self.PARAMS}, got {name!r}")
        w = self.world_count
        try:
            arr = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected numbers, got {values!r}") from exc
        if name == "mass":
            if arr.shape != (w, 6):
                raise ValueError(f"mass: expected shape ({w}, 6), got {arr.shape}")
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ValueError("mass: expected entries > 0 (positive definite diagonal M_d)")
        elif name == "selection":
            arr = _selection("selection", arr, (w,))
        else:
            n = 6 if name == "damping" else 3
            if arr.shape == (w, n):
                arr = np.einsum("wi,ij->wij", arr, np.eye(n))
            if arr.shape != (w, n, n):
                raise ValueError(f"{name}: expected shape ({w}, {n}, {n}) or ({w}, {n}), got {arr.shape}")
            for i in range(w):
                _check_spd(f"{name}[{i}]", arr[i])
        getattr(self, name).assign(arr.astype(np.float32))

    def reset(self) -> None:
        """Zero the error state (reference = desired) and the outputs; parameters are kept."""
        import warp as wp

        for a in (self.dp, self.dv, self.p_r, self.v_r, self.a_r):
            a.zero_()
        self.dq.fill_(wp.quat_identity())
        self.q_r.fill_(wp.quat_identity())
