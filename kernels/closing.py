"""Closing phase of the case study: each finger closes until its pad detects the object, then holds.

See :meth:`wamhand_warp.control.controller.ArmHandController.closing_step`.
"""

import warp as wp


@wp.kernel
def close_fingers_kernel(
    tactile_force: wp.array2d[wp.float32],  # (world_count, pad_count) [N] pad force estimates
    threshold: wp.array2d[wp.float32],  # (world_count, 3) [N] contact detected at or above this
    start_inner: wp.array2d[wp.float32],  # (world_count, 3) [rad] inner-joint references at the start
    limit_inner: wp.array2d[wp.float32],  # (world_count, 3) [rad] no reference beyond this
    rate: float,  # [rad/s] closing speed of the inner joints, > 0
    time: wp.array[wp.float32],  # (world_count,) [s] current time (the loop's clock)
    t0: float,  # [s] start of the closing
    spread: float,  # [rad] spread of fingers 1 and 2
    # outputs (latched state updated in place)
    latched: wp.array2d[wp.int32],  # (world_count, 3): 1 once the pad has detected contact
    latched_inner: wp.array2d[wp.float32],  # (world_count, 3) [rad] reference held since the contact
    hand_q_ref: wp.array2d[wp.float32],  # (world_count, 8) robot.HAND_JOINT_NAMES order
    all_latched: wp.array[wp.int32],  # (world_count,): 1 when the three pads touch
):
    """Inner reference ``min(start + rate * elapsed, limit)`` until the pad's force estimate reaches the
    threshold, then held there (the finger stops where it met the object); outer = inner / 3 (the
    TorqueSwitch before breakaway), spread fixed."""
    w = wp.tid()
    elapsed = wp.max(0.0, time[w] - t0)
    count = int(0)
    for j in range(3):
        ref = wp.min(start_inner[w, j] + rate * elapsed, limit_inner[w, j])
        if latched[w, j] == 0 and tactile_force[w, j] >= threshold[w, j]:
            latched[w, j] = 1
            latched_inner[w, j] = ref
        if latched[w, j] != 0:
            ref = latched_inner[w, j]
            count += 1
        k = 1
        if j == 1:
            k = 4
        if j == 2:
            k = 6
        hand_q_ref[w, k] = ref
        hand_q_ref[w, k + 1] = ref / 3.0
    hand_q_ref[w, 0] = spread
    hand_q_ref[w, 3] = spread
    all_latched[w] = 0
    if count == 3:
        all_latched[w] = 1
