"""The robot's low-level joint servos as a stage of the loop (the same for every engine).

Arm: libbarrett's joint PD on the references plus model gravity compensation (DH model, link
inertials of :mod:`wamhand_warp.model.robot`, F/T sensor and hand lumped into link 7 at the nominal finger
pose), PD part saturated to libbarrett's control-signal limit, the sum to the joints' ceiling.
Hand: each finger puck is a position servo; with ``torqueswitch="servo"`` (the scene's default) its
motor position drives the inner joint and, through the TorqueSwitch law of
:mod:`wamhand_warp.kernels.torqueswitch`, the outer joint (outer = inner/3 until the inner joint's
torque reaches the breakaway torque, then the outer link closes alone); with ``"equality"`` the model
couples the outer joint rigidly and only the inner joint is driven. The spread puck servos both
spread joints.

Ports (bound once, :meth:`JointServos.bind`): the engine's measured joint state (``EngineSignals``
``arm_q/arm_qd/hand_q/hand_qd``) and the joint references (the controller's ``arm_q_ref``,
``arm_qd_ref``, ``hand_q_ref``, or the servos' own hold references); output ``tau``
``(world_count, 15)`` [arm 7, hand 8 in ``robot.HAND_JOINT_NAMES`` order], which the engine reads.
One recorded launch per physics step covers all worlds.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.runtime.capture import Recorded

GRAVITY = 9.81


def lumped_link7(hand_q: np.ndarray) -> tuple[float, np.ndarray]:
    """Mass and COM (DH frame 7) of link 7 + F/T sensor + hand with the fingers at ``hand_q``."""
    t_w = robot.hand_base_in_tool_plate()
    m_hand, c_hand = robot.hand_mass_properties(hand_q)
    parts = [
        (robot.WAM_LINK_MASS[6], robot.WAM_LINK_COM[6]),
        (robot.FT_MASS, robot.FT_COM),
        (m_hand, t_w[:3, :3] @ c_hand + t_w[:3, 3]),
    ]
    mass = sum(m for m, _ in parts)
    com = sum(m * np.asarray(c) for m, c in parts) / mass
    return mass, com


class JointServos:
    """Per-world joint servos; gains are per-world arrays (``arm_kp``, ``arm_kd``, ``hand_kp`` ...).

    Args:
        world_count: number of worlds.
        nominal_hand_q: (8,) finger joints at which the hand's mass is lumped into link 7.
        arm_q_hold: (world_count, 7) or (7,) hold reference until :meth:`bind` names other references.
        hand_q_hold: (8,) or (world_count, 8) hold reference of the hand.
        device: Warp device.
    """

    def __init__(self, world_count: int, nominal_hand_q, arm_q_hold, hand_q_hold, *, torqueswitch: str = "equality",
                 device=None):  # fmt: skip
        if torqueswitch not in ("servo", "equality"):
            raise ValueError(f"torqueswitch: expected 'servo' or 'equality', got {torqueswitch!r}")
        self.torqueswitch = torqueswitch
        d = self.device = wp.get_device(device)
        wc = self.world_count = int(world_count)
        z = lambda shape: wp.zeros(shape, dtype=wp.float32, device=d)  # noqa: E731
        tile = lambda v, n: wp.array(np.broadcast_to(np.asarray(v, dtype=np.float32), (wc, n)).copy(), dtype=wp.float32, device=d)  # noqa: E731
        self.arm_q_hold = tile(arm_q_hold, 7)
        self.arm_qd_hold = z((wc, 7))
        self.hand_q_hold = tile(hand_q_hold, 8)
        self.arm_kp = tile(robot.WAM_SERVO_KP, 7)
        self.arm_kd = tile(robot.WAM_SERVO_KD, 7)
        self.arm_limit = tile(robot.WAM_TORQUE_LIMIT, 7)
        self.arm_ceiling = tile(robot.WAM_TORQUE_CEILING, 7)
        self.hand_kp = tile([robot.HAND_SERVO_KP] * 3 + [robot.SPREAD_SERVO_KP], 4)
        self.hand_kd = tile([robot.HAND_SERVO_KD] * 3 + [robot.SPREAD_SERVO_KD], 4)
        self.hand_limit = tile([robot.HAND_TORQUE_LIMIT] * 4, 4)
        self.dh = wp.array(robot.WAM_DH, dtype=wp.float32, device=d)
        m7, c7 = lumped_link7(np.asarray(nominal_hand_q, dtype=np.float64))
        mc = np.concatenate([robot.WAM_LINK_MASS[:, None], robot.WAM_LINK_COM], axis=1)
        mc[6] = [m7, *c7]
        self.link_mass_com = wp.array(mc, dtype=wp.float32, device=d)
        self.base_rot = wp.array(np.tile(np.eye(3), (wc, 1, 1)), dtype=wp.mat33, device=d)
        #: TorqueSwitch (servo law): breakaway torque, outer-joint servo gains, clutch state per finger.
        self.breakaway = tile([robot.TORQUESWITCH_BREAKAWAY_TORQUE] * 3, 3)
        self.outer_kp = tile([robot.OUTER_SERVO_KP] * 3, 3)
        self.outer_kd = tile([robot.OUTER_SERVO_KD] * 3, 3)
        self.ts_engaged = wp.ones((wc, 3), dtype=wp.int32, device=d)
        self.ts_break_motor = z((wc, 3))
        #: Force regulation off: per finger, 1 puts its puck in torque mode (inner joint at ``fixed_torque``).
        self.torque_mode = wp.zeros((wc, 3), dtype=wp.int32, device=d)
        self.fixed_torque = z((wc, 3))
        #: Output: joint torques (world_count, 15) [N m], arm 7 then hand 8.
        self.tau = z((wc, 15))
        self._cmd: Recorded | None = None

    @property
    def arm_tau(self) -> wp.array:
        """(world_count, 7) commanded arm torques (a view of :attr:`tau`)."""
        return self.tau[:, :7]

    def bind(self, signals, arm_q_ref=None, arm_qd_ref=None, hand_q_ref=None) -> None:
        """Bind the measured joint state (``signals``) and the references (default: the hold ones)."""
        refs = (self.arm_q_hold if arm_q_ref is None else arm_q_ref, self.arm_qd_hold if arm_qd_ref is None else arm_qd_ref,
                self.hand_q_hold if hand_q_ref is None else hand_q_ref)
        for name, arr, n in zip(("arm_q_ref", "arm_qd_ref", "hand_q_ref"), refs, (7, 7, 8)):
            if arr.shape != (self.world_count, n) or arr.device != self.device:
                raise ValueError(f"{name}: expected ({self.world_count}, {n}) on {self.device}, got {arr.shape} on {arr.device}")
        from wamhand_warp.kernels import servo

        self._cmd = Recorded(
            servo.joint_servo_kernel,
            self.world_count,
            [signals.arm_q, signals.arm_qd, signals.hand_q, signals.hand_qd, *refs,
             self.dh, self.link_mass_com, self.base_rot, self.arm_kp, self.arm_kd, self.arm_limit, self.arm_ceiling,
             self.hand_kp, self.hand_kd, self.hand_limit, GRAVITY, 1, int(self.torqueswitch == "servo"),
             self.breakaway, self.outer_kp, self.outer_kd, self.torque_mode, self.fixed_torque],
            [self.tau, self.ts_engaged, self.ts_break_motor],
            device=self.device,
        )  # fmt: skip

    def set_fixed_torque(self, torque) -> None:
        """Put every finger's puck in torque mode with inner-joint torques ``torque`` [N m], (3,) or
        (world_count, 3) (force regulation off); the spread stays a position servo."""
        t = np.broadcast_to(np.asarray(torque, dtype=np.float32), (self.world_count, 3))
        lim = self.hand_limit.numpy()[:, :3]
        if not np.all(np.isfinite(t)) or np.any(np.abs(t) > lim):
            raise ValueError(f"fixed finger torque: expected finite values within +-{lim.max():g} N m, got {t.tolist()}")
        self.fixed_torque.assign(np.ascontiguousarray(t))
        self.torque_mode.fill_(1)

    def reset(self) -> None:
        """Re-engage every TorqueSwitch; every puck back in position mode."""
        self.ts_engaged.fill_(1)
        self.ts_break_motor.zero_()
        self.torque_mode.zero_()

    def step(self) -> None:
        """Compute :attr:`tau` from the bound state and references (one launch, all worlds)."""
        self._cmd()

    def is_graphable(self) -> bool:
        return True
