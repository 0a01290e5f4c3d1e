"""TorqueSwitch breakaway of the BH8-280 fingers: NumPy reference, Warp wrapper and a finger fixture.

The law (``wamhand_warp.kernels.torqueswitch``): the outer joint is coupled at 1/3 of the inner one
until the inner joint's servo torque reaches ``robot.TORQUESWITCH_BREAKAWAY_TORQUE``; then the inner link
holds and the motor's further motion closes the outer link alone (at 4/3 of the motor rate in
inner-joint units). With this law the MJCF has no coupling equality: each puck servos the inner
joint to ``inner_ref`` and the outer joint to ``outer_ref`` (gains ``robot.HAND_SERVO_KP`` and
``robot.OUTER_SERVO_KP``).

:func:`run_finger_against_obstacle` closes the thumb of a fixed hand against a fixed block in the path
of its inner link (MuJoCo C, the project's finger geometry and inertias) and returns the trace used by
the test and by ``wamhand validate``.
"""

from __future__ import annotations

import math

import numpy as np

from wamhand_warp.model import robot

__all__ = ["TorqueSwitch", "finger_fixture_mjcf", "run_finger_against_obstacle", "torqueswitch_reference"]


def torqueswitch_reference(motor, inner_torque, breakaway_torque, engaged, break_motor):
    """NumPy twin of ``kernels.torqueswitch.torqueswitch_references`` (element-wise over arrays).

    Returns:
        (inner_ref, outer_ref, engaged, break_motor), arrays shaped like ``motor``.
    """
    motor = np.asarray(motor, dtype=np.float64)
    e = np.array(engaged, dtype=np.int32, copy=True)
    mb = np.array(break_motor, dtype=np.float64, copy=True)
    e = np.where((e == 0) & (motor < mb), 1, e)
    brk = (e == 1) & (np.asarray(inner_torque) >= np.asarray(breakaway_torque))
    e = np.where(brk, 0, e)
    mb = np.where(brk, motor, mb)
    inner = np.where(e == 1, motor, mb)
    outer = np.where(e == 1, motor / 3.0, 4.0 / 3.0 * motor - mb)
    return inner, outer, e, mb


class TorqueSwitch:
    """Clutch state of every finger of every world, stepped by one Warp launch.

    Args:
        world_count: worlds.
        breakaway_torque: inner-joint torque at which the clutch slips [N m] (> 0).
        device: Warp device.
    """

    def __init__(self, world_count: int, breakaway_torque: float = None, *, device="cpu"):
        import warp as wp

        tau = robot.TORQUESWITCH_BREAKAWAY_TORQUE if breakaway_torque is None else float(breakaway_torque)
        if not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"breakaway_torque: expected a finite value > 0 [N m], got {breakaway_torque!r}")
        shape = (world_count, robot.FINGER_COUNT)
        self.device = device
        self.breakaway_torque = wp.full(shape, tau, dtype=wp.float32, device=device)
        self.engaged = wp.ones(shape, dtype=wp.int32, device=device)
        self.break_motor = wp.zeros(shape, dtype=wp.float32, device=device)
        self.inner_ref = wp.zeros(shape, dtype=wp.float32, device=device)
        self.outer_ref = wp.zeros(shape, dtype=wp.float32, device=device)

    def reset(self) -> None:
        self.engaged.fill_(1)
        self.break_motor.zero_()

    def step(self, motor, inner_torque) -> None:
        """Update the references from ``motor`` and ``inner_torque`` (both ``(world_count, 3)`` wp arrays)."""
        import warp as wp

        from wamhand_warp.kernels import torqueswitch as k

        wp.launch(k.step_torqueswitch_kernel, dim=self.engaged.shape,
                  inputs=[motor, inner_torque, self.breakaway_torque],
                  outputs=[self.engaged, self.break_motor, self.inner_ref, self.outer_ref], device=self.device)  # fmt: skip


# --------------------------------------------------------------------------------------------------
# Fixture: the thumb of a fixed hand closing against a block
# --------------------------------------------------------------------------------------------------

#: Inner-joint angle at which the block stops the inner link [rad].
FIXTURE_BLOCK_ANGLE = 0.6


def finger_fixture_mjcf(block_angle: float = FIXTURE_BLOCK_ANGLE) -> str:
    """A fixed palm with the thumb (no coupling equality) and a block touching its inner link at ``block_angle``."""
    from wamhand_warp.model.mjcf import OBJECT_BITS, _finger_xml, _fmt, _quat_wxyz

    lines = _finger_xml(2, "      ")
    frames = robot.finger_frames(2, 0.0, block_angle, block_angle / 3)
    t2 = frames[1]
    half = np.array([0.008, 0.006, 0.015])
    # Block centred over the middle of the inner link, on its closing side (+y of frame 2).
    centre = t2[:3, 3] + t2[:3, :3] @ np.array([0.035, 0.011 + half[1] + 0.0005, 0.0])
    quat = _quat_wxyz(t2[:3, :3])
    return f"""<mujoco model="torqueswitch_fixture">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 0" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <default><geom friction="0.8 0 0"/></default>
  <worldbody>
    <body name="bh_palm" pos="0 0 0">
      <inertial pos="0 0 0.037" mass="{robot.PALM_MASS:g}" diaginertia="7e-4 5e-4 6e-4"/>
{chr(10).join(lines)}
    </body>
    <geom name="block" type="box" pos="{_fmt(centre)}" quat="{_fmt(quat)}" size="{_fmt(half)}" contype="{OBJECT_BITS[0]}" conaffinity="{OBJECT_BITS[1]}"/>
  </worldbody>
</mujoco>
"""


def run_finger_against_obstacle(duration: float = 1.4, motor_rate: float = 1.0, motor_start: float = 0.2,
                                breakaway_torque: float | None = None, use_warp: bool = False) -> dict:
    """Close the thumb with its motor ramping at ``motor_rate`` [rad/s, inner units] from ``motor_start``.

    The puck servos follow the TorqueSwitch law (NumPy reference, or the Warp function with ``use_warp``).
    Returns arrays over time: ``t``, ``motor``, ``q_inner``, ``q_outer``, ``inner_torque``, ``engaged``,
    and ``break_time`` / ``break_torque`` (nan if no breakaway).
    """
    import mujoco

    tau_b = robot.TORQUESWITCH_BREAKAWAY_TORQUE if breakaway_torque is None else breakaway_torque
    m = mujoco.MjModel.from_xml_string(finger_fixture_mjcf())
    d = mujoco.MjData(m)
    ji, jo = m.joint("f3_inner"), m.joint("f3_outer")
    qi_adr, qo_adr, di, do = ji.qposadr[0], jo.qposadr[0], ji.dofadr[0], jo.dofadr[0]
    d.qpos[qi_adr] = motor_start
    d.qpos[qo_adr] = motor_start / 3
    mujoco.mj_forward(m, d)
    ts = None
    if use_warp:
        import warp as wp

        ts = TorqueSwitch(1, tau_b)
        motor_a = wp.zeros((1, 3), dtype=wp.float32)
        torque_a = wp.zeros((1, 3), dtype=wp.float32)
    engaged, mb = np.int32(1), 0.0
    steps = int(round(duration / m.opt.timestep))
    rec = {k: np.zeros(steps) for k in ("t", "motor", "q_inner", "q_outer", "inner_torque", "engaged")}
    break_time = break_torque = math.nan
    for k in range(steps):
        t = k * m.opt.timestep
        motor = motor_start + motor_rate * t
        qi, qo = d.qpos[qi_adr], d.qpos[qo_adr]
        tau_eng = robot.HAND_SERVO_KP * (motor - qi) - robot.HAND_SERVO_KD * d.qvel[di]
        if use_warp:
            motor_a.assign(np.full((1, 3), motor, dtype=np.float32))
            torque_a.assign(np.full((1, 3), tau_eng, dtype=np.float32))
            ts.step(motor_a, torque_a)
            inner_ref, outer_ref = float(ts.inner_ref.numpy()[0, 2]), float(ts.outer_ref.numpy()[0, 2])
            new_e = int(ts.engaged.numpy()[0, 2])
        else:
            inner_ref, outer_ref, new_e, mb = torqueswitch_reference(motor, tau_eng, tau_b, engaged, mb)
            new_e = int(new_e)
        if engaged == 1 and new_e == 0 and math.isnan(break_time):
            break_time, break_torque = t, tau_eng
        engaged = np.int32(new_e)
        tau_i = robot.HAND_SERVO_KP * (inner_ref - qi) - robot.HAND_SERVO_KD * d.qvel[di]
        tau_o = robot.OUTER_SERVO_KP * (outer_ref - qo) - robot.OUTER_SERVO_KD * d.qvel[do]
        d.qfrc_applied[di] = np.clip(tau_i, -robot.HAND_TORQUE_LIMIT, robot.HAND_TORQUE_LIMIT)
        d.qfrc_applied[do] = np.clip(tau_o, -robot.HAND_TORQUE_LIMIT, robot.HAND_TORQUE_LIMIT)
        mujoco.mj_step(m, d)
        for key, val in (("t", t), ("motor", motor), ("q_inner", d.qpos[qi_adr]), ("q_outer", d.qpos[qo_adr]),
                         ("inner_torque", tau_i), ("engaged", engaged)):
            rec[key][k] = val
    rec["break_time"], rec["break_torque"] = break_time, break_torque
    return rec
