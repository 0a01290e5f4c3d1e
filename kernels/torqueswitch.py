"""BarrettHand TorqueSwitch (clutch) as a servo law: the joint references a finger's puck produces.

One motor drives the inner and the outer joint of a finger through the TorqueSwitch (facts 2.4, libbarrett
``hand.cpp``). Motor position in inner-joint units ``m = theta_motor / 125``:

* engaged (before breakaway): ``q_inner,ref = m``, ``q_outer,ref = m / 3`` (ratios 125 : 375);
* breakaway: when the inner joint's servo torque reaches ``breakaway_torque`` while engaged, the clutch
  slips: the inner link stays at the motor position it had then, ``m_b`` (its worm holds it and the
  clutch keeps pressing it with about the breakaway torque), and all further motor motion goes to the
  outer link, whose absolute angle is ``theta_motor / 93.75 = 4 m / 3``:
  ``q_inner,ref = m_b``, ``q_outer,ref = 4 m / 3 - m_b`` (continuous at ``m = m_b``);
* re-engage: when the motor comes back below ``m_b`` (the finger opens), the clutch resets.
"""

import warp as wp


@wp.func
def torqueswitch_references(
    motor: float,  # motor position in inner-joint units [rad]
    inner_torque: float,  # inner-joint servo torque this step (engaged law) [N m]
    breakaway_torque: float,  # [N m], > 0
    engaged: int,  # 1 before breakaway
    break_motor: float,  # motor position at breakaway [rad] (used when engaged == 0)
):
    """Return (inner_ref, outer_ref, engaged, break_motor) of one finger for this step."""
    e = engaged
    mb = break_motor
    if e == 0 and motor < mb:
        e = 1
    if e == 1 and inner_torque >= breakaway_torque:
        e = 0
        mb = motor
    inner_ref = motor
    outer_ref = motor / 3.0
    if e == 0:
        inner_ref = mb
        outer_ref = 4.0 / 3.0 * motor - mb
    return inner_ref, outer_ref, e, mb


@wp.kernel
def step_torqueswitch_kernel(
    motor: wp.array2d[wp.float32],  # (world_count, 3) motor positions, inner-joint units [rad]
    inner_torque: wp.array2d[wp.float32],  # (world_count, 3) [N m]
    breakaway_torque: wp.array2d[wp.float32],  # (world_count, 3) [N m]
    # outputs (state updated in place)
    engaged: wp.array2d[wp.int32],  # (world_count, 3)
    break_motor: wp.array2d[wp.float32],  # (world_count, 3) [rad]
    inner_ref: wp.array2d[wp.float32],  # (world_count, 3) [rad]
    outer_ref: wp.array2d[wp.float32],  # (world_count, 3) [rad]
):
    w, f = wp.tid()
    qi, qo, e, mb = torqueswitch_references(
        motor[w, f], inner_torque[w, f], breakaway_torque[w, f], engaged[w, f], break_motor[w, f]
    )
    inner_ref[w, f] = qi
    outer_ref[w, f] = qo
    engaged[w, f] = e
    break_motor[w, f] = mb
