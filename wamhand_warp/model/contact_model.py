"""Pad contact as a soft finger: MuJoCo contact parameters of the BH8-280 pads and the object.

The model (constants and sources in :mod:`wamhand_warp.model.robot`, "Pad contact"): a fingertip pad is a
rubber skin; pressed on the object with a normal force ``f_n`` it makes a Hertzian patch of radius
``a = (3 f_n R / (4 E*))^(1/3)`` and resists a twist about the normal up to
``tau_max = (3 pi / 16) mu a f_n``. In MuJoCo this is a ``condim`` 4 contact (elliptic cone
``(f_t1 / mu)^2 + (f_t2 / mu)^2 + (tau / mu_t)^2 <= f_n^2``) whose torsional coefficient
``mu_t = (3 pi / 16) mu a(PAD_NOMINAL_FORCE)`` [m] makes the two bounds equal at the nominal force.

Pair rules of MuJoCo (equal priorities): condim = max of the two geoms, friction = element-wise max,
solref / solimp = the solmix-weighted mean. The object's geoms carry no friction of their own
(1e-4, below every key's lower bound), so each pair's friction is the other geom's, and each of the three object pairs has
one key (:data:`FRICTION_KEYS`, all per-world parameters of the engines as well as build values):

* pads (``f*_pad_col``), key ``friction``: condim 4, friction ``(mu, mu_t(mu), 0)``
  (:func:`pad_friction`), solref / solimp of the rubber skin and a solmix of 1e3 (their compliance
  rules the pair);
* the hand's other geoms (palm, knuckles, inner and outer links), key ``link_friction``: condim 3,
  ``(mu_link, 0, 0)``; only the pads resist twist;
* the table and the floor, key ``table_friction``: condim 3, ``(mu_table, 0, 0)`` (also what the arm
  meets if it hits them; the arm's own geoms keep the MJCF default ``(0.1, 0, 0)``).

Every value is written as the MJCF text has it (6 significant digits, :func:`friction_values`), so a
scene built at a friction and a scene given it per world hold the same float32 numbers.

Newton's ``add_mjcf`` keeps condim, the friction triplet, solref, solimp and solmix (checked in
``tests/test_contact_model.py`` on ``engine.solver.mj_model``); :func:`apply_contact_model` writes
the same fields into any compiled ``MjModel`` (for engines stepping per-world copies, or to change
``mu`` per world without a rebuild).
"""

from __future__ import annotations

import math
import re

import numpy as np

from wamhand_warp.model import robot

__all__ = [
    "FRICTION_KEYS",
    "HAND_LINK_GEOMS",
    "OBJECT_GEOMS",
    "IMPRATIO",
    "PAD_CONDIM",
    "PAD_GEOMS",
    "PAD_SOLMIX",
    "apply_contact_model",
    "contact_patch_radius",
    "friction_values",
    "geom_leaf_ids",
    "measure_torsion_limit",
    "object_geom_attrs",
    "pad_friction",
    "pad_geom_attrs",
    "scene_friction_mjcf",
    "soft_finger_torque_bound",
    "torsional_coefficient",
]

#: condim of the pads (sliding + torsional friction).
PAD_CONDIM = 4
#: solmix of the pads: the pair's solref / solimp are the pad's (weight 1e3 / (1e3 + 1)).
PAD_SOLMIX = 1000.0
#: MuJoCo's impratio of the scene (``SimCfg.impratio``, passed to ``SolverMuJoCo(impratio=...)``). MuJoCo
#: regularizes a friction row of an elliptic cone by ``R_n (mu / mu_j)^2 / impratio``: the torsional row,
#: with ``mu / mu_t ~ 700``, is ~5e5 times softer than the normal one. What that does to the grasp was
#: measured on the free held object (``wamhand_warp.tools.checks_grasp``: the 3-pad grasp in the
#: production loop, wrist held, gravity on, a slow torque ramp; the ``SimCfg`` defaults: noslip 50
#: iterations, tolerance 1e-6, ls_iterations 50; the spread joints coupled): sliding starts about the grasp
#: axis, the finger-separation axis and their normal at 0.168 / 0.651 / 0.770 N m against the analytic
#: soft-finger capacity 0.182 / 0.651 / 0.816 with the sensed normals (-8 / -0 / -6 %; 0.195 / 0.706 /
#: 0.828 with the margin's opposed-faces normals: -14 / -8 / -7 %: finger 1, carrying the couple and its
#: share of the weight, slides before the best distribution the bound assumes; the 1 deg turn of the
#: breakaway task comes within 5 % of it); impratio 100 / 1000 and
#: dt 0.5 ms change the onset by <= 1.5 % (the solver independence rows of ``wamhand validate``). Held at
#: 50 % of the breakaway the object turns < 0.01 deg/s (1.0-1.7 deg/s with noslip off). So below the bound
#: the grasp does not creep. At impratio 10 MuJoCo's soft friction lets finger 1 slide slowly (0.5-0.9
#: deg/s) for another ~10 % of torque before the gross slip; at 1000 the gross slip follows the onset.
#: The single-pad fixture below (a box on a hinge through the contact point) transmits the bound
#: ``mu_t f_n`` but turns faster than 0.01 rad/s under 10 % of it at impratio 10: its tangential block is
#: nearly singular and the no-slip post-solver does nothing there, so that fixture measures the bound,
#: not the free object's creep. At ls_iterations 20 (the engine's earlier setting) the truncated line
#: search made impratio 1000 drop the object at t = 0; at 50 (MuJoCo's default) it holds.
IMPRATIO = 10.0
#: MuJoCo solver settings the measured contact behaviour rests on (the defaults of ``SimCfg``; see its
#: field docs for the measurements): line-search iterations and the no-slip post-solver (up to 50
#: iterations, MuJoCo's tolerance 1e-6: the same breakaway and table-phase rotation as 1e-12).
LS_ITERATIONS = 50
NOSLIP_ITERATIONS = 50
NOSLIP_TOLERANCE = 1e-6
#: impratio at which the single-pad fixture sticks to most of its bound (for the comparison test).
STICKY_IMPRATIO = 1000.0
#: Geom names (MJCF leaves) per role.
PAD_GEOMS = ("f1_pad_col", "f2_pad_col", "f3_pad_col")
OBJECT_GEOMS = ("object_box", "handle_post_a", "handle_post_b", "handle_bar")
#: Hand geoms other than the pads that touch the object (key ``link_friction``).
HAND_LINK_GEOMS = ("palm_col",) + tuple(f"f{k}_{p}_col" for k in (1, 2, 3) for p in ("knuckle", "inner", "outer")
                                        if not (k == 3 and p == "knuckle"))
#: Geoms of the environment the object rests on or falls to (key ``table_friction``).
ENV_GEOMS = ("table", "floor")
#: Leaf-name prefixes of the object's geoms, whatever its shape (wamhand_warp.model.object_mesh).
OBJECT_GEOM_PREFIXES = ("object_", "handle_")
#: Sliding coefficient of the arm's own geoms (MJCF default; the arm never touches the object).
ROBOT_SLIDING = 0.1
#: Friction of the object's own geoms: just above MuJoCo's floor ``mjMINMU`` = 1e-5 (mujoco_warp warns below it), below
#: every other geom's, so the max rule gives each pair the other geom's value.
OBJECT_FRICTION = (1e-4, 0.0, 0.0)
#: The friction keys (SceneCfg fields and per-world engine parameters) and the geom roles of the
#: engines' seam (:data:`wamhand_warp.engines.base.ROLE_HAND` etc.) whose friction each sets.
FRICTION_KEYS = {"friction": (0, 1, 2), "link_friction": (3, 4), "table_friction": (6,)}


def _effective_modulus() -> float:
    return robot.PAD_YOUNG_MODULUS / (1.0 - robot.PAD_POISSON**2)


def contact_patch_radius(normal_force) -> np.ndarray:
    """Hertz contact radius ``a = (3 f_n R / (4 E*))^(1/3)`` [m] of a pad pressed with ``normal_force`` [N]."""
    f = np.maximum(np.asarray(normal_force, dtype=np.float64), 0.0)
    return np.cbrt(3.0 * f * robot.PAD_RADIUS / (4.0 * _effective_modulus()))


def soft_finger_torque_bound(normal_force, mu: float = robot.PAD_NOMINAL_FRICTION) -> np.ndarray:
    """Largest torque about the normal a Hertzian soft finger transmits, ``(3 pi/16) mu a f_n`` [N m]."""
    f = np.maximum(np.asarray(normal_force, dtype=np.float64), 0.0)
    return 3.0 * math.pi / 16.0 * mu * contact_patch_radius(f) * f


def torsional_coefficient(mu: float = robot.PAD_NOMINAL_FRICTION) -> float:
    """MuJoCo torsional friction ``mu_t`` [m] of a pad for sliding coefficient ``mu``: the soft-finger
    bound divided by ``f_n`` at ``robot.PAD_NOMINAL_FORCE`` (so ``mu_t f_n`` equals it there)."""
    f = robot.PAD_NOMINAL_FORCE
    return float(soft_finger_torque_bound(f, mu) / f)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def friction_values(key: str, mu: float) -> tuple[float, float, float]:
    """The MJCF friction triplet (sliding, torsion [m], rolling [m]) that friction key ``key``
    (:data:`FRICTION_KEYS`) at coefficient ``mu`` gives its geoms, rounded as the MJCF text writes it
    (the build and the per-world paths both use these numbers)."""
    if key not in FRICTION_KEYS:
        raise ValueError(f"friction key: expected one of {', '.join(FRICTION_KEYS)}, got {key!r}")
    mu = float(mu)
    if not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"{key}: expected a finite value > 0, got {mu!r}")
    r = lambda v: float(f"{float(v):.6g}")  # noqa: E731
    if key == "friction":
        return (r(mu), r(torsional_coefficient(r(mu))), 0.0)
    return (r(mu), 0.0, 0.0)


def pad_friction(mu: float = robot.PAD_NOMINAL_FRICTION) -> tuple[float, float, float]:
    """Friction triplet of a pad geom for pad/object sliding coefficient ``mu``: ``(mu, mu_t(mu), 0)``."""
    return friction_values("friction", mu)


def pad_geom_attrs(mu: float = robot.PAD_NOMINAL_FRICTION) -> str:
    """MJCF attributes of a pad geom (condim, friction, solref, solimp, solmix)."""
    return (
        f'condim="{PAD_CONDIM}" friction="{_fmt(pad_friction(mu))}" solref="{_fmt(robot.PAD_SOLREF)}" '
        f'solimp="{_fmt(robot.PAD_SOLIMP)}" solmix="{PAD_SOLMIX:g}"'
    )


def object_geom_attrs() -> str:
    """MJCF attributes of an object geom: condim 3 and no friction of its own (:data:`OBJECT_FRICTION`:
    each pair takes the max, so the pad's, link's or table's friction rules)."""
    return f'condim="3" friction="{_fmt(OBJECT_FRICTION)}"'


_GEOM_RE = re.compile(r'<geom\b[^>]*?\bname="([^"]+)"[^>]*?/>')


def scene_friction_mjcf(text: str, *, friction: float, link_friction: float, table_friction: float) -> str:
    """``text`` (an MJCF with the robot and the environment) with the friction of the pads, the hand's
    links and the table / floor set from the three keys (:data:`FRICTION_KEYS`).

    Raises:
        ValueError: a pad, hand link or environment geom is missing from ``text``.
    """
    values = {n: friction_values("friction", friction) for n in PAD_GEOMS}
    values.update({n: friction_values("link_friction", link_friction) for n in HAND_LINK_GEOMS})
    values.update({n: friction_values("table_friction", table_friction) for n in ENV_GEOMS})
    seen = set()

    def sub(m: re.Match) -> str:
        name = m.group(1)
        if name not in values:
            return m.group(0)
        seen.add(name)
        g = re.sub(r'\s+friction="[^"]*"', "", m.group(0))
        return g[:-2].rstrip() + f' friction="{_fmt(values[name])}"/>'

    out = _GEOM_RE.sub(sub, text)
    missing = sorted(set(values) - seen)
    if missing:
        raise ValueError(f"scene_friction_mjcf: geoms {missing} not in the MJCF")
    return out


def geom_leaf_ids(mj_model) -> dict[str, list[int]]:
    """Geom ids of a compiled MjModel per MJCF leaf name (Newton names geoms ``path/leaf_<n>``)."""
    import mujoco

    out: dict[str, list[int]] = {}
    for i in range(mj_model.ngeom):
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, i) or ""
        leaf = name.split("/")[-1]
        if leaf not in PAD_GEOMS + OBJECT_GEOMS:
            leaf = re.sub(r"_\d+$", "", leaf)
        out.setdefault(leaf, []).append(i)
    return out


def apply_contact_model(
    mj_model,
    mu: float | None = None,
    *,
    pad_geoms=PAD_GEOMS,
    object_geoms=None,
    geom_ids: dict[str, list[int]] | None = None,
) -> dict[str, list[int]]:
    """Write the soft-finger contact fields into a compiled MuJoCo ``mj_model`` (in place).

    Args:
        mj_model: a ``mujoco.MjModel`` (e.g. Newton's ``solver.mj_model`` or a per-world copy).
        mu: sliding coefficient pad/object; ``None`` keeps the pads' current one. The pads' friction
            is :func:`pad_friction` of it (sliding and torsion); the object's geoms get none.
        pad_geoms, object_geoms: MJCF leaf names of the pads and the object's geoms (default: every
            leaf named ``object_*`` or ``handle_*``, :data:`OBJECT_GEOM_PREFIXES`).
        geom_ids: leaf name -> geom ids (default :func:`geom_leaf_ids` of ``mj_model``).

    Returns:
        The ``{leaf: ids}`` table used.

    Raises:
        ValueError: a named geom is missing, or ``mu`` is not > 0.
    """
    ids = geom_leaf_ids(mj_model) if geom_ids is None else geom_ids
    if object_geoms is None:  # whatever the object is made of: its body's geoms and the handle's
        object_geoms = tuple(n for n in ids if n.startswith(OBJECT_GEOM_PREFIXES))
    for name in tuple(pad_geoms) + tuple(object_geoms):
        if name not in ids:
            raise ValueError(f"apply_contact_model: geom {name!r} not in the model (have {sorted(ids)[:12]}...)")
    obj = [i for n in object_geoms for i in ids[n]]
    if mu is None:
        mu = float(mj_model.geom_friction[ids[pad_geoms[0]][0], 0])
    pad = pad_friction(mu)
    for n in pad_geoms:
        for i in ids[n]:
            mj_model.geom_condim[i] = PAD_CONDIM
            mj_model.geom_friction[i] = pad
            mj_model.geom_solref[i] = robot.PAD_SOLREF
            mj_model.geom_solimp[i] = robot.PAD_SOLIMP
            mj_model.geom_solmix[i] = PAD_SOLMIX
    for i in obj:
        mj_model.geom_condim[i] = 3
        mj_model.geom_friction[i] = OBJECT_FRICTION
    return ids


# --------------------------------------------------------------------------------------------------
# A single pad on the object: the measured torsion limit (test and ``wamhand validate``)
# --------------------------------------------------------------------------------------------------

_TILT = math.radians(4.0)  # the pad touches with one end, as a fingertip does at a general angle
_HALF = 0.014  # half length of the pad capsule's segment (MJCF: 0.020 ... 0.048 m along x3)


def torsion_fixture_mjcf(mu: float = robot.PAD_NOMINAL_FRICTION, impratio: float | None = None) -> str:
    """One pad capsule (slide joint along the normal) on a box that turns about the contact normal.

    The box's hinge passes through the contact point, so a torque on it is a pure twist about the
    normal; gravity is off and the normal force is applied on the slide joint. Solver options are the
    engine's defaults (elliptic cone, implicit-fast, ``impratio`` default :data:`IMPRATIO`, the no-slip
    and line-search settings of ``SimCfg``).
    """
    impratio = IMPRATIO if impratio is None else impratio
    xc = _HALF * math.cos(_TILT)
    zc = robot.PAD_RADIUS + _HALF * math.sin(_TILT)
    qw, qy = math.cos(_TILT / 2), math.sin(_TILT / 2)
    return f"""<mujoco model="pad_torsion">
  <option timestep="0.001" gravity="0 0 0" cone="elliptic" impratio="{impratio:g}" integrator="implicitfast"
          noslip_iterations="{NOSLIP_ITERATIONS}" noslip_tolerance="{NOSLIP_TOLERANCE:g}" iterations="50"
          ls_iterations="{LS_ITERATIONS}"/>
  <worldbody>
    <body name="object" pos="0 0 -0.05">
      <joint name="twist" type="hinge" axis="0 0 1" pos="{xc:.6g} 0 0.05"/>
      <geom name="object_box" type="box" size="0.05 0.05 0.05" mass="0.3" {object_geom_attrs()}/>
    </body>
    <body name="pad" pos="0 0 {zc:.6g}" quat="{qw:.9g} 0 {qy:.9g} 0">
      <joint name="press" type="slide" axis="0 0 1"/>
      <geom name="f1_pad_col" type="capsule" fromto="{-_HALF} 0 0 {_HALF} 0 0" size="{robot.PAD_RADIUS:g}" mass="0.04" {pad_geom_attrs(mu)}/>
    </body>
  </worldbody>
</mujoco>
"""


def measure_torsion_limit(normal_force: float = robot.PAD_NOMINAL_FORCE, mu: float = robot.PAD_NOMINAL_FRICTION,
                          impratio: float | None = None, settle_s: float = 0.3, ramp_s: float = 1.0,
                          slip_speed: float = 0.01) -> dict:
    """Press one pad on the box with ``normal_force`` and ramp a twist torque from 0 to twice ``mu_t f_n``.

    Returns a dict: ``max_torque`` (largest torque about the normal the contact transmitted) [N m],
    ``normal_force`` (measured then) [N], ``bound`` (``mu_t`` x that force, the model's limit) [N m],
    ``soft_finger_bound`` (Hertz, at that force) [N m], ``slip_torque`` (applied torque when the box
    first turned faster than ``slip_speed`` [rad/s]) [N m], ``contacts`` (largest contact count),
    ``penetration`` [m] at the end of the settle phase and ``hertz_indentation`` ``a^2 / R`` [m].
    """
    import mujoco

    m = mujoco.MjModel.from_xml_string(torsion_fixture_mjcf(mu, impratio))
    d = mujoco.MjData(m)
    twist = m.joint("twist").dofadr[0]
    press = m.joint("press").dofadr[0]
    mu_t = torsional_coefficient(mu)
    top = 2.0 * mu_t * normal_force
    dt = m.opt.timestep
    steps = int(round((settle_s + ramp_s) / dt))
    out = {"slip_torque": math.nan, "max_torque": 0.0, "normal_force": math.nan, "contacts": 0, "penetration": math.nan}
    force = np.zeros(6)
    for k in range(steps):
        t = k * dt
        d.qfrc_applied[press] = -normal_force
        d.qfrc_applied[twist] = 0.0 if t < settle_s else top * (t - settle_s) / ramp_s
        mujoco.mj_step(m, d)
        out["contacts"] = max(out["contacts"], int(d.ncon))
        if k == int(settle_s / dt) - 1 and d.ncon > 0:
            out["penetration"] = float(-d.contact[0].dist)
        fn = tau = 0.0
        for c in range(d.ncon):
            mujoco.mj_contactForce(m, d, c, force)
            fn += force[0]
            tau += force[3]
        if abs(tau) > out["max_torque"]:
            out["max_torque"], out["normal_force"] = abs(tau), fn
        if t > settle_s and math.isnan(out["slip_torque"]) and abs(d.qvel[twist]) > slip_speed:
            out["slip_torque"] = float(d.qfrc_applied[twist])
    fn = out["normal_force"]
    out["bound"] = mu_t * fn
    out["soft_finger_bound"] = float(soft_finger_torque_bound(fn, mu))
    a = contact_patch_radius(normal_force)
    out["hertz_indentation"] = float(a * a / robot.PAD_RADIUS)
    return out
