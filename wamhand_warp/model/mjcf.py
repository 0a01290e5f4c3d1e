"""Generate the project's MJCF from the published numbers in :mod:`wamhand_warp.model.robot`.

``python -m wamhand_warp.model.mjcf`` rewrites ``assets/wam7_bh280.xml``; ``tests/test_assets.py`` fails if the
committed file differs from what this module generates, so the robot tables stay the one source.

Body frames. WAM link body i carries DH frame i-1 rotated by q_i (the joint is about its z axis); the
fixed part of DH row i, ``Tz(d_i) Tx(a_i) Rx(alpha_i)``, places body i+1. Link inertials (given in DH
frame i) are moved into the body frame. Finger bodies are Barrett's modified-DH frames 1, 2, 3.

Collision filtering (MuJoCo contype / conaffinity bits): hand geoms (bit 1) touch only the object;
the object (bit 2) touches the hand, the table and the floor; the arm (bit 8) touches only the table
and the floor (bit 4). Self-contacts of the robot are never generated; parent/child pairs would be
filtered by MuJoCo anyway and the fingers cannot reach the arm.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wamhand_warp.model import contact_model

from wamhand_warp.model import robot

HAND_BITS = (1, 2)  # contype, conaffinity
ARM_BITS = (8, 4)
OBJECT_BITS = (2, 1 | 4)
ENV_BITS = (4, 2 | 8)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in np.atleast_1d(values))


def _quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z) with w >= 0."""
    m = rot
    tr = np.trace(m)
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        if i == 0:
            s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
            q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif i == 1:
            s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
            q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
            q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _inertia_matrix(six: np.ndarray) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _inertial(mass: float, com: np.ndarray, six: np.ndarray, rot: np.ndarray | None = None, offset=None) -> str:
    """An <inertial> for a body whose inertial frame is ``(rot, offset)`` in the body frame."""
    rot = np.eye(3) if rot is None else rot
    offset = np.zeros(3) if offset is None else np.asarray(offset)
    pos = offset + rot @ com
    inertia = rot @ _inertia_matrix(six) @ rot.T
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    return f'<inertial pos="{_fmt(pos)}" mass="{mass:.10g}" fullinertia="{_fmt(full)}"/>'


def _dh_fixed(i: int) -> np.ndarray:
    a, alpha, d = robot.WAM_DH[i]
    return robot.transform(np.eye(3), [0, 0, d]) @ robot.transform(np.eye(3), [a, 0, 0]) @ robot.transform(
        robot.rot_x(alpha), [0, 0, 0]
    )


def _body_open(name: str, t: np.ndarray, indent: str) -> str:
    return f'{indent}<body name="{name}" pos="{_fmt(t[:3, 3])}" quat="{_fmt(_quat_wxyz(t[:3, :3]))}">'


def _capsule_between(p0, p1, radius: float, bits, name: str, rgba: str = "0.75 0.75 0.78 1") -> str:
    return (
        f'<geom name="{name}" type="capsule" fromto="{_fmt(p0)} {_fmt(p1)}" size="{radius:.6g}" '
        f'contype="{bits[0]}" conaffinity="{bits[1]}" rgba="{rgba}"/>'
    )


# Arm collision capsules per link body (in the body frame, i.e. DH frame i-1 rotated by q_i): the
# segment of the link and its radius, sized to the WAM's published envelope (upper arm 0.55 m long,
# forearm 0.30 m, ~0.09 m diameter tubes).
def _arm_link_geoms(i: int) -> list[str]:
    a, alpha, d = robot.WAM_DH[i]
    name = f"wam_link{i + 1}_col"
    if i == 0:
        return [_capsule_between([0, 0, -0.15], [0, 0, 0.05], 0.08, ARM_BITS, name)]
    if i == 1:
        return [_capsule_between([0, 0, 0], [0, 0, 0.001], 0.07, ARM_BITS, name)]
    if i == 2:  # upper arm: from the shoulder to the elbow along z (d3 = 0.55), then the a3 offset
        return [_capsule_between([0, 0, 0.05], [0, 0, d - 0.05], 0.045, ARM_BITS, name)]
    if i == 3:  # elbow housing
        return [_capsule_between([0, 0, -0.03], [0, 0, 0.03], 0.045, ARM_BITS, name)]
    if i == 4:  # forearm (d5 = 0.30)
        return [_capsule_between([0, 0, 0.04], [0, 0, d - 0.06], 0.04, ARM_BITS, name)]
    if i == 5:
        return [_capsule_between([0, 0, -0.02], [0, 0, 0.02], 0.035, ARM_BITS, name)]
    return [_capsule_between([0, 0, 0.0], [0, 0, d], 0.03, ARM_BITS, name)]


def _finger_xml(finger: int, indent: str) -> list[str]:
    """Knuckle (fingers 1, 2 only), inner and outer link bodies of one finger, in the palm frame W."""
    k = finger + 1
    r, j = robot.HAND_R[finger], robot.HAND_J[finger]
    lines: list[str] = []
    ind = indent
    inner_fixed = robot.transform(robot.rot_x(math.pi / 2), [0, 0, 0]) @ robot.transform(
        np.eye(3), [robot.HAND_A1, 0, 0]
    ) @ robot.transform(robot.rot_z(robot.HAND_PHI2), [0, 0, 0])
    closers = 0
    if finger < 2:
        t1 = robot.transform(robot.rot_z(-j * math.pi / 2), [r * robot.HAND_AW, 0, robot.HAND_DW])
        lines.append(_body_open(f"bh_f{k}_knuckle", t1, ind))
        ind += "  "
        lines.append(ind + _inertial(robot.KNUCKLE_MASS, robot.KNUCKLE_COM, robot.KNUCKLE_INERTIA))
        lines.append(
            f'{ind}<joint name="f{k}_spread" type="hinge" axis="0 0 {r:g}" range="{_fmt(robot.SPREAD_RANGE)}" '
            f'armature="{robot.HAND_ARMATURE:.6g}" damping="0.05"/>'
        )
        lines.append(
            ind + _capsule_between([0.005, 0, -0.012], [0.045, 0, -0.012], 0.012, HAND_BITS, f"f{k}_knuckle_col")
        )
        closers += 1
        t_inner = inner_fixed
    else:
        t_inner = robot.transform(robot.rot_z(-j * math.pi / 2), [0, 0, robot.HAND_DW]) @ inner_fixed
    lines.append(_body_open(f"bh_f{k}_inner", t_inner, ind))
    ind += "  "
    lines.append(ind + _inertial(robot.INNER_MASS, robot.INNER_COM, robot.INNER_INERTIA))
    lines.append(
        f'{ind}<joint name="f{k}_inner" type="hinge" axis="0 0 1" range="{_fmt(robot.INNER_RANGE)}" '
        f'armature="{robot.HAND_ARMATURE:.6g}" damping="0.02"/>'
    )
    lines.append(ind + _capsule_between([0.01, 0, 0], [robot.HAND_A2 - 0.01, 0, 0], 0.011, HAND_BITS, f"f{k}_inner_col"))
    t_outer = robot.transform(robot.rot_z(robot.HAND_PHI3), [robot.HAND_A2, 0, 0])
    lines.append(_body_open(f"bh_f{k}_outer", t_outer, ind))
    ind += "  "
    lines.append(ind + _inertial(robot.OUTER_MASS, robot.OUTER_COM, robot.OUTER_INERTIA))
    lines.append(
        f'{ind}<joint name="f{k}_outer" type="hinge" axis="0 0 1" range="{_fmt(robot.OUTER_RANGE)}" '
        f'armature="{robot.HAND_ARMATURE / 9:.6g}" damping="0.01"/>'
    )
    # Outer link: a capsule whose surface on the +y side is the tactile pad plane (y = D3 = 9.5 mm),
    # running from the first pad row (x = 19.5 mm) to the rounded tip (~56 mm).
    rad = 0.008
    y_axis = robot.HAND_D3 - rad
    pad = _capsule_between([0.02, y_axis, 0], [0.048, y_axis, 0], rad, HAND_BITS, f"f{k}_pad_col", "0.25 0.25 0.28 1")
    # Soft-finger contact of the rubber pad (wamhand_warp.model.contact_model): condim 4, torsional friction, skin compliance.
    lines.append(ind + pad.replace("/>", f" {contact_model.pad_geom_attrs()}/>"))
    lines.append(ind + _capsule_between([0.004, -0.002, 0], [0.02, 0.0, 0], 0.009, HAND_BITS, f"f{k}_outer_col"))
    lines.append(f'{ind}<site name="f{k}_pad" pos="0 0 0" size="0.002"/>')
    lines.append(f'{ind}<site name="f{k}_tip" pos="{_fmt([robot.HAND_A3, robot.HAND_D3, 0])}" size="0.002"/>')
    for _ in range(2 + closers):
        ind = ind[:-2]
        lines.append(f"{ind}</body>")
    return lines


def robot_mjcf(torqueswitch: str = "equality") -> str:
    """Return the MJCF of the WAM 7-DOF + F/T sensor + BH8-280 (fixed base at the origin = DH frame 0).

    Args:
        torqueswitch: "equality" (the committed asset): outer = inner / 3 by a joint equality, no
            breakaway; "servo": no equality, the joint servos apply the TorqueSwitch law of
            ``wamhand_warp.kernels.torqueswitch`` (breakaway) and drive the outer joints themselves.
    """
    if torqueswitch not in ("equality", "servo"):
        raise ValueError(f"torqueswitch: expected 'equality' or 'servo', got {torqueswitch!r}")
    out = [
        '<mujoco model="wam7_bh280">',
        "  <!-- Generated by wamhand_warp.model.mjcf from wamhand_warp.model.robot; do not edit by hand. -->",
        '  <compiler angle="radian" autolimits="true"/>',
        "  <!-- Robot geoms have low sliding friction and none about the normal: MuJoCo takes the max of a pair, so the",
        "       object's (per-world) sliding value rules; only the pads (condim 4) resist twist. -->",
        f'  <default><geom friction="{contact_model.ROBOT_SLIDING:g} 0 0"/></default>',
        "  <worldbody>",
        '    <body name="wam_base" pos="0 0 0">',
        '      <inertial pos="0 0 -0.2" mass="9.97" diaginertia="0.11 0.18 0.12"/>',
        f'      <geom name="wam_base_col" type="cylinder" pos="0 0 -0.2" size="0.1 0.14" contype="{ARM_BITS[0]}" '
        f'conaffinity="{ARM_BITS[1]}" rgba="0.6 0.6 0.62 1"/>',
    ]
    indent = "      "
    t_parent = np.eye(4)
    for i in range(robot.ARM_DOF_COUNT):
        out.append(_body_open(f"wam_link{i + 1}", t_parent, indent))
        indent += "  "
        fixed = _dh_fixed(i)
        out.append(indent + _inertial(robot.WAM_LINK_MASS[i], robot.WAM_LINK_COM[i], robot.WAM_LINK_INERTIA[i], fixed[:3, :3], fixed[:3, 3]))
        out.append(
            f'{indent}<joint name="wam_j{i + 1}" type="hinge" axis="0 0 1" '
            f'range="{_fmt([robot.WAM_JOINT_LOWER[i], robot.WAM_JOINT_UPPER[i]])}" '
            f'armature="{robot.WAM_ARMATURE[i]:.6g}" damping="{robot.WAM_JOINT_DAMPING[i]:.6g}"/>'
        )
        out.extend(indent + g for g in _arm_link_geoms(i))
        t_parent = fixed
    # Tool plate = DH frame 7 = t_parent of the last row. F/T sensor disc, then the hand base W.
    out.append(_body_open("ft_sensor", t_parent, indent))
    indent += "  "
    out.append(indent + _inertial(robot.FT_MASS, robot.FT_COM, robot.FT_INERTIA))
    out.append(
        f'{indent}<geom name="ft_sensor_col" type="cylinder" pos="0 0 {robot.FT_THICKNESS / 2:.6g}" '
        f'size="{robot.FT_RADIUS:.6g} {robot.FT_THICKNESS / 2:.6g}" contype="{ARM_BITS[0]}" conaffinity="{ARM_BITS[1]}" rgba="0.3 0.3 0.3 1"/>'
    )
    out.append(f'{indent}<site name="tool_plate" pos="0 0 0" size="0.003"/>')
    out.append(_body_open("bh_palm", robot.hand_base_in_tool_plate(), indent))
    indent += "  "
    out.append(indent + _inertial(robot.PALM_MASS, robot.PALM_COM, robot.PALM_INERTIA))
    out.append(f'{indent}<site name="ft_frame" pos="0 0 0" size="0.003"/>')
    # Palm: a cylinder body (89 mm diameter) up to the palm surface, pad plane at PALM_SURFACE_Z.
    out.append(
        f'{indent}<geom name="palm_col" type="cylinder" pos="0 0 {robot.PALM_SURFACE_Z / 2:.6g}" '
        f'size="0.0445 {robot.PALM_SURFACE_Z / 2:.6g}" contype="{HAND_BITS[0]}" conaffinity="{HAND_BITS[1]}" rgba="0.2 0.2 0.22 1"/>'
    )
    for finger in range(robot.FINGER_COUNT):
        out.extend(_finger_xml(finger, indent))
    for _ in range(robot.ARM_DOF_COUNT + 3):  # links 1..7, ft_sensor, palm, base
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    out.append("  </worldbody>")
    out.append("  <equality>")
    # One spread motor drives F1 and F2 through the palm's spur gears, synchronously and symmetrically
    # (facts 2.1): f2_spread = f1_spread (their hinge axes are mirrored, see _finger_xml).
    out.append(
        f'    <joint name="spread_coupling" joint1="f2_spread" joint2="f1_spread" polycoef="0 1 0 0 0" '
        f'solref="{_fmt(robot.SPREAD_COUPLING_SOLREF)}"/>'
    )
    # TorqueSwitch before breakaway: outer = inner / 3 (see robot.FINGER_COUPLING).
    if torqueswitch == "equality":
        for k in (1, 2, 3):
            out.append(
                f'    <joint name="f{k}_coupling" joint1="f{k}_outer" joint2="f{k}_inner" '
                f'polycoef="0 {robot.FINGER_COUPLING:.9f} 0 0 0" solref="0.004 1"/>'
            )
    out.append("  </equality>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


ROBOT_FILE = "wam7_bh280.xml"


def asset_path(name: str = ROBOT_FILE) -> Path:
    """Path of a packaged asset (read through importlib.resources)."""
    from importlib.resources import files

    return Path(str(files("wamhand_warp.assets").joinpath(name)))


def write_assets(folder: Path | None = None) -> Path:
    """Write the generated robot MJCF into ``folder`` (default: the package's assets folder)."""
    folder = asset_path().parent if folder is None else Path(folder)
    path = folder / ROBOT_FILE
    path.write_text(robot_mjcf())
    return path


if __name__ == "__main__":
    print(write_assets())
