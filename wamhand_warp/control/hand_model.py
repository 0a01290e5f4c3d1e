"""Floating-base hand model (1)-(19) and the wrist compensation h_comp (ERRATA item 6, eq. (25)).

See :class:`HandModel` for the law and the conventions; the kernels are in
:mod:`wamhand_warp.kernels.hand_model`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
import warp as wp

from wamhand_warp.model import robot

from wamhand_warp.engines import signals
from wamhand_warp._checks import check_array as _check_array
from wamhand_warp.config import Bounds, check_fields
from wamhand_warp.kernels import hand_model as k

__all__ = [
    "BODY_COUNT",
    "BODY_NAMES",
    "LAMBDA_DIM",
    "HandModel",
    "HandModelCfg",
    "compute_hand_model",
    "default_body_inertia",
]

BODY_COUNT = k.BODY_COUNT
LAMBDA_DIM = k.LAMBDA_DIM
#: Bodies of the model, in the row order of the body-inertia table, with their Barrett frames.
BODY_NAMES = (
    "palm (W)",
    "knuckle F1 (frame 1)",
    "knuckle F2 (frame 1)",
    "inner F1 (frame 2)",
    "inner F2 (frame 2)",
    "inner F3 (frame 2)",
    "outer F1 (frame 3)",
    "outer F2 (frame 3)",
    "outer F3 (frame 3)",
)


def default_body_inertia() -> np.ndarray:
    """Return the (9, 10) body table from robot.py: mass [kg], CoG (3) [m], Ixx Iyy Izz Ixy Ixz Iyz [kg m^2].

    CoG and inertia (about the CoG) are in each body's Barrett frame (W, 1, 2, 3). The thumb has no
    knuckle body: its knuckle is part of the palm's mass properties.
    """
    rows = [(robot.PALM_MASS, robot.PALM_COM, robot.PALM_INERTIA)]
    rows += [(robot.KNUCKLE_MASS, robot.KNUCKLE_COM, robot.KNUCKLE_INERTIA)] * 2
    rows += [(robot.INNER_MASS, robot.INNER_COM, robot.INNER_INERTIA)] * 3
    rows += [(robot.OUTER_MASS, robot.OUTER_COM, robot.OUTER_INERTIA)] * 3
    return np.array([[m, *com, *inertia] for m, com, inertia in rows], dtype=np.float64)


def _check_body_inertia(name: str, table: np.ndarray, leading: tuple[int, ...]) -> None:
    expected = (*leading, BODY_COUNT, k.INERTIA_PARAM_COUNT)
    if table.shape != expected:
        raise ValueError(
            f"{name}: expected shape {expected} (mass, com xyz, 6 inertia per body), got {table.shape}"
        )
    if not np.all(np.isfinite(table)):
        raise ValueError(f"{name}: expected finite values, got non-finite entries")
    if np.any(table[..., 0] <= 0.0):
        raise ValueError(f"{name}: masses must be > 0, got min {table[..., 0].min():g}")
    if np.any(table[..., 4:7] <= 0.0):
        low = table[..., 4:7].min()
        raise ValueError(f"{name}: principal moments Ixx, Iyy, Izz must be > 0, got min {low:g}")


@dataclass(kw_only=True, frozen=True)
class HandModelCfg:
    """Configuration of the floating-base hand model."""

    gravity: Annotated[float, Bounds(ge=0.0, le=100.0, unit="m/s^2")] = 9.81
    """Gravity acceleration [m/s^2], acting along -z of the world: g_a = [0, 0, gravity] in (9). >= 0."""

    compensation: Literal["full", "static"] = "full"
    """Default h_comp form of every world: "full" (ERRATA item 6) or "static" (eq. (25), Remark 1)."""

    with_matrices: bool = True
    """Default of step(with_matrices=): also build B and C (15x15 per world). False in a control loop
    that only needs h_comp and g: same h_comp, about 5x cheaper."""

    body_inertia: Annotated[tuple[tuple[float, ...], ...], Bounds(ge=-100.0, le=100.0, unit="kg, m, kg m^2")] = field(
        default_factory=lambda: tuple(tuple(float(v) for v in row) for row in default_body_inertia())
    )
    """The controller's belief of the hand's mass properties, 9 rows (see BODY_NAMES) of 10 values:
    mass [kg], CoG xyz [m], Ixx Iyy Izz Ixy Ixz Iyz [kg m^2] in the body's Barrett frame."""

    def __post_init__(self) -> None:
        check_fields(self)
        try:
            table = np.array(self.body_inertia, dtype=np.float64)
        except ValueError as exc:
            msg = f"body_inertia: expected 9 rows of 10 numbers, got ragged rows ({exc})"
            raise ValueError(msg) from None
        _check_body_inertia("body_inertia", table, ())


class HandModel:
    """Floating-base BarrettHand model and the wrist compensation term, all worlds in one launch.

    Coordinates (1): ``lambda = [p_h, Q_h = (eta, eps), q_f]`` (15): W's origin, W's orientation
    (paper quaternion order; inputs use Warp's (x, y, z, w) transforms), the 8 hand joints in
    ``robot.HAND_JOINT_NAMES`` order (the outer = inner/3 coupling is satisfied by the joint motion,
    not imposed). The wrist frame Sigma_h is the hand base frame W, which has the F/T sensing
    frame's origin and axes. Bodies: palm, knuckles F1/F2, inner and outer links of the 3 fingers,
    each with its full spatial inertia (ERRATA item 3).

    Per world it writes ``B(lambda)`` (15x15, (7)-(8)), ``C(lambda, lambda_dot)`` (15x15, Christoffel-
    consistent: ``Bdot - 2C`` skew), ``g(lambda)`` (15, gradient of (9)) and

        full:        h_comp = -( G_h(r_h) h_c + blockdiag(I3, Lbar/4) H_7 (B lambda_dd + C lambda_d + g) )
        static (25): h_comp = -( G_h(r_h) h_c + blockdiag(I3, Lbar/4) H_7 g )

    with ``Lbar(Q) = 2 [-eps, eta I3 + S(eps)]`` (ERRATA 1), ``lambda_dot``/``lambda_ddot`` built from the
    palm twist/acceleration by ``Qdot = Lbar^T omega / 4``, ``Qddot = (Lbar(Q)^T omegadot +
    Lbar(Qdot)^T omega) / 4``. Sign convention (ERRATA 7): h_comp, like the sensor's h_h, is the wrench
    of the hand ON THE ARM, [force; moment about p_h], world components; the contact forces are those
    of the fingers ON THE OBJECT, at world points r. The impedance filter gets ``h_h - h_comp``.

    Args:
        world_count: number of worlds.
        cfg: model configuration.
        max_contacts: contact slots per world of the contact inputs.
        device: Warp device.
    """

    def __init__(
        self,
        cfg: HandModelCfg | None,
        world_count: int,
        *,
        max_contacts: int = signals.MAX_CONTACTS,
        device=None,
    ) -> None:
        if not isinstance(world_count, int) or world_count < 1:
            raise ValueError(f"world_count: expected an int >= 1, got {world_count!r}")
        if not isinstance(max_contacts, int) or max_contacts < 0:
            raise ValueError(f"max_contacts: expected an int >= 0, got {max_contacts!r}")
        self.cfg = cfg if cfg is not None else HandModelCfg()
        self.world_count = world_count
        self.max_contacts = max_contacts
        self.device = wp.get_device(device)
        w, d = world_count, self.device
        table = np.broadcast_to(np.array(self.cfg.body_inertia, dtype=np.float32), (w, BODY_COUNT, 10))
        self.body_inertia = wp.array(np.ascontiguousarray(table), dtype=wp.float32, device=d)
        flag = 1 if self.cfg.compensation == "full" else 0
        self.full_compensation = wp.full(w, flag, dtype=wp.int32, device=d)
        # outputs
        self.mass_matrix = wp.zeros((w, LAMBDA_DIM, LAMBDA_DIM), dtype=wp.float32, device=d)
        self.coriolis_matrix = wp.zeros((w, LAMBDA_DIM, LAMBDA_DIM), dtype=wp.float32, device=d)
        self.gravity_vector = wp.zeros((w, LAMBDA_DIM), dtype=wp.float32, device=d)
        self.h_comp = wp.zeros((w, 6), dtype=wp.float32, device=d)
        # palm state written by palm_state_from_arm (or given to step)
        self.palm_pose = wp.zeros(w, dtype=wp.transform, device=d)
        self.palm_twist = wp.zeros((w, 6), dtype=wp.float32, device=d)
        self.palm_accel = wp.zeros((w, 6), dtype=wp.float32, device=d)
        self._identity_base = wp.array([wp.transform_identity()] * w, dtype=wp.transform, device=d)
        # "no contact" inputs
        self._no_contact_count = wp.zeros(w, dtype=wp.int32, device=d)
        self._no_contact_vec = wp.zeros((w, max(max_contacts, 1)), dtype=wp.vec3, device=d)

    # ---------------------------------------------------------------------------------------------
    def set_compensation(self, full) -> None:
        """Select per world the full (True) or static (25) (False) h_comp; a bool or (world_count,) array."""
        flags = np.full(self.world_count, bool(full)) if np.ndim(full) == 0 else np.asarray(full)
        if flags.shape != (self.world_count,):
            raise ValueError(f"full: expected a bool or shape ({self.world_count},), got shape {flags.shape}")
        self.full_compensation.assign(flags.astype(np.int32))

    def set_body_inertia(self, table) -> None:
        """Set the model's mass properties: (9, 10) for all worlds or (world_count, 9, 10) per world."""
        arr = np.asarray(table, dtype=np.float64)
        if arr.ndim == 2:
            _check_body_inertia("table", arr, ())
            arr = np.broadcast_to(arr, (self.world_count, BODY_COUNT, 10))
        else:
            _check_body_inertia("table", arr, (self.world_count,))
        self.body_inertia.assign(np.ascontiguousarray(arr, dtype=np.float32))

    # ---------------------------------------------------------------------------------------------
    def palm_state_from_arm(
        self, arm_q: wp.array, arm_qd: wp.array, arm_qdd: wp.array, base_pose: wp.array | None = None
    ) -> None:
        """Write palm_pose/twist/accel from arm joints: W by DH FK, twist J qd, accel J qdd + Jdot qd.

        Args:
            arm_q, arm_qd, arm_qdd: (world_count, 7) measured joints [rad, rad/s] and the reference
                (e.g. CLIK) joint accelerations [rad/s^2].
            base_pose: (world_count,) transform of arm frame 0 in the world; identity if None.
        """
        w = self.world_count
        for name, arr in (("arm_q", arm_q), ("arm_qd", arm_qd), ("arm_qdd", arm_qdd)):
            _check_array(name, arr, (w, robot.ARM_DOF_COUNT), wp.float32)
        base = self._identity_base if base_pose is None else base_pose
        _check_array("base_pose", base, (w,), wp.transform)
        wp.launch(
            k.compute_palm_state_kernel,
            dim=w,
            inputs=[base, arm_q, arm_qd, arm_qdd],
            outputs=[self.palm_pose, self.palm_twist, self.palm_accel],
            device=self.device,
        )

    def step(
        self,
        *,
        hand_q: wp.array,
        hand_qd: wp.array,
        hand_qdd: wp.array,
        palm_pose: wp.array | None = None,
        palm_twist: wp.array | None = None,
        palm_accel: wp.array | None = None,
        contact_count: wp.array | None = None,
        contact_point: wp.array | None = None,
        contact_force: wp.array | None = None,
        with_matrices: bool | None = None,
    ) -> wp.array:
        """Compute B, C, g and h_comp for all worlds; return ``self.h_comp`` (world_count, 6).

        Args:
            hand_q, hand_qd, hand_qdd: (world_count, 8) hand joints [rad, rad/s, rad/s^2].
            palm_pose: (world_count,) transform of W in the world; default ``self.palm_pose``.
            palm_twist, palm_accel: (world_count, 6) [linear; angular], world; default the own arrays.
            contact_count: (world_count,) int32 valid slots; None: no contacts.
            contact_point: (world_count, max_contacts) vec3 [m], world.
            contact_force: (world_count, max_contacts) vec3 [N], force of the finger ON the object, world.
            with_matrices: also write mass_matrix and coriolis_matrix (15x15 per world, ~5x the cost);
                default cfg.with_matrices. h_comp and gravity_vector do not depend on it.
        """
        w = self.world_count
        palm_pose = self.palm_pose if palm_pose is None else palm_pose
        palm_twist = self.palm_twist if palm_twist is None else palm_twist
        palm_accel = self.palm_accel if palm_accel is None else palm_accel
        for name, arr in (("hand_q", hand_q), ("hand_qd", hand_qd), ("hand_qdd", hand_qdd)):
            _check_array(name, arr, (w, robot.HAND_DOF_COUNT), wp.float32)
        _check_array("palm_pose", palm_pose, (w,), wp.transform)
        _check_array("palm_twist", palm_twist, (w, 6), wp.float32)
        _check_array("palm_accel", palm_accel, (w, 6), wp.float32)
        if contact_count is None:
            if contact_point is not None or contact_force is not None:
                raise ValueError("contact_count: required with contact_point/contact_force, got None")
            contact_count = self._no_contact_count
            contact_point = contact_force = self._no_contact_vec
        else:
            _check_array("contact_count", contact_count, (w,), wp.int32)
            if contact_point is None or contact_force is None:
                raise ValueError("contact_point/contact_force: required with contact_count, got None")
            n = contact_point.shape[1] if contact_point.ndim == 2 else -1
            _check_array("contact_point", contact_point, (w, n), wp.vec3)
            _check_array("contact_force", contact_force, (w, n), wp.vec3)
        wp.launch(
            k.compute_hand_dynamics_kernel,
            dim=w,
            inputs=[
                contact_count,
                palm_pose,
                palm_twist,
                palm_accel,
                hand_q,
                hand_qd,
                hand_qdd,
                contact_point,
                contact_force,
                self.body_inertia,
                self.full_compensation,
                float(self.cfg.gravity),
                int(self.cfg.with_matrices if with_matrices is None else bool(with_matrices)),
            ],
            outputs=[self.mass_matrix, self.coriolis_matrix, self.gravity_vector, self.h_comp],
            device=self.device,
        )
        return self.h_comp


def compute_hand_model(
    palm_pos,
    palm_quat_xyzw,
    palm_twist,
    palm_accel,
    hand_q,
    hand_qd,
    hand_qdd,
    contact_point=None,
    contact_force=None,
    *,
    full: bool = True,
    cfg: HandModelCfg | None = None,
    device="cpu",
) -> dict[str, np.ndarray]:
    """Evaluate the hand model on NumPy inputs (one world, or a batch on the leading axis).

    For cross-checks (e.g. against the simulator's wrist joint wrench). Inputs: palm_pos (3,) [m];
    palm_quat_xyzw (4,) Warp order; palm_twist/palm_accel (6,) [linear; angular] world; hand_q/qd/qdd
    (8,); contact_point/contact_force (n, 3) world, force of the finger on the object (None: none).
    Returns float64 arrays "h_comp" (6,) [hand on arm, about p_h, world], "mass_matrix" (15, 15),
    "coriolis_matrix" (15, 15), "gravity_vector" (15,), with the batch axis if one was given.
    """
    pos = np.atleast_2d(np.asarray(palm_pos, dtype=np.float32))
    single = np.ndim(palm_pos) == 1
    w = pos.shape[0]

    def batch(x, n):
        a = np.asarray(x, dtype=np.float32)
        a = a.reshape(1, n) if a.ndim == 1 else a
        if a.shape != (w, n):
            raise ValueError(f"expected shape ({n},) or ({w}, {n}), got {np.shape(x)}")
        return a

    quat = batch(palm_quat_xyzw, 4)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    n_contacts = 0 if contact_point is None else np.asarray(contact_point).shape[-2]
    model = HandModel(cfg, w, max_contacts=n_contacts, device=device)
    model.set_compensation(bool(full))
    pose = wp.array(np.concatenate([batch(pos, 3), quat], axis=1), dtype=wp.transform, device=device)
    arrays = {
        name: wp.array(batch(x, n), dtype=wp.float32, device=device)
        for name, x, n in (
            ("palm_twist", palm_twist, 6),
            ("palm_accel", palm_accel, 6),
            ("hand_q", hand_q, 8),
            ("hand_qd", hand_qd, 8),
            ("hand_qdd", hand_qdd, 8),
        )
    }
    kwargs = {}
    if contact_point is not None:
        cp = np.asarray(contact_point, dtype=np.float32)
        cf = np.asarray(contact_force, dtype=np.float32)
        cp = cp.reshape(1, *cp.shape) if cp.ndim == 2 else cp
        cf = cf.reshape(1, *cf.shape) if cf.ndim == 2 else cf
        kwargs = dict(
            contact_count=wp.full(w, cp.shape[1], dtype=wp.int32, device=device),
            contact_point=wp.array(cp, dtype=wp.vec3, device=device),
            contact_force=wp.array(cf, dtype=wp.vec3, device=device),
        )
    model.step(palm_pose=pose, **arrays, **kwargs, with_matrices=True)
    out = {
        "h_comp": model.h_comp.numpy().astype(np.float64),
        "mass_matrix": model.mass_matrix.numpy().astype(np.float64),
        "coriolis_matrix": model.coriolis_matrix.numpy().astype(np.float64),
        "gravity_vector": model.gravity_vector.numpy().astype(np.float64),
    }
    return {key: v[0] for key, v in out.items()} if single else out
