"""Tactile pad layout of the BarrettHand BH8-280: 4 pads x 24 cells (NumPy float64 source tables).

Pads are indexed by the ``PAD_*`` ids of :mod:`wamhand_warp.engines.signals` (finger 1, finger 2, thumb,
palm); cell ``i`` of a pad is entry ``i`` of each table. Geometry is RCPRG's measurement as
transcribed in ``shared/robot/wam_barretthand_facts.md`` sections 3.2 and 3.3.

Frames
------
* Fingertip pads (ids 0, 1, 2): the finger's outer-link frame 3 (origin on the outer-joint axis,
  x along the link towards the tip, z along the joint axis). The pad lies on the **+y** side, the
  side that faces the object as the finger closes, so RCPRG's y (measured on -y) is negated:
  centres at y = +9.50 ... +2.13 mm. Cell ``i`` is in row ``i // 3`` (0 = proximal ... 7 = tip) and
  column ``i % 3`` at z = +5.2, 0, -5.2 mm. The surface tilts from the x axis by the listed angle
  as it wraps round the tip; the outward normal is ``(sin(tilt), cos(tilt), 0)`` (+y on the flat
  part, turning towards +x at the tip) and the in-surface tangent along the link is
  ``(cos(tilt), -sin(tilt), 0)``. Cell area = length along the surface x 4.7 mm width.
* Palm pad (id 3): the hand base frame W; cells in the plane z = ``robot.PALM_SURFACE_Z`` in rows of
  5, 7, 7, 5 (index order of facts 3.3), each 10.0 mm (x) x 9.7 mm (y) = 97 mm^2, normal +z.

"On the pad"
------------
``PAD_LO`` / ``PAD_HI`` bound each pad's active area: the axis-aligned box, in the pad frame, of
all cell corners. The sensor model counts a contact when its distance outside this box is within a
margin (see :class:`wamhand_warp.devices.sensors.SensorCfg`). The box is a conservative stand-in for the
curved fingertip surface: contacts are always reported on the hand surface, so a point inside the
box is on (or just under) the pad, while the back and the sides of the link lie outside it.

Units: metres and m^2 here; the sensor model works in N/cm^2 (1 N/cm^2 = 1e4 Pa), so
:func:`bake_tactile_layout` also bakes the areas in cm^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wamhand_warp.model import robot
from wamhand_warp.model.names import PAD_COUNT, PAD_PALM

#: Cells per pad (fingertip 8 x 3, palm 5-7-7-5).
CELL_COUNT = 24
#: Fingertip pad rows (facts 3.2, RCPRG): centre x [mm], centre y [mm] (already on +y),
#: cell length along the surface [mm], surface tilt from the x axis [deg].
FINGER_ROWS_MM_DEG = np.array(
    [
        [22.25, 9.50, 5.50, 0.0],
        [28.25, 9.50, 5.50, 0.0],
        [34.25, 9.41, 5.50, 1.8],
        [40.23, 9.06, 5.50, 5.0],
        [46.19, 8.36, 5.50, 8.3],
        [51.08, 7.19, 2.98, 24.3],
        [53.81, 5.14, 2.98, 49.4],
        [55.42, 2.13, 2.98, 74.5],
    ]
)
#: Fingertip column z [mm] for column 0, 1, 2 and the cell width along z [mm].
FINGER_COLUMN_Z_MM = np.array([5.2, 0.0, -5.2])
FINGER_CELL_WIDTH_MM = 4.7
#: Palm rows (facts 3.3): (y [mm], x centres [mm]) in cell-index order.
PALM_ROWS_MM = (
    (15.9, (22.0, 11.0, 0.0, -11.0, -22.0)),
    (5.3, (33.0, 22.0, 11.0, 0.0, -11.0, -22.0, -33.0)),
    (-5.3, (33.0, 22.0, 11.0, 0.0, -11.0, -22.0, -33.0)),
    (-15.9, (22.0, 11.0, 0.0, -11.0, -22.0)),
)
#: Palm cell size [mm] along x and y.
PALM_CELL_SIZE_MM = (10.0, 9.7)


def _finger_pad() -> tuple[np.ndarray, ...]:
    """Return (pos, normal, tangent, size) of one fingertip pad in its frame 3 [m]."""
    pos = np.zeros((CELL_COUNT, 3))
    normal = np.zeros((CELL_COUNT, 3))
    tangent = np.zeros((CELL_COUNT, 3))
    size = np.zeros((CELL_COUNT, 2))
    for i in range(CELL_COUNT):
        x, y, length, tilt_deg = FINGER_ROWS_MM_DEG[i // 3]
        tilt = math.radians(tilt_deg)
        pos[i] = np.array([x, y, FINGER_COLUMN_Z_MM[i % 3]]) * 1e-3
        normal[i] = (math.sin(tilt), math.cos(tilt), 0.0)
        tangent[i] = (math.cos(tilt), -math.sin(tilt), 0.0)
        size[i] = (length * 1e-3, FINGER_CELL_WIDTH_MM * 1e-3)
    return pos, normal, tangent, size


def _palm_pad() -> tuple[np.ndarray, ...]:
    """Return (pos, normal, tangent, size) of the palm pad in the hand base frame W [m]."""
    pos = np.zeros((CELL_COUNT, 3))
    i = 0
    for y, xs in PALM_ROWS_MM:
        for x in xs:
            pos[i] = (x * 1e-3, y * 1e-3, robot.PALM_SURFACE_Z)
            i += 1
    normal = np.tile([0.0, 0.0, 1.0], (CELL_COUNT, 1))
    tangent = np.tile([1.0, 0.0, 0.0], (CELL_COUNT, 1))
    size = np.tile(np.array(PALM_CELL_SIZE_MM) * 1e-3, (CELL_COUNT, 1))
    return pos, normal, tangent, size


def _build() -> tuple[np.ndarray, ...]:
    pads = [_finger_pad(), _finger_pad(), _finger_pad()]
    pads.insert(PAD_PALM, _palm_pad())
    pos, normal, tangent, size = (np.stack([p[k] for p in pads]) for k in range(4))
    area = size[..., 0] * size[..., 1]
    # Cell corners: centre +- half length along the tangent +- half width along normal x tangent.
    binormal = np.cross(normal, tangent)
    corners = np.stack(
        [
            pos + sl * 0.5 * size[..., 0:1] * tangent + sw * 0.5 * size[..., 1:2] * binormal
            for sl in (-1.0, 1.0)
            for sw in (-1.0, 1.0)
        ],
        axis=2,
    )  # (PAD_COUNT, CELL_COUNT, 4, 3)
    lo = corners.reshape(PAD_COUNT, -1, 3).min(axis=1)
    hi = corners.reshape(PAD_COUNT, -1, 3).max(axis=1)
    return pos, normal, tangent, size, area, lo, hi


#: Cell centres in the pad frame [m], (PAD_COUNT, CELL_COUNT, 3).
#: Outward unit surface normal of each cell in the pad frame, (PAD_COUNT, CELL_COUNT, 3).
#: In-surface unit tangent (cell length direction) in the pad frame, (PAD_COUNT, CELL_COUNT, 3).
#: Cell (length along the tangent, width across it) [m], (PAD_COUNT, CELL_COUNT, 2).
#: Cell area [m^2], (PAD_COUNT, CELL_COUNT).
#: Active-area box of each pad in its frame, lower and upper corner [m], (PAD_COUNT, 3).
CELL_POS, CELL_NORMAL, CELL_TANGENT, CELL_SIZE, CELL_AREA, PAD_LO, PAD_HI = _build()
for _a in (CELL_POS, CELL_NORMAL, CELL_TANGENT, CELL_SIZE, CELL_AREA, PAD_LO, PAD_HI):
    _a.setflags(write=False)
del _a

#: Total active area per pad [m^2] (fingertip 513.8 mm^2, palm 2328 mm^2).
PAD_AREA = CELL_AREA.sum(axis=1)
PAD_AREA.setflags(write=False)


@dataclass(frozen=True)
class TactileLayoutArrays:
    """The layout baked onto a device (float32). Tables for the sensor kernels, never written."""

    cell_pos: object  # wp.array2d[wp.vec3] (PAD_COUNT, CELL_COUNT) [m], pad frame
    cell_normal: object  # wp.array2d[wp.vec3] (PAD_COUNT, CELL_COUNT), pad frame
    cell_area_cm2: object  # wp.array2d[wp.float32] (PAD_COUNT, CELL_COUNT) [cm^2]
    pad_lo: object  # wp.array[wp.vec3] (PAD_COUNT,) [m], pad frame
    pad_hi: object  # wp.array[wp.vec3] (PAD_COUNT,) [m], pad frame


def bake_tactile_layout(device) -> TactileLayoutArrays:
    """Return the layout tables as Warp arrays on ``device`` (areas converted to cm^2)."""
    import warp as wp

    return TactileLayoutArrays(
        cell_pos=wp.array(CELL_POS.astype(np.float32), dtype=wp.vec3, device=device),
        cell_normal=wp.array(CELL_NORMAL.astype(np.float32), dtype=wp.vec3, device=device),
        cell_area_cm2=wp.array((CELL_AREA * 1e4).astype(np.float32), dtype=wp.float32, device=device),
        pad_lo=wp.array(PAD_LO.astype(np.float32), dtype=wp.vec3, device=device),
        pad_hi=wp.array(PAD_HI.astype(np.float32), dtype=wp.vec3, device=device),
    )


__all__ = [
    "CELL_AREA",
    "CELL_COUNT",
    "CELL_NORMAL",
    "CELL_POS",
    "CELL_SIZE",
    "CELL_TANGENT",
    "PAD_AREA",
    "PAD_HI",
    "PAD_LO",
    "TactileLayoutArrays",
    "bake_tactile_layout",
]
