"""The desired (offline) wrist trajectory the controller tracks: per-world arrays, overwritten in place."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from wamhand_warp.spatial import matrix_to_quat


@dataclass
class DesiredWrist:
    """Desired (offline) wrist trajectory of W per world, world frame; overwrite in place to move it.

    Attributes:
        p_d: (world_count,) vec3 [m]; q_d: (world_count,) quat (x, y, z, w);
        v_d: (world_count, 6) [m/s; rad/s]; a_d: (world_count, 6) [m/s^2; rad/s^2].
    """

    p_d: wp.array
    q_d: wp.array
    v_d: wp.array
    a_d: wp.array

    @classmethod
    def hold(cls, world_count: int, pose, device=None) -> "DesiredWrist":
        """A constant pose hold: ``pose`` a (4, 4) homogeneous matrix or (7,) [p, quat xyzw] (all worlds),
        or (world_count, 4, 4) / (world_count, 7) per world; zero twist and acceleration."""
        a = np.asarray(pose, dtype=np.float64)
        if a.shape in ((4, 4), (7,)):
            a = np.broadcast_to(a, (world_count, *a.shape))
        if a.shape == (world_count, 4, 4):
            p = a[:, :3, 3]
            q = matrix_to_quat(a[:, :3, :3])
        elif a.shape == (world_count, 7):
            p, q = a[:, :3], a[:, 3:] / np.linalg.norm(a[:, 3:], axis=1, keepdims=True)
        else:
            raise ValueError(f"pose: expected (4, 4), (7,), ({world_count}, 4, 4) or ({world_count}, 7), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("pose: expected finite values")
        d = wp.get_device(device)
        return cls(
            p_d=wp.array(p.astype(np.float32), dtype=wp.vec3, device=d),
            q_d=wp.array(q.astype(np.float32), dtype=wp.quat, device=d),
            v_d=wp.zeros((world_count, 6), dtype=wp.float32, device=d),
            a_d=wp.zeros((world_count, 6), dtype=wp.float32, device=d),
        )
