"""Sensor models of the WAM + BH8-280: joint encoders, wrist F/T, tactile pads (batched over worlds).

:class:`Sensors` turns the engine seam (:class:`wamhand_warp.engines.signals.EngineSignals`) into what the
real robot's drivers report, each sensor on its own clock with sample-and-hold:

* **Joint encoders** (arm 500 Hz, hand 100 Hz): ``q = round((q_true + n) / r) r`` with ``r`` one
  count, ``2 pi / (4096 N)`` for a 4096-count motor encoder behind an N:1 drive. The arm velocity is
  libbarrett's estimate: the finite difference of successive samples through the first-order
  low-pass ``omega_p / (s + omega_p)``, omega_p = 180 rad/s, Tustin-discretised. The hand velocity
  is the plain difference of successive samples at the hand rate (the hand pucks report positions
  only; ``hand_velocity_cutoff_rad_s = 0``).
* **Wrist F/T** (500 Hz): the seam's wrench of the hand on the arm (world components, moment about
  the sensor origin) rotated into the sensing frame, ``[R^T f, R^T m] + bias + n``, rounded to the
  resolution and clipped to the range (datasheet FT-02-2011, ``robot.FT_RANGE / FT_RESOLUTION``).
* **Tactile pads** (40 Hz, ESTIMATE): contact normal forces are spread over the cells of the pad
  they touch with a Gaussian of the distance (force conserved) into the true pressure
  [N/cm^2, 1 N/cm^2 = 1e4 Pa]; the sampled reading is ``clip(round((p + offset + n) * 256) / 256,
  0, 4095/256)``; the estimate the controller uses is ``F = sum_i max(0, p_i - tare_i) A_i`` and
  the centre of pressure, in the pad frame and (through the pad pose at the sample) the world.

Noise is Gaussian, from a counter-based hash of (seed, world, sensor, sample index, channel):
bit-for-bit reproducible for a seed, and world k's noise is the same whatever the world count.

Every parameter is a per-world array (:meth:`Sensors.set_world_param`), so sweeps never recompile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Annotated

import numpy as np

from wamhand_warp.config import Bounds, check_fields
from wamhand_warp.model import robot
from wamhand_warp.engines.signals import PAD_COUNT, PAD_FINGER1, PAD_PALM, PAD_THUMB, EngineSignals
from wamhand_warp.model.tactile import CELL_COUNT

# Encoder and tactile read-out resolutions: published numbers, in model.robot.
from wamhand_warp.model.robot import (  # noqa: E402, F401
    ARM_DRIVE_RATIO, ARM_ENCODER_RESOLUTION, ENCODER_COUNTS, HAND_DRIVE_RATIO, HAND_ENCODER_RESOLUTION,
    TACTILE_FULL_SCALE, TACTILE_RESOLUTION,
)

#: Clock columns of Sensors.sample_time / sample_count / due (also the noise stream ids).
CLOCK_ARM, CLOCK_HAND, CLOCK_FT, CLOCK_TACTILE = 0, 1, 2, 3
CLOCK_COUNT = 4


@dataclass(kw_only=True, frozen=True)
class SensorCfg:
    """Sensor rates, noise, bias, resolution and range. Plain values; :class:`Sensors` bakes them."""

    arm_encoder_rate_hz: Annotated[float, Bounds(gt=0.0, le=1e5, unit="Hz")] = 500.0
    """Arm joint-encoder sample rate [Hz] (libbarrett's 500 Hz real-time loop)."""
    hand_encoder_rate_hz: Annotated[float, Bounds(gt=0.0, le=1e5, unit="Hz")] = 100.0
    """Hand joint-encoder sample rate [Hz]."""
    ft_rate_hz: Annotated[float, Bounds(gt=0.0, le=1e5, unit="Hz")] = 500.0
    """Wrist F/T sample rate [Hz] (read in the 500 Hz loop; the sensor itself runs at 2.5 kHz)."""
    tactile_rate_hz: Annotated[float, Bounds(gt=0.0, le=1e5, unit="Hz")] = 40.0
    """Tactile pad sample rate [Hz] (ESTIMATE, not published)."""
    arm_encoder_resolution_rad: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1.0, unit="rad")] = ARM_ENCODER_RESOLUTION
    """One count per arm joint [rad], length 7: 2 pi / (4096 N), N = 42, 28.25, 28.25, 18, 9.7, 9.7, 14.93."""
    hand_encoder_resolution_rad: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1.0, unit="rad")] = HAND_ENCODER_RESOLUTION
    """One count per hand joint [rad], length 8 (robot.HAND_JOINT_NAMES): 2 pi / (4096 N), N = 17.5 spread,
    125 inner, 375 outer."""
    arm_encoder_noise_sigma_rad: Annotated[float, Bounds(ge=0.0, le=1.0, unit="rad")] = 0.0
    """Gaussian noise added to every arm joint before quantisation [rad], >= 0."""
    hand_encoder_noise_sigma_rad: Annotated[float, Bounds(ge=0.0, le=1.0, unit="rad")] = 0.0
    """Gaussian noise added to every hand joint before quantisation [rad], >= 0."""
    arm_velocity_cutoff_rad_s: Annotated[float, Bounds(ge=0.0, le=1e5, unit="rad/s")] = 180.0
    """Arm velocity low-pass omega_p [rad/s] (libbarrett); 0 = plain finite difference."""
    hand_velocity_cutoff_rad_s: Annotated[float, Bounds(ge=0.0, le=1e5, unit="rad/s")] = 0.0
    """Hand velocity low-pass omega_p [rad/s]; 0 (default) = plain difference at the hand rate."""
    ft_bias: Annotated[tuple[float, ...], Bounds(ge=-1e3, le=1e3, unit="N, N m")] = (0.0,) * 6
    """F/T bias added in the sensor frame (Fx, Fy, Fz [N], Tx, Ty, Tz [N m]), length 6."""
    ft_noise_sigma: Annotated[tuple[float, ...], Bounds(ge=0.0, le=1e3, unit="N, N m")] = tuple(float(x) for x in robot.FT_RESOLUTION)
    """F/T Gaussian noise per axis [N, N m], length 6, >= 0. The datasheet gives "2 bits of 12" unfiltered;
    the default is one resolution step per axis."""
    ft_range: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1e4, unit="N, N m")] = tuple(float(x) for x in robot.FT_RANGE)
    """F/T symmetric saturation per axis [N, N m], length 6, > 0 (robot.FT_RANGE)."""
    ft_resolution: Annotated[tuple[float, ...], Bounds(gt=0.0, le=1e3, unit="N, N m")] = tuple(float(x) for x in robot.FT_RESOLUTION)
    """F/T quantisation step per axis [N, N m], length 6, > 0 (robot.FT_RESOLUTION)."""
    tactile_noise_sigma_n_cm2: Annotated[float, Bounds(ge=0.0, le=100.0, unit="N/cm^2")] = 0.05
    """Gaussian noise per cell reading [N/cm^2] (ESTIMATE, about 13 LSB), >= 0."""
    tactile_offset_n_cm2: Annotated[float, Bounds(ge=-100.0, le=100.0, unit="N/cm^2")] = 0.0
    """Zero offset of every cell reading [N/cm^2]; the tare removes it (per cell via set_world_param)."""
    tactile_resolution_n_cm2: Annotated[float, Bounds(gt=0.0, le=100.0, unit="N/cm^2")] = TACTILE_RESOLUTION
    """Tactile quantisation step [N/cm^2] (12-bit raw / 256)."""
    tactile_range_n_cm2: Annotated[float, Bounds(gt=0.0, le=1e4, unit="N/cm^2")] = TACTILE_FULL_SCALE
    """Tactile saturation: readings are clipped to [0, this] [N/cm^2] (4095 / 256)."""
    tactile_spread_sigma_finger_m: Annotated[float, Bounds(gt=0.0, le=0.1, unit="m")] = 0.005
    """Gaussian spread of a contact over fingertip cells [m], > 0. ESTIMATE: the pad's elastomer cover
    spreads a fingertip load over about 1 cm; with 3 mm, the case study's 10 N thumb load (touching
    at the curved tip, 14 mm^2 cells) saturated cells at 16 N/cm^2 and the estimate read 20 % low."""
    tactile_spread_sigma_palm_m: Annotated[float, Bounds(gt=0.0, le=0.1, unit="m")] = 0.006
    """Gaussian spread of a contact over palm cells [m], > 0."""
    tactile_margin_m: Annotated[float, Bounds(ge=0.0, le=0.1, unit="m")] = 0.003
    """A contact farther than this outside a pad's active area gives no pressure [m], >= 0."""
    tactile_contact_threshold_finger_n: Annotated[float, Bounds(ge=0.0, le=100.0, unit="N")] = 0.25
    """Fingertip force estimate below which no contact (and no centroid) is reported [N], >= 0.
    ESTIMATE: about 5 sigma of the unloaded estimate, which at the default 0.05 N/cm^2 noise reads
    0 +- 0.05 N on a fingertip (0 +- 0.24 N on the palm) since the tare is the mean unloaded reading."""
    tactile_contact_threshold_palm_n: Annotated[float, Bounds(ge=0.0, le=100.0, unit="N")] = 1.2
    """Palm force estimate below which no contact (and no centroid) is reported [N], >= 0
    (ESTIMATE, as above)."""

    def __post_init__(self) -> None:
        check_fields(self)
        for name, n in (("arm_encoder_resolution_rad", robot.ARM_DOF_COUNT), ("hand_encoder_resolution_rad", robot.HAND_DOF_COUNT),
                        ("ft_bias", 6), ("ft_noise_sigma", 6), ("ft_range", 6), ("ft_resolution", 6)):  # fmt: skip
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}: expected length {n}, got {len(getattr(self, name))}")


@dataclass
class _WorldParam:
    """One per-world parameter: a view into a host mirror of a device array, and its rule."""

    host: np.ndarray  # float32 mirror of `device`, (world_count, ...)
    select: tuple  # index into host after the world axis
    device: object  # wp.array
    rule: str  # ">0", ">=0" or "finite"


class Sensors:
    """Batched sensor models; see the module docstring for the models and their units.

    Outputs (``wp.array``, float32, overwritten or held in place, bind once):

    * ``arm_q`` / ``arm_qd`` (world_count, 7) [rad, rad/s], ``arm_time`` (world_count,) [s]
    * ``hand_q`` / ``hand_qd`` (world_count, 8) [rad, rad/s], ``hand_time`` (world_count,) [s]
    * ``ft_wrench`` (world_count, 6) [N, N m] in the sensing frame, ``ft_time`` (world_count,) [s]
    * ``tactile_true_pressure`` (world_count, 4, 24) [N/cm^2]: noiseless, every step
    * ``tactile_pressure`` (world_count, 4, 24) [N/cm^2]: sampled reading (offset not removed),
      ``tactile_time`` (world_count,) [s]; ``tactile_tare`` (world_count, 4, 24) [N/cm^2]
    * ``tactile_force`` (world_count, 4) [N]: normal-force estimate per pad
    * ``tactile_centroid`` (world_count, 4) vec3 [m] world, ``tactile_centroid_pad`` vec3 [m] pad frame,
      ``tactile_contact`` (world_count, 4) int32, ``tactile_estimate_time`` (world_count, 4) [s]
    * ``sample_time`` / ``sample_count`` / ``due`` (world_count, 4): the clocks, columns ``CLOCK_*``;
      ``arm_time`` etc. are column views of ``sample_time``.

    A timestamp is the seam time of the step at which the sample was taken.
    """

    def __init__(self, cfg: SensorCfg, world_count: int, *, device=None, seed: int = 0):
        import warp as wp

        from wamhand_warp.model.tactile import bake_tactile_layout

        if not isinstance(cfg, SensorCfg):
            raise TypeError(f"cfg: expected SensorCfg, got {type(cfg).__name__}")
        if int(world_count) != world_count or world_count < 1:
            raise ValueError(f"world_count: expected an integer >= 1, got {world_count!r}")
        if int(seed) != seed or not 0 <= seed < 2**31:
            raise ValueError(f"seed: expected an integer in [0, 2**31), got {seed!r}")
        self.cfg = cfg
        self.world_count = w = int(world_count)
        self.seed = int(seed)
        #: Noise stream of each world (default its index). A sweep sets it to the variant id, so a
        #: variant draws the same noise alone or at any place in a batch.
        self.noise_key = wp.array(np.arange(world_count, dtype=np.int32), dtype=wp.int32, device=device)
        self._signals_time = None
        self.device = wp.get_device(device)
        self.layout = bake_tactile_layout(self.device)

        def z(shape, dtype=wp.float32):
            return wp.zeros(shape, dtype=dtype, device=self.device)

        # Clocks.
        self._next_time = z((w, CLOCK_COUNT), wp.float64)
        self._last_time = z((w, CLOCK_COUNT), wp.float64)
        self.sample_count = z((w, CLOCK_COUNT), wp.int32)
        self.due = z((w, CLOCK_COUNT), wp.int32)
        self.sample_time = z((w, CLOCK_COUNT))
        self._sample_dt = z((w, CLOCK_COUNT))
        self.arm_time = self.sample_time[:, CLOCK_ARM]
        self.hand_time = self.sample_time[:, CLOCK_HAND]
        self.ft_time = self.sample_time[:, CLOCK_FT]
        self.tactile_time = self.sample_time[:, CLOCK_TACTILE]
        # Outputs.
        na, nh = robot.ARM_DOF_COUNT, robot.HAND_DOF_COUNT
        self.arm_q, self.arm_qd, self._arm_qd_raw = z((w, na)), z((w, na)), z((w, na))
        self.hand_q, self.hand_qd, self._hand_qd_raw = z((w, nh)), z((w, nh)), z((w, nh))
        self.ft_wrench = z((w, 6))
        self.tactile_true_pressure = z((w, PAD_COUNT, CELL_COUNT))
        self.tactile_pressure = z((w, PAD_COUNT, CELL_COUNT))
        self.tactile_tare = z((w, PAD_COUNT, CELL_COUNT))
        self.tactile_pad_pose = z((w, PAD_COUNT), wp.transform)
        self.tactile_force = z((w, PAD_COUNT))
        self.tactile_centroid = z((w, PAD_COUNT), wp.vec3)
        self.tactile_centroid_pad = z((w, PAD_COUNT), wp.vec3)
        self.tactile_contact = z((w, PAD_COUNT), wp.int32)
        self.tactile_estimate_time = z((w, PAD_COUNT))

        # Per-world parameters: device arrays with float32 host mirrors; names are SensorCfg fields.
        def param(shape):
            host = np.zeros((w, *shape), dtype=np.float32)
            return host, wp.array(host, dtype=wp.float32, device=self.device)

        fingers = slice(PAD_FINGER1, PAD_THUMB + 1)  # the fingertip pads
        h_rate, self._clock_rate = param((CLOCK_COUNT,))
        h_arm_res, self._arm_resolution = param((na,))
        h_hand_res, self._hand_resolution = param((nh,))
        h_arm_sig, self._arm_noise = param(())
        h_hand_sig, self._hand_noise = param(())
        h_arm_cut, self._arm_cutoff = param(())
        h_hand_cut, self._hand_cutoff = param(())
        h_ft_bias, self._ft_bias = param((6,))
        h_ft_sig, self._ft_noise = param((6,))
        h_ft_range, self._ft_range = param((6,))
        h_ft_res, self._ft_resolution = param((6,))
        h_t_sig, self._tactile_noise = param(())
        h_t_off, self._tactile_offset = param((PAD_COUNT, CELL_COUNT))
        h_t_res, self._tactile_resolution = param(())
        h_t_range, self._tactile_range = param(())
        h_t_spread, self._tactile_spread = param((PAD_COUNT,))
        h_t_margin, self._tactile_margin = param(())
        h_t_thr, self._tactile_threshold = param((PAD_COUNT,))
        p = _WorldParam
        self._params: dict[str, _WorldParam] = {
            "arm_encoder_rate_hz": p(h_rate, (CLOCK_ARM,), self._clock_rate, ">0"),
            "hand_encoder_rate_hz": p(h_rate, (CLOCK_HAND,), self._clock_rate, ">0"),
            "ft_rate_hz": p(h_rate, (CLOCK_FT,), self._clock_rate, ">0"),
            "tactile_rate_hz": p(h_rate, (CLOCK_TACTILE,), self._clock_rate, ">0"),
            "arm_encoder_resolution_rad": p(h_arm_res, (), self._arm_resolution, ">0"),
            "hand_encoder_resolution_rad": p(h_hand_res, (), self._hand_resolution, ">0"),
            "arm_encoder_noise_sigma_rad": p(h_arm_sig, (), self._arm_noise, ">=0"),
            "hand_encoder_noise_sigma_rad": p(h_hand_sig, (), self._hand_noise, ">=0"),
            "arm_velocity_cutoff_rad_s": p(h_arm_cut, (), self._arm_cutoff, ">=0"),
            "hand_velocity_cutoff_rad_s": p(h_hand_cut, (), self._hand_cutoff, ">=0"),
            "ft_bias": p(h_ft_bias, (), self._ft_bias, "finite"),
            "ft_noise_sigma": p(h_ft_sig, (), self._ft_noise, ">=0"),
            "ft_range": p(h_ft_range, (), self._ft_range, ">0"),
            "ft_resolution": p(h_ft_res, (), self._ft_resolution, ">0"),
            "tactile_noise_sigma_n_cm2": p(h_t_sig, (), self._tactile_noise, ">=0"),
            "tactile_offset_n_cm2": p(h_t_off, (), self._tactile_offset, "finite"),
            "tactile_resolution_n_cm2": p(h_t_res, (), self._tactile_resolution, ">0"),
            "tactile_range_n_cm2": p(h_t_range, (), self._tactile_range, ">0"),
            "tactile_spread_sigma_finger_m": p(h_t_spread, (fingers,), self._tactile_spread, ">0"),
            "tactile_spread_sigma_palm_m": p(h_t_spread, (PAD_PALM,), self._tactile_spread, ">0"),
            "tactile_margin_m": p(h_t_margin, (), self._tactile_margin, ">=0"),
            "tactile_contact_threshold_finger_n": p(h_t_thr, (fingers,), self._tactile_threshold, ">=0"),
            "tactile_contact_threshold_palm_n": p(h_t_thr, (PAD_PALM,), self._tactile_threshold, ">=0"),
        }
        cfg_names = {f.name for f in fields(SensorCfg)}
        if set(self._params) != cfg_names:  # a new SensorCfg field must get a per-world array
            raise RuntimeError(f"Sensors: parameters {sorted(cfg_names ^ set(self._params))} not wired")
        for name in self._params:
            value = np.asarray(getattr(cfg, name), dtype=np.float64)
            per_world = np.broadcast_to(value, (w, *value.shape)) if value.ndim else np.full(w, value)
            self._write_param(name, per_world)
        # Zero-copy host views of the clock state (CPU only) for the launch-skipping test in step().
        # launch groups recorded per combination of due clocks, for the signals bound at the first step;
        # the host gate (earliest next sample per clock), recomputed after a tick
        self._bound_signals = None
        self._replays: dict = {}
        self._gate = None
        self._gate_tol = None
        self._due_dirty = True
        self._host_views = self.device.is_cpu
        if self._host_views:
            self._next_time_view = self._next_time.numpy()
            self._rate_view = self._clock_rate.numpy()
            self._count_view = self.sample_count.numpy()
            self._due_view = self.due.numpy()
        self.reset()

    # ----------------------------------------------------------------------------------------------
    # Parameters
    # ----------------------------------------------------------------------------------------------

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names accepted by :meth:`set_world_param` (the SensorCfg field names)."""
        return tuple(self._params)

    def get_world_param(self, name: str) -> np.ndarray:
        """Return a copy of the per-world values of ``name``, shape (world_count, ...)."""
        spec = self._lookup(name)
        return spec.host[(slice(None), *spec.select)].astype(np.float64)

    def set_world_param(self, name: str, values) -> None:
        """Set a per-world parameter (a SensorCfg field name) without recompiling.

        Args:
            name: a SensorCfg field, e.g. ``"tactile_rate_hz"`` or ``"ft_bias"``.
            values: shape (world_count,) (broadcast over the field's own axes), or
                (world_count, *field_shape), e.g. (world_count, 6) for ``ft_bias`` or
                (world_count, 4, 24) for ``tactile_offset_n_cm2``.

        Raises:
            ValueError: unknown name, wrong shape, or a value that breaks the field's bound.
        """
        self._write_param(name, values)

    def _lookup(self, name: str) -> _WorldParam:
        spec = self._params.get(name)
        if spec is None:
            raise ValueError(f"name: expected one of {sorted(self._params)}, got {name!r}")
        return spec

    def _write_param(self, name: str, values) -> None:
        spec = self._lookup(name)
        w = self.world_count
        view = spec.host[(slice(None), *spec.select)]
        v = np.asarray(values, dtype=np.float64)
        if v.shape == (w,) and view.ndim > 1:
            v = v.reshape((w,) + (1,) * (view.ndim - 1))
        elif v.shape != view.shape:
            allowed = f"({w},)" if view.ndim == 1 else f"({w},) or {view.shape}"
            raise ValueError(f"{name}: expected shape {allowed}, got {v.shape}")
        bad = ~np.isfinite(v)
        if spec.rule == ">0":
            bad |= ~(v > 0.0)
        elif spec.rule == ">=0":
            bad |= ~(v >= 0.0)
        if bad.any():
            expected = {">0": "> 0", ">=0": ">= 0", "finite": "finite"}[spec.rule]
            raise ValueError(f"{name}: expected {expected}, got {float(v[np.nonzero(bad)][0])!r}")
        view[...] = v
        spec.device.assign(spec.host)
        self._gate = None
        self._gate_tol = None

    # ----------------------------------------------------------------------------------------------
    # Runtime
    # ----------------------------------------------------------------------------------------------

    def set_noise_keys(self, keys) -> None:
        """Set the noise stream of each world, (world_count,) non-negative integers."""
        keys = np.asarray(keys)
        if keys.shape != (self.world_count,) or not np.issubdtype(keys.dtype, np.integer) or np.any(keys < 0):
            raise ValueError(f"noise keys: expected {self.world_count} integers >= 0, got {keys.tolist()!r}")
        self.noise_key.assign(keys.astype(np.int32))

    def reset(self) -> None:
        """Re-arm every clock (the next step samples at once), clear held outputs, tare to the offsets."""

        for a in (
            self._next_time, self._last_time, self.sample_count, self.due, self.sample_time, self._sample_dt,
            self.arm_q, self.arm_qd, self._arm_qd_raw, self.hand_q, self.hand_qd, self._hand_qd_raw,
            self.ft_wrench, self.tactile_true_pressure, self.tactile_pressure, self.tactile_pad_pose,
            self.tactile_force, self.tactile_centroid, self.tactile_centroid_pad, self.tactile_contact,
            self.tactile_estimate_time,
        ):  # fmt: skip
            a.zero_()
        self._gate = None
        self._due_dirty = True
        # The puck tares at start-up on unloaded pads: the tare is the mean unloaded reading.
        self.tare()

    def unloaded_reading_mean(self) -> np.ndarray:
        """Mean reading of an unloaded cell [N/cm^2], (world_count, 4, 24): ``E[clip(offset + n, 0, full)]``.

        The mean of many unloaded samples, as drivers take it (RCPRG: the first 40 samples). With the
        reading clipped at 0 it exceeds the offset by up to ``sigma / sqrt(2 pi)`` (0.02 N/cm^2 at the
        default noise and zero offset), the bias a tare to the offset itself leaves in the estimate.
        """
        mu = self._tactile_offset.numpy().astype(np.float64)
        sigma = np.broadcast_to(self._tactile_noise.numpy().astype(np.float64).reshape(-1, 1, 1), mu.shape)
        top = np.broadcast_to(self._tactile_range.numpy().astype(np.float64).reshape(-1, 1, 1), mu.shape)
        erf = np.vectorize(math.erf)

        def clipped_mean(lo_z, hi_z, m, s):  # E[clip(X, lo, hi)] for X ~ N(m, s), bounds given as z-scores
            cdf = lambda z: 0.5 * (1.0 + erf(z / math.sqrt(2.0)))  # noqa: E731
            pdf = lambda z: np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)  # noqa: E731
            inside = m * (cdf(hi_z) - cdf(lo_z)) + s * (pdf(lo_z) - pdf(hi_z))
            return inside + (m + s * hi_z) * (1.0 - cdf(hi_z))  # lo = 0 contributes 0 * cdf(lo_z)

        out = np.clip(mu, 0.0, top)
        noisy = sigma > 0
        if np.any(noisy):
            s = np.where(noisy, sigma, 1.0)
            mean = clipped_mean((0.0 - mu) / s, (top - mu) / s, mu, s)
            out = np.where(noisy, mean, out)
        return out

    def tare(self, from_reading: bool = False) -> None:
        """Tare the tactile pads (unloaded): to the mean unloaded reading, or to the current held reading."""
        import warp as wp

        if from_reading:
            wp.copy(self.tactile_tare, self.tactile_pressure)
        else:
            self.tactile_tare.assign(self.unloaded_reading_mean().astype(np.float32))

    def step(self, signals: EngineSignals, time_hint: float | None = None) -> None:
        """Sample every sensor that is due at ``signals.time``; no allocation, no host sync.

        Each group of launches (clock tick, tactile, F/T, arm and hand encoders) runs eagerly the first
        time and is then replayed from its recorded launches while the same ``signals`` are passed.
        On the CPU a group whose clock cannot be due in any world is skipped (host-side test on
        zero-copy views, recomputed only after a tick; ``time_hint``, the loop's time of this step, saves
        reading the signals' clock); the kernels still decide per world."""
        if signals is not self._bound_signals:
            if signals.world_count != self.world_count:
                raise ValueError(f"signals.world_count: expected {self.world_count}, got {signals.world_count}")
            if signals.time.device != self.device:
                raise ValueError(f"signals device: expected {self.device}, got {signals.time.device}")
            self._bound_signals = signals
            self._replays = {}
            self._gate = None
        may = self._clocks_that_may_be_due(signals, time_hint)
        if not any(may):
            if self._due_dirty:
                self.due.zero_() if not self._host_views else self._due_view.fill(0)
                self._due_dirty = False
            return
        groups = ["tick"]
        for clock, name in ((CLOCK_TACTILE, "tactile"), (CLOCK_FT, "ft"), (CLOCK_ARM, "arm"), (CLOCK_HAND, "hand")):
            if may[clock]:
                groups.append(name)
        self._run_groups(tuple(groups), signals)
        self._due_dirty = True
        self._gate = None  # a clock ticked somewhere: recompute the host gate next step

    def _run_groups(self, groups: tuple, signals: EngineSignals) -> None:
        """Run these launch groups: one graph per combination that occurs (a handful: the clocks' rates
        repeat in a fixed pattern), captured at its first use."""
        from wamhand_warp.runtime.capture import capturing

        replay = self._replays.get(groups)
        if replay is not None:
            replay()
            return
        with capturing(self.device) as rec:
            for group in groups:
                self._launch_group(group, signals)
        self._replays[groups] = rec

    def _launch_group(self, group: str, signals: EngineSignals) -> None:
        import warp as wp

        from wamhand_warp.kernels import sensors as k

        w, dev, lay = self.world_count, self.device, self.layout
        if group == "tick":
            wp.launch(
                k.tick_sensor_clocks_kernel,
                dim=(w, CLOCK_COUNT),
                inputs=[signals.time, self._next_time, self._last_time, self.sample_count, self._clock_rate],
                outputs=[self.due, self.sample_time, self._sample_dt],
                device=dev,
            )
        elif group == "tactile":
            wp.launch(
                k.synthesize_pad_pressure_kernel,
                dim=(w, PAD_COUNT),
                inputs=[
                    lay.cell_pos, lay.cell_area_cm2, lay.pad_lo, lay.pad_hi,
                    signals.contact_count, signals.contact_pad, signals.contact_point, signals.contact_force_n,
                    signals.pad_pose, self._tactile_spread, self._tactile_margin,
                ],  # fmt: skip
                outputs=[self.tactile_true_pressure],
                device=dev,
            )
            self._sample_tactile(signals)
        elif group == "ft":
            wp.launch(
                k.sample_wrist_wrench_kernel,
                dim=w,
                inputs=[
                    self.due, self.sample_count, signals.wrist_wrench, signals.sensor_pose,
                    self._ft_bias, self._ft_noise, self._ft_resolution, self._ft_range, self.noise_key, self.seed,
                    CLOCK_FT,
                ],  # fmt: skip
                outputs=[self.ft_wrench],
                device=dev,
            )
        else:
            if group == "arm":
                clock, q_true, res, sigma, cutoff, q, qd_raw, qd = (
                    CLOCK_ARM, signals.arm_q, self._arm_resolution, self._arm_noise, self._arm_cutoff,
                    self.arm_q, self._arm_qd_raw, self.arm_qd)  # fmt: skip
            else:
                clock, q_true, res, sigma, cutoff, q, qd_raw, qd = (
                    CLOCK_HAND, signals.hand_q, self._hand_resolution, self._hand_noise, self._hand_cutoff,
                    self.hand_q, self._hand_qd_raw, self.hand_qd)  # fmt: skip
            wp.launch(
                k.sample_joint_encoders_kernel,
                dim=q.shape,
                inputs=[
                    self.due, self.sample_count, self._sample_dt, q_true,
                    res, sigma, cutoff, self.noise_key, self.seed, clock,
                ],  # fmt: skip
                outputs=[q, qd_raw, qd],
                device=dev,
            )


    def _clocks_that_may_be_due(self, signals: EngineSignals, time_hint: float | None = None) -> list[bool]:
        """Per clock: could any world sample at this step? A conservative host-side test on the CPU
        (zero-copy views of the clock state; the earliest next sample time is recomputed only after a
        tick), used only to skip launches that would do nothing; the kernels still decide per world.
        On other devices every clock is launched (no host sync)."""
        if not self._host_views:
            return [True] * CLOCK_COUNT
        if self._gate is None:
            if self._gate_tol is None:
                self._gate_tol = 0.02 / np.maximum(self._rate_view.min(axis=0), 1e-9)
            if self._count_view.min() == 0:  # a clock that never sampled is due at once
                first = (self._count_view == 0).any(axis=0)
                self._gate = [(-np.inf if first[c] else float(self._next_time_view[:, c].min() - self._gate_tol[c]))
                              for c in range(CLOCK_COUNT)]  # fmt: skip
            else:
                self._gate = (self._next_time_view.min(axis=0) - self._gate_tol).tolist()
        t = float(self._time_view(signals).max()) if time_hint is None else time_hint + 1e-6
        g = self._gate
        return [t >= g[0], t >= g[1], t >= g[2], t >= g[3]]

    def _time_view(self, signals: EngineSignals):
        if self._signals_time is not signals.time:
            self._signals_time = signals.time
            self._signals_time_view = signals.time.numpy()
        return self._signals_time_view

    def _sample_tactile(self, signals: EngineSignals) -> None:
        import warp as wp

        from wamhand_warp.kernels import sensors as k

        w, dev, lay = self.world_count, self.device, self.layout
        wp.launch(
            k.sample_pad_pressure_kernel,
            dim=(w, PAD_COUNT),
            inputs=[
                self.due, self.sample_count, self.tactile_true_pressure, signals.pad_pose,
                self._tactile_offset, self._tactile_noise, self._tactile_resolution, self._tactile_range,
                self.noise_key, self.seed, CLOCK_TACTILE,
            ],  # fmt: skip
            outputs=[self.tactile_pressure, self.tactile_pad_pose],
            device=dev,
        )
        wp.launch(
            k.integrate_pad_pressure_kernel,
            dim=(w, PAD_COUNT),
            inputs=[
                lay.cell_pos, lay.cell_area_cm2, self.tactile_pressure, self.tactile_tare,
                self.tactile_pad_pose, self.sample_time, self._tactile_threshold, CLOCK_TACTILE,
            ],  # fmt: skip
            outputs=[
                self.tactile_force, self.tactile_centroid_pad, self.tactile_centroid, self.tactile_contact,
                self.tactile_estimate_time,
            ],  # fmt: skip
            device=dev,
        )


__all__ = [
    "ARM_DRIVE_RATIO",
    "ARM_ENCODER_RESOLUTION",
    "CLOCK_ARM",
    "CLOCK_COUNT",
    "CLOCK_FT",
    "CLOCK_HAND",
    "CLOCK_TACTILE",
    "HAND_DRIVE_RATIO",
    "HAND_ENCODER_RESOLUTION",
    "SensorCfg",
    "Sensors",
    "TACTILE_FULL_SCALE",
    "TACTILE_RESOLUTION",
]
