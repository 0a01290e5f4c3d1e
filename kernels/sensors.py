"""Sensor kernels: sensor clocks, tactile pressure synthesis / sampling / integration, wrist F/T, encoders.

Launched by :class:`wamhand_warp.devices.sensors.Sensors`; every launch covers all worlds. Per-world
parameters (rates, noise, biases, resolutions) are arrays, so a sweep varies them without a
recompile. Units: tactile pressures in N/cm^2 (the pad's unit, 1 N/cm^2 = 1e4 Pa), cell areas in
cm^2, lengths in m, forces in N, moments in N m, angles in rad.

Clocks: column ``clock`` of the ``(world_count, CLOCK_COUNT)`` clock arrays belongs to one sensor
(arm encoders, hand encoders, F/T, tactile). :func:`tick_sensor_clocks_kernel` runs first each
step and raises ``due``; a sensor kernel samples where ``due`` is set and otherwise leaves its
held outputs untouched (sample-and-hold: the held outputs are the sensor's state).

Noise is counter-based: the random state of one reading is a hash of (seed, world key, stream,
sample index, channel), so it is bit-for-bit reproducible for a seed and a world's noise does not
depend on the world count or on the other worlds. The stream is the sensor's clock column.
"""

import warp as wp

#: A clock tick counts as reached within this fraction of a period: absorbs the float32 rounding
#: of the seam's time (t = k * dt is not exact in float32) so a 40 Hz clock stepped at 1 ms fires at
#: step 25, not 26.
_CLOCK_TOLERANCE = wp.constant(1.0e-2)
#: Channels per stream in the noise hash (cells, joints or wrench axes of one sensor).
_STREAM_CHANNELS = wp.constant(65536)

__all__: list[str] = []


@wp.func
def _noise_state(seed: int, world: int, stream: int, sample: int, channel: int) -> wp.uint32:
    """Return the random state of one reading from (seed, world, stream, sample, channel)."""
    state = wp.rand_init(seed, world)
    state = wp.rand_init(wp.randi(state), stream * _STREAM_CHANNELS + channel)
    return wp.rand_init(wp.randi(state), sample)


@wp.func
def _quantize(x: float, resolution: float) -> float:
    """Round ``x`` to the nearest multiple of ``resolution`` (halfway cases away from zero)."""
    return wp.round(x / resolution) * resolution


@wp.func
def _box_distance(x: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> float:
    """Return the distance of ``x`` outside the box [lo, hi] (0 inside)."""
    dx = wp.max(wp.max(lo[0] - x[0], x[0] - hi[0]), 0.0)
    dy = wp.max(wp.max(lo[1] - x[1], x[1] - hi[1]), 0.0)
    dz = wp.max(wp.max(lo[2] - x[2], x[2] - hi[2]), 0.0)
    return wp.sqrt(dx * dx + dy * dy + dz * dz)


@wp.kernel
def tick_sensor_clocks_kernel(
    time: wp.array[wp.float32],  # (world_count,) [s], seam time
    next_time: wp.array2d[wp.float64],  # (world_count, clock_count) [s], state: next tick
    last_time: wp.array2d[wp.float64],  # (world_count, clock_count) [s], state: time of the last sample
    sample_count: wp.array2d[wp.int32],  # (world_count, clock_count), state: samples since reset
    rate_hz: wp.array2d[wp.float32],  # (world_count, clock_count) [Hz]
    # outputs
    due: wp.array2d[wp.int32],  # (world_count, clock_count): 1 where the sensor samples this step
    sample_time: wp.array2d[wp.float32],  # (world_count, clock_count) [s], held: time of the last sample
    sample_dt: wp.array2d[wp.float32],  # (world_count, clock_count) [s], held: time since the previous sample
):
    """Advance each world's sensor clocks; raise ``due`` when a tick has been reached.

    A clock with ``sample_count == 0`` (after reset) samples at once and starts its tick grid there;
    later ticks lie on that grid (``next_time += n * period``) so the mean rate is exact even when the
    step does not divide the period. Missed ticks are skipped (one sample per step at most). Clock
    arithmetic is float64 so a long run does not drift; time running backwards re-arms the clock.
    """
    w, c = wp.tid()
    t = wp.float64(time[w])
    period = wp.float64(1.0) / wp.float64(rate_hz[w, c])
    tol = wp.float64(_CLOCK_TOLERANCE) * period
    n = sample_count[w, c]
    if n > 0 and t < last_time[w, c]:
        n = 0
    if n > 0 and t < next_time[w, c] - tol:
        due[w, c] = 0
        return
    tick = next_time[w, c]
    if n == 0:
        tick = t
        sample_dt[w, c] = 0.0
    else:
        sample_dt[w, c] = wp.float32(t - last_time[w, c])
    ticks = wp.floor((t - tick + tol) / period) + wp.float64(1.0)
    next_time[w, c] = tick + ticks * period
    last_time[w, c] = t
    sample_count[w, c] = n + 1
    sample_time[w, c] = time[w]
    due[w, c] = 1


@wp.kernel
def synthesize_pad_pressure_kernel(
    cell_pos: wp.array2d[wp.vec3],  # (pad_count, cell_count) [m], pad frame
    cell_area_cm2: wp.array2d[wp.float32],  # (pad_count, cell_count) [cm^2]
    pad_lo: wp.array[wp.vec3],  # (pad_count,) [m], pad frame: active-area box
    pad_hi: wp.array[wp.vec3],  # (pad_count,) [m]
    contact_count: wp.array[wp.int32],  # (world_count,)
    contact_pad: wp.array2d[wp.int32],  # (world_count, max_contacts): pad id or -1
    contact_point: wp.array2d[wp.vec3],  # (world_count, max_contacts) [m], world
    contact_force_n: wp.array2d[wp.float32],  # (world_count, max_contacts) [N]
    pad_pose: wp.array2d[wp.transform],  # (world_count, pad_count): pad frame in the world
    spread_sigma: wp.array2d[wp.float32],  # (world_count, pad_count) [m]
    margin: wp.array[wp.float32],  # (world_count,) [m]
    # outputs
    true_pressure: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2]
):
    """Spread each contact's normal force over the cells of its pad: the noiseless pad pressure.

    For a contact on pad p whose point, in the pad frame, lies at most ``margin`` outside the pad's
    box, cell i receives ``f * g_i / sum_j g_j`` with ``g_i = exp(-|x - c_i|^2 / (2 sigma^2))``, so the
    cell forces sum to the contact force (conserved); pressure = cell force / cell area. The
    weights are taken relative to the nearest cell (``|x - c_i|^2 - min_j |x - c_j|^2``) so the
    nearest weight is 1 and the sum cannot underflow to 0/0 far from the cells. One thread per
    (world, pad) loops over the world's contact slots in order: deterministic, no atomics.
    """
    w, p = wp.tid()
    cell_count = cell_pos.shape[1]
    for i in range(cell_count):
        true_pressure[w, p, i] = 0.0
    inv_pose = wp.transform_inverse(pad_pose[w, p])
    sigma = spread_sigma[w, p]
    inv_two_sigma2 = 1.0 / (2.0 * sigma * sigma)
    lo = pad_lo[p]
    hi = pad_hi[p]
    n = wp.min(contact_count[w], contact_pad.shape[1])
    for c in range(n):
        f = contact_force_n[w, c]
        if contact_pad[w, c] != p or f <= 0.0:
            continue
        x = wp.transform_point(inv_pose, contact_point[w, c])
        if _box_distance(x, lo, hi) > margin[w]:
            continue
        d2_min = float(1.0e30)
        for i in range(cell_count):
            d2_min = wp.min(d2_min, wp.length_sq(x - cell_pos[p, i]))
        weight_sum = float(0.0)
        for i in range(cell_count):
            weight_sum += wp.exp(-(wp.length_sq(x - cell_pos[p, i]) - d2_min) * inv_two_sigma2)
        scale = f / weight_sum
        for i in range(cell_count):
            g = wp.exp(-(wp.length_sq(x - cell_pos[p, i]) - d2_min) * inv_two_sigma2)
            true_pressure[w, p, i] = true_pressure[w, p, i] + scale * g / cell_area_cm2[p, i]


@wp.kernel
def sample_pad_pressure_kernel(
    due: wp.array2d[wp.int32],  # (world_count, clock_count)
    sample_count: wp.array2d[wp.int32],  # (world_count, clock_count)
    true_pressure: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2]
    pad_pose: wp.array2d[wp.transform],  # (world_count, pad_count), world
    offset: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2]: zero offset per cell
    noise_sigma: wp.array[wp.float32],  # (world_count,) [N/cm^2]
    resolution: wp.array[wp.float32],  # (world_count,) [N/cm^2]: 1/256
    full_scale: wp.array[wp.float32],  # (world_count,) [N/cm^2]: 4095/256
    noise_key: wp.array[wp.int32],  # (world_count,) noise stream of each world (default: its index)
    seed: int,
    clock: int,
    # outputs
    pressure: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2], held
    sampled_pad_pose: wp.array2d[wp.transform],  # (world_count, pad_count), held: pad pose at the sample
):
    """Sample the pads where the tactile clock is due: reading = clip(q(true + offset + noise), 0, full).

    ``q`` rounds to ``resolution`` (the puck's 12-bit value / 256). The reading still contains the
    cell's offset; the tare is removed by :func:`integrate_pad_pressure_kernel`, as Barrett's drivers
    do. Elsewhere the held reading is left as it is.
    """
    w, p = wp.tid()
    if due[w, clock] == 0:
        return
    sample = sample_count[w, clock] - 1
    sigma = noise_sigma[w]
    res = resolution[w]
    top = full_scale[w]
    cell_count = true_pressure.shape[2]
    for i in range(cell_count):
        x = true_pressure[w, p, i] + offset[w, p, i]
        if sigma > 0.0:
            state = _noise_state(seed, noise_key[w], clock, sample, p * cell_count + i)
            x += sigma * wp.randn(state)
        pressure[w, p, i] = wp.clamp(_quantize(x, res), 0.0, top)
    sampled_pad_pose[w, p] = pad_pose[w, p]


@wp.kernel
def integrate_pad_pressure_kernel(
    cell_pos: wp.array2d[wp.vec3],  # (pad_count, cell_count) [m], pad frame
    cell_area_cm2: wp.array2d[wp.float32],  # (pad_count, cell_count) [cm^2]
    pressure: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2], sampled
    tare: wp.array3d[wp.float32],  # (world_count, pad_count, cell_count) [N/cm^2]
    sampled_pad_pose: wp.array2d[wp.transform],  # (world_count, pad_count), world, at the sample
    sample_time: wp.array2d[wp.float32],  # (world_count, clock_count) [s]
    threshold: wp.array2d[wp.float32],  # (world_count, pad_count) [N]
    clock: int,
    # outputs
    force: wp.array2d[wp.float32],  # (world_count, pad_count) [N]
    centroid_pad: wp.array2d[wp.vec3],  # (world_count, pad_count) [m], pad frame
    centroid: wp.array2d[wp.vec3],  # (world_count, pad_count) [m], world
    contact: wp.array2d[wp.int32],  # (world_count, pad_count): 1 where force >= threshold
    estimate_time: wp.array2d[wp.float32],  # (world_count, pad_count) [s]: time of the sample used
):
    """Integrate the sampled pad into a normal force and a centre of pressure.

    ``F = sum_i (p_i - tare_i) A_i`` [N with p in N/cm^2, A in cm^2], signed per cell: the tare is the
    mean unloaded reading (see ``Sensors.reset``), so an unloaded pad reads zero on average; clipping
    each cell at zero before summing (RCPRG's ``max(0, raw - offset)``) would add the positive half of
    the noise, +0.1 N per fingertip. The centroid is the discrete centre of pressure
    ``sum_i F_i+ c_i / sum_i F_i+`` over the positive cell forces, in the pad frame and, through the pad
    pose held at the sample, in the world (ground truth, for metrics: the controller maps
    ``centroid_pad`` through the forward kinematics of the measured joints). Below the threshold the
    centroids are zero and ``contact`` is 0; the force is reported either way.
    """
    w, p = wp.tid()
    total = float(0.0)
    positive = float(0.0)
    moment = wp.vec3(0.0)
    for i in range(cell_pos.shape[1]):
        f_i = (pressure[w, p, i] - tare[w, p, i]) * cell_area_cm2[p, i]
        total += f_i
        f_pos = wp.max(f_i, 0.0)
        positive += f_pos
        moment += f_pos * cell_pos[p, i]
    force[w, p] = total
    estimate_time[w, p] = sample_time[w, clock]
    if positive > 0.0 and total > 0.0 and total >= threshold[w, p]:
        local = moment / positive
        centroid_pad[w, p] = local
        centroid[w, p] = wp.transform_point(sampled_pad_pose[w, p], local)
        contact[w, p] = 1
    else:
        centroid_pad[w, p] = wp.vec3(0.0)
        centroid[w, p] = wp.vec3(0.0)
        contact[w, p] = 0


@wp.kernel
def sample_wrist_wrench_kernel(
    due: wp.array2d[wp.int32],  # (world_count, clock_count)
    sample_count: wp.array2d[wp.int32],  # (world_count, clock_count)
    wrist_wrench: wp.array2d[wp.float32],  # (world_count, 6) [N, N m], world axes, moment about sensor origin
    sensor_pose: wp.array[wp.transform],  # (world_count,): F/T sensing frame in the world
    bias: wp.array2d[wp.float32],  # (world_count, 6) [N, N m]
    noise_sigma: wp.array2d[wp.float32],  # (world_count, 6) [N, N m]
    resolution: wp.array2d[wp.float32],  # (world_count, 6) [N, N m]
    full_scale: wp.array2d[wp.float32],  # (world_count, 6) [N, N m]: symmetric range
    noise_key: wp.array[wp.int32],  # (world_count,) noise stream of each world (default: its index)
    seed: int,
    clock: int,
    # outputs
    wrench: wp.array2d[wp.float32],  # (world_count, 6) [N, N m], sensor frame, held
):
    """Sample the wrist F/T where due: clip(q(R^T f, R^T m + bias + noise), -range, range)."""
    w = wp.tid()
    if due[w, clock] == 0:
        return
    sample = sample_count[w, clock] - 1
    rot = wp.transform_get_rotation(sensor_pose[w])
    f = wp.quat_rotate_inv(rot, wp.vec3(wrist_wrench[w, 0], wrist_wrench[w, 1], wrist_wrench[w, 2]))
    m = wp.quat_rotate_inv(rot, wp.vec3(wrist_wrench[w, 3], wrist_wrench[w, 4], wrist_wrench[w, 5]))
    for k in range(6):
        x = float(0.0)
        if k < 3:
            x = f[k]
        else:
            x = m[k - 3]
        x += bias[w, k]
        sigma = noise_sigma[w, k]
        if sigma > 0.0:
            state = _noise_state(seed, noise_key[w], clock, sample, k)
            x += sigma * wp.randn(state)
        top = full_scale[w, k]
        wrench[w, k] = wp.clamp(_quantize(x, resolution[w, k]), -top, top)


@wp.kernel
def sample_joint_encoders_kernel(
    due: wp.array2d[wp.int32],  # (world_count, clock_count)
    sample_count: wp.array2d[wp.int32],  # (world_count, clock_count)
    sample_dt: wp.array2d[wp.float32],  # (world_count, clock_count) [s]
    q_true: wp.array2d[wp.float32],  # (world_count, dof_count) [rad]
    resolution: wp.array2d[wp.float32],  # (world_count, dof_count) [rad]
    noise_sigma: wp.array[wp.float32],  # (world_count,) [rad]
    cutoff: wp.array[wp.float32],  # (world_count,) [rad/s]: velocity low-pass omega_p, 0 = none
    noise_key: wp.array[wp.int32],  # (world_count,) noise stream of each world (default: its index)
    seed: int,
    clock: int,
    # outputs (held; q and qd_raw are read back as the previous sample)
    q: wp.array2d[wp.float32],  # (world_count, dof_count) [rad]
    qd_raw: wp.array2d[wp.float32],  # (world_count, dof_count) [rad/s]: last finite difference
    qd: wp.array2d[wp.float32],  # (world_count, dof_count) [rad/s]: velocity estimate
):
    """Sample joint encoders where due: q = q(q_true + noise); velocity as libbarrett estimates it.

    ``v_k = (q_k - q_{k-1}) / T`` with T the time between the two samples, then (``cutoff > 0``) the
    first-order low-pass ``omega_p / (s + omega_p)`` discretised by Tustin with that T, as
    libbarrett's ``FirstOrderFilter``: ``y_k = (a (v_k + v_{k-1}) - (a - 2) y_{k-1}) / (a + 2)``,
    ``a = omega_p T``. ``cutoff == 0`` gives the plain difference. The first sample after a reset
    has no predecessor: its velocity (and the filter state) is 0. T <= 0 (repeated time) keeps
    the previous difference rather than dividing by zero.
    """
    w, j = wp.tid()
    if due[w, clock] == 0:
        return
    n = sample_count[w, clock]
    x = q_true[w, j]
    sigma = noise_sigma[w]
    if sigma > 0.0:
        state = _noise_state(seed, noise_key[w], clock, n - 1, j)
        x += sigma * wp.randn(state)
    q_new = _quantize(x, resolution[w, j])
    if n == 1:
        qd_raw[w, j] = 0.0
        qd[w, j] = 0.0
    else:
        dt = sample_dt[w, clock]
        v_prev = qd_raw[w, j]
        v = v_prev
        if dt > 0.0:
            v = (q_new - q[w, j]) / dt
        omega = cutoff[w]
        if omega > 0.0:
            a = omega * dt
            qd[w, j] = (a * (v + v_prev) - (a - 2.0) * qd[w, j]) / (a + 2.0)
        else:
            qd[w, j] = v
        qd_raw[w, j] = v
    q[w, j] = q_new
