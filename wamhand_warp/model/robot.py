"""Published parameters of the Barrett WAM 7-DOF, the wrist F/T sensor and the BarrettHand BH8-280.

The single source of truth for the robot: the MJCF in ``assets/`` is generated from these numbers
(:mod:`wamhand_warp.model.mjcf`), and the controller kernels (CLIK, floating-base hand model, gravity
compensation) read the same tables, so the model the controller believes in and the model the
simulator steps cannot drift apart silently (``tests/test_assets.py`` checks the committed XML).

Sources are the tables of ``shared/robot/wam_barretthand_facts.md`` (libbarrett ``wam7w.conf``,
the WAM manual, Barrett's BH8-280 wiki as transcribed in CMU's HERB description, RCPRG's tactile
geometry). Units are SI. Choices where sources disagree are stated next to each constant.

Frames
------
* WAM: standard (distal) DH of Spong et al. ``T(i-1 -> i) = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; frame 0
  at the J1/J2 intersection, z up; q = 0 is the arm straight up. Frame 7 is the tool plate.
* F/T sensor: a 12 mm disc on the tool plate. Its sensing frame (ESTIMATE, no published origin) is on
  the J7 axis at the tool-side face, axes parallel to the hand base frame.
* Hand base frame W: tool plate + 12 mm along z7, rotated +pi/2 about z7 (HERB mount). Fingers use
  Barrett's modified (Craig) DH ``T(i-1 -> i) = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``.
* Finger link frames 1 (knuckle), 2 (inner link), 3 (outer link) are Barrett's DH frames; the
  fingertip tactile pad lies on the +y side of frame 3 (the side that faces the object as the finger
  closes), 9.5 mm from the link axis.
"""

from __future__ import annotations

import math

import numpy as np

# --------------------------------------------------------------------------------------------------
# WAM 7-DOF
# --------------------------------------------------------------------------------------------------

ARM_DOF_COUNT = 7

#: Standard DH rows (a [m], alpha [rad], d [m]); theta offsets are zero. d7 = 0.0609 (libbarrett;
#: the manual says 0.060).
WAM_DH = np.array(
    [
        [0.0, -math.pi / 2, 0.0],
        [0.0, math.pi / 2, 0.0],
        [0.045, -math.pi / 2, 0.55],
        [-0.045, math.pi / 2, 0.0],
        [0.0, -math.pi / 2, 0.30],
        [0.0, math.pi / 2, 0.0],
        [0.0, 0.0, 0.0609],
    ]
)

#: Hard joint stops [rad] (WAM manual Table 6 == libbarrett autotension stops).
WAM_JOINT_LOWER = np.array([-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0])
WAM_JOINT_UPPER = np.array([2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0])

#: Joint-side reflected rotor inertia [kg m^2] = diag(j2mp^T diag(I_rotor) j2mp) (facts 1.8).
WAM_ARMATURE = np.array([0.2052, 0.1888, 0.0669, 0.0346, 0.00323, 0.00323, 0.000317])

#: Saturation of the PD part of the joint servo [N m]: libbarrett ``control_signal_limit`` (its joint
#: position controller clamps the PID output; gravity compensation is added after the clamp).
WAM_TORQUE_LIMIT = np.array([25.0, 20.0, 15.0, 15.0, 5.0, 5.0, 5.0])
#: Physical ceiling of the joint torque [N m]: sum of |j2mp| x motor continuous torque (facts 1.7).
WAM_TORQUE_CEILING = np.array([62.6, 84.2, 50.1, 26.8, 6.9, 6.9, 1.36])

#: Joint viscous damping [N m s/rad] at the joint (motor viscous friction x ratio^2, facts 1.7, rounded).
WAM_JOINT_DAMPING = np.array([1.3, 1.2, 0.4, 0.25, 0.02, 0.02, 0.005])

#: Link inertials, libbarrett wam7w.conf (Set A): mass [kg], COM in DH frame i [m],
#: inertia about the COM in frame-i axes (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg m^2].
WAM_LINK_MASS = np.array([10.7677, 3.8749, 1.8023, 2.17266212, 0.35655692, 0.40915886, 0.07548270])
WAM_LINK_COM = np.array(
    [
        [-0.00443, 0.12189, -0.00066],
        [-0.00237, 0.03106, 0.01542],
        [-0.03826, 0.20751, 0.00003],
        [0.00553408, 0.00006822, 0.11927695],
        [0.00005483, 0.02886286, 0.00148493],
        [-0.00005923, -0.01686123, 0.02419052],
        [0.00014836, 0.00007252, -0.00335185],
    ]
)
WAM_LINK_INERTIA = np.array(
    [
        [0.13488033, 0.11328369, 0.09046330, -0.00213041, -0.00012485, 0.00068555],
        [0.02140958, 0.01377875, 0.01558906, 0.00027172, 0.00002461, -0.00181920],
        [0.05911077, 0.00324550, 0.05927043, -0.00249612, 0.00000738, -0.00001767],
        [0.01067491, 0.01058659, 0.00282036, 0.00004503, -0.00135557, -0.00011002],
        [0.00037112, 0.00019434, 0.00038209, -0.00000008, -0.00000003, -0.00001613],
        [0.00054889, 0.00023846, 0.00045133, 0.00000019, -0.00000010, -0.00004430],
        [0.00003911, 0.00003877, 0.00007614, 0.00000019, 0.0, 0.0],
    ]
)

#: libbarrett joint-position PID gains (kp [N m/rad], kd [N m s/rad]); ki is not used by our servo.
WAM_SERVO_KP = np.array([900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0])
WAM_SERVO_KD = np.array([10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05])

#: Rest pose of libbarrett (arm folded down).
WAM_HOME_Q = np.array([0.0, -2.0, 0.0, 3.13, 0.0, 0.0, 0.0])

# --------------------------------------------------------------------------------------------------
# Wrist F/T sensor (Barrett FTS, datasheet FT-02-2011)
# --------------------------------------------------------------------------------------------------

FT_MASS = 0.136
FT_THICKNESS = 0.012
FT_RADIUS = 0.045
#: COM 6 mm above the tool plate on the J7 axis; solid-disc inertia (ESTIMATE, facts 4).
FT_COM = np.array([0.0, 0.0, 0.006])
FT_INERTIA = np.array([7.05e-5, 7.05e-5, 1.38e-4, 0.0, 0.0, 0.0])
#: Full-scale range (Fx, Fy, Fz [N], Tx, Ty, Tz [N m]) and resolution.
FT_RANGE = np.array([80.0, 80.0, 135.0, 2.75, 2.75, 2.75])
FT_RESOLUTION = np.array([0.05, 0.05, 0.08, 0.0015, 0.0015, 0.0015])

#: Hand base frame W in the tool-plate frame: +12 mm along z7, rotated +pi/2 about z7.
HAND_MOUNT_POS = np.array([0.0, 0.0, FT_THICKNESS])
HAND_MOUNT_YAW = math.pi / 2

# --------------------------------------------------------------------------------------------------
# BarrettHand BH8-280
# --------------------------------------------------------------------------------------------------

FINGER_COUNT = 3
from wamhand_warp.model.names import FINGER_NAMES  # noqa: E402, F401  (the one definition)
#: Hand joint order used everywhere (engine seam, sensors, controller).
HAND_JOINT_NAMES = (
    "f1_spread", "f1_inner", "f1_outer",
    "f2_spread", "f2_inner", "f2_outer",
    "f3_inner", "f3_outer",
)  # fmt: skip
HAND_DOF_COUNT = len(HAND_JOINT_NAMES)
#: Index of each finger's inner and outer joint in HAND_JOINT_NAMES.
FINGER_INNER_INDEX = (1, 4, 6)
FINGER_OUTER_INDEX = (2, 5, 7)
SPREAD_INDEX = (0, 3)

#: Barrett finger DH constants [m, rad] (facts 2.2): Aw, A1, A2, A3, D3, Dw, Phi2, Phi3.
HAND_AW = 0.025
HAND_A1 = 0.050
HAND_A2 = 0.070
HAND_A3 = 0.050
HAND_D3 = 0.0095
HAND_DW = 0.0754
HAND_PHI2 = 0.0
HAND_PHI3 = math.radians(42.0)
#: r and j of Barrett's table for (F1, F2, F3): theta1 = r * spread - j * pi/2.
HAND_R = (-1.0, 1.0, 0.0)
HAND_J = (1.0, 1.0, -1.0)

#: Outer joint = inner joint / 3 before TorqueSwitch breakaway (motor ratios 125 : 375).
FINGER_COUPLING = 1.0 / 3.0
#: TorqueSwitch breakaway torque at the inner joint [N m]. ESTIMATE (not published; set by a Belleville
#: preload): 1.5 N m, i.e. the 15 N active fingertip force at 0.1 m from the inner joint (facts 2.4).
TORQUESWITCH_BREAKAWAY_TORQUE = 1.5
#: Outer-joint servo when the TorqueSwitch is a servo law (wamhand_warp.devices.torqueswitch) [N m/rad, N m s/rad].
#: ESTIMATE: the outer worm is not backdrivable either; 20 N m/rad keeps the outer link within 1 deg under
#: a 10 N pad force (0.3 N m) and is stable at dt = 1 ms with the outer link's 2.8e-4 kg m^2 (kd ~ critical).
OUTER_SERVO_KP = 20.0
OUTER_SERVO_KD = 0.12
#: Joint ranges [rad]: spread 0..pi, inner 0..140 deg, outer 0..48 deg.
SPREAD_RANGE = (0.0, math.pi)
INNER_RANGE = (0.0, math.radians(140.0))
OUTER_RANGE = (0.0, math.radians(48.0))
#: Hand servo (puck position loop through the worm drive), inner joint [N m/rad, N m s/rad]. ESTIMATE:
#: the worm drive is not backdrivable, so an external load on a finger moves it very little; 60 N m/rad
#: (~5 kN/m at the fingertip) keeps a 15 N push along the grasp axis from opening the grasp (with
#: 8 N m/rad the thumb unloaded and the object fell). kd gives a damping ratio ~0.7 with the armature.
HAND_SERVO_KP = 60.0
HAND_SERVO_KD = 0.5
HAND_TORQUE_LIMIT = 4.6  # 0.0367 N m motor continuous x 125 (facts 2.8)
SPREAD_SERVO_KP = 5.0
SPREAD_SERVO_KD = 0.05
#: F1 and F2 spread are one motor geared to both knuckles ("rotate synchronously and symmetrically",
#: facts 2.1, [PUB S20, S10]): the MJCF couples f2_spread = f1_spread by a joint equality, as stiff as the
#: TorqueSwitch one (solref timeconst 0.004 s, critically damped). The gear train is backdrivable (BH8
#: manual D3000, 9.3.2) only through the one motor, so a load pushing both fingertips the same way is held by
#: the gears (each finger alone would yield to SPREAD_SERVO_KP). Without the coupling F1 sat off its stop on its
#: own 5 N m/rad servo while F2 rested on its stop at 0: in the table press F1 yielded 1.2 deg and F2 slid
#: (benchmarks/RESULTS.md "Solver settings").
SPREAD_COUPLING_SOLREF = (0.004, 1.0)
HAND_ARMATURE = 1.41e-7 * 125.0**2  # BHand rotor inertia reflected through 125:1 [kg m^2]

#: Mass properties per Barrett 280 frames (HERB transcription; total 1.202 kg).
PALM_MASS = 0.60858
PALM_COM = np.array([5.0019e-5, -0.0044561, 0.037268])
PALM_INERTIA = np.array([6.986e-4, 5.0354e-4, 6.2253e-4, 2.7577e-7, -7.8138e-7, -6.44e-5])
KNUCKLE_MASS = 0.14109
KNUCKLE_COM = np.array([0.030616, -7.3219e-5, -0.011201])
KNUCKLE_INERTIA = np.array([2.0672e-5, 7.4105e-5, 6.8207e-5, 2.6024e-7, 6.3481e-6, 1.7118e-8])
INNER_MASS = 0.062139
INNER_COM = np.array([0.023133, 0.00078642, 0.00052792])
INNER_INERTIA = np.array([4.8162e-6, 4.3317e-5, 4.4441e-5, 5.7981e-7, -7.2483e-7, -2.6653e-9])
OUTER_MASS = 0.04166
OUTER_COM = np.array([0.02295, 0.0010739, 0.00041752])
OUTER_INERTIA = np.array([3.1199e-6, 1.6948e-5, 1.5809e-5, 4.5115e-7, -2.9813e-7, -1.8635e-8])

#: Palm surface (and palm tactile cell plane) height above the hand base [m].
PALM_SURFACE_Z = 0.0775

# --------------------------------------------------------------------------------------------------
# Encoders and tactile read-out (libbarrett, Barrett's tactile firmware)
# --------------------------------------------------------------------------------------------------
#: Motor-to-joint drive ratio |N| per arm joint (libbarrett j2mp diagonal; J5/J6 9.7).
ARM_DRIVE_RATIO = (42.0, 28.25, 28.25, 18.0, 9.7, 9.7, 14.93)
#: Motor-to-joint ratio per hand joint, order robot.HAND_JOINT_NAMES: spread 17.5, inner 125, outer 375.
HAND_DRIVE_RATIO = (17.5, 125.0, 375.0, 17.5, 125.0, 375.0, 125.0, 375.0)
#: Counts per motor revolution of the arm and hand motor encoders.
ENCODER_COUNTS = 4096
#: One encoder count at the joint [rad].
ARM_ENCODER_RESOLUTION = tuple(2.0 * math.pi / (ENCODER_COUNTS * n) for n in ARM_DRIVE_RATIO)
HAND_ENCODER_RESOLUTION = tuple(2.0 * math.pi / (ENCODER_COUNTS * n) for n in HAND_DRIVE_RATIO)
#: Tactile read-out: 12-bit value / 256 [N/cm^2].
TACTILE_RESOLUTION = 1.0 / 256.0
TACTILE_FULL_SCALE = 4095.0 / 256.0

# --------------------------------------------------------------------------------------------------
# Pad contact: soft finger (MuJoCo condim 4: sliding + torsional friction, elliptic cone)
# --------------------------------------------------------------------------------------------------
# The BH8-280 fingertip pads are a tactile array under a rubber skin. A rubber fingertip pressed on a
# face makes a contact patch of radius a and resists a twist about the normal up to
#   tau_max = (3 pi / 16) mu a f_n        (Hertzian pressure p ~ sqrt(1 - r^2/a^2) over the patch,
#                                          Johnson "Contact Mechanics" 1985 sec. 7.5; the soft-finger
#                                          limit of Howe & Cutkosky 1996 and Xydas & Kao 1999),
#   a = (3 f_n R / (4 E*))^(1/3),  E* = E / (1 - nu^2)   (Hertz, sphere/cylinder-end of radius R on a plane).
# MuJoCo's elliptic cone with condim 4 bounds the torsional force by mu_t f_n with a constant mu_t [m]
# (linear in f_n, where Hertz grows as f_n^(4/3)): mu_t is the soft-finger value at PAD_NOMINAL_FORCE,
# so the two bounds agree there and differ by (f_n / f_nom)^(1/3) elsewhere (+-26 % over 5-10 N... see
# contact_model.soft_finger_torque_bound). Rolling friction is left out (condim 4, not 6): the object's
# rotations about the contact tangents are resisted by the tangential forces of three separated
# contacts, ~mu f_n x 0.05 m, which is ~10^3 times any rubber rolling resistance (mu_r ~ 1e-5 m).

#: Young's modulus of the pad's rubber skin [Pa]. ESTIMATE (not published by Barrett): 2 MPa, the
#: middle of the 0.5-3 MPa range of the silicone / urethane rubbers of tactile-sensor skins.
PAD_YOUNG_MODULUS = 2.0e6
#: Poisson ratio of the skin (rubber, incompressible). ESTIMATE.
PAD_POISSON = 0.5
#: Curvature radius of the pad across the finger [m]: the 8 mm radius of the MJCF's pad capsule
#: (the pad is 15 mm wide, facts 3.2, and rounded at its edges). ESTIMATE.
PAD_RADIUS = 0.008
#: Normal force at which the torsional coefficient is evaluated [N]: the mean of the case study's
#: desired normal forces 5, 5, 10 N.
PAD_NOMINAL_FORCE = 20.0 / 3.0
#: Nominal pad / object sliding friction (rubber on a painted / plastic box; SceneCfg.friction default).
PAD_NOMINAL_FRICTION = 0.8
#: Pad compliance (MuJoCo solref = (timeconst [s], dampratio), solimp = (dmin, dmax, width [m], mid,
#: power)): MuJoCo's defaults, stated explicitly. Measured on a single pad at the nominal force
#: (tests/test_contact_model.py) they give a ~1.1 mm indentation against Hertz's 0.76 mm for the skin
#: above. A softer skin (dmin 0.5 over 0.7 mm) was tried and made the case-study object turn 5.5 deg
#: instead of 3.8 deg in the hand, so the stiffer default is kept. ESTIMATE.
PAD_SOLREF = (0.02, 1.0)
PAD_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)

# --------------------------------------------------------------------------------------------------
# Small rigid-transform helpers used by the generator and the tests (NumPy, float64)
# --------------------------------------------------------------------------------------------------


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform(rotation: np.ndarray, translation) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def wam_dh_transform(i: int, q_i: float) -> np.ndarray:
    """Return T(i-1 -> i) of the WAM's standard DH table for joint index i (0-based)."""
    a, alpha, d = WAM_DH[i]
    return transform(rot_z(q_i), [0, 0, 0]) @ transform(np.eye(3), [0, 0, d]) @ transform(
        np.eye(3), [a, 0, 0]
    ) @ transform(rot_x(alpha), [0, 0, 0])


def wam_forward_kinematics(q: np.ndarray) -> list[np.ndarray]:
    """Return the DH frames 1..7 of the WAM in frame 0 (list of 4x4), by the DH table."""
    frames = []
    t = np.eye(4)
    for i in range(ARM_DOF_COUNT):
        t = t @ wam_dh_transform(i, float(q[i]))
        frames.append(t.copy())
    return frames


def hand_base_in_tool_plate() -> np.ndarray:
    """Return the hand base frame W in the tool-plate frame (DH frame 7)."""
    return transform(rot_z(HAND_MOUNT_YAW), HAND_MOUNT_POS)


def finger_frames(finger: int, spread: float, inner: float, outer: float) -> list[np.ndarray]:
    """Return Barrett's finger frames 1, 2, 3 and the tip frame 4 in the hand base frame W.

    Modified DH: T(i-1 -> i) = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i).
    """
    r, j = HAND_R[finger], HAND_J[finger]
    theta1 = r * spread - j * math.pi / 2
    t1 = transform(np.eye(3), [r * HAND_AW, 0, 0]) @ transform(rot_z(theta1), [0, 0, HAND_DW])
    t2 = t1 @ transform(rot_x(math.pi / 2), [0, 0, 0]) @ transform(np.eye(3), [HAND_A1, 0, 0]) @ transform(
        rot_z(inner + HAND_PHI2), [0, 0, 0]
    )
    t3 = t2 @ transform(np.eye(3), [HAND_A2, 0, 0]) @ transform(rot_z(outer + HAND_PHI3), [0, 0, 0])
    t4 = t3 @ transform(rot_x(-math.pi / 2), [0, 0, 0]) @ transform(np.eye(3), [HAND_A3, 0, 0]) @ transform(
        np.eye(3), [0, 0, HAND_D3]
    )
    return [t1, t2, t3, t4]


def hand_mass_properties(hand_q: np.ndarray) -> tuple[float, np.ndarray]:
    """Mass [kg] and COM (in the hand base frame W) [m] of the whole hand at joints ``hand_q``.

    ``hand_q`` follows HAND_JOINT_NAMES; bodies as in the MJCF (palm with the thumb knuckle, knuckles
    of fingers 1 and 2, inner and outer links).
    """
    parts = [(PALM_MASS, PALM_COM, np.eye(4))]
    for f in range(FINGER_COUNT):
        spread = hand_q[SPREAD_INDEX[f]] if f < 2 else 0.0
        frames = finger_frames(f, spread, hand_q[FINGER_INNER_INDEX[f]], hand_q[FINGER_OUTER_INDEX[f]])
        parts += [(INNER_MASS, INNER_COM, frames[1]), (OUTER_MASS, OUTER_COM, frames[2])]
        if f < 2:
            parts.append((KNUCKLE_MASS, KNUCKLE_COM, frames[0]))
    mass = sum(m for m, _, _ in parts)
    com = sum(m * (t @ np.append(p, 1.0))[:3] for m, p, t in parts) / mass
    return mass, com
