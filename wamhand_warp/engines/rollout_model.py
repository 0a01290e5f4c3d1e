"""The seam's MuJoCo sensors: Newton's compiled one-world model plus the sensors ``mujoco_rollout`` reads.

``mujoco.rollout`` returns, per world and step, the state after the step and the sensor data of the
step's ``mj_forward`` (the pre-step state), nothing else: no contact list, no constraint forces, no
``qacc``. This module owns the sensors that carry the seam through it and :func:`build_seam_model`,
which adds them to the ``MjSpec`` Newton compiled (captured with :func:`capture_compiled_specs` while
Newton builds the scene):

* per hand geom (a tactile pad or another hand link) a contact sensor with the object's body
  (``mjSENS_CONTACT``: ``found, force, dist, pos, normal, tangent``, :data:`HAND_SLOTS` slots, no
  reduction). MuJoCo orients each slot from the sensor's first object to its second, so ``force`` is
  the force of the hand on the object in the contact frame and ``normal`` points from the hand into
  the object, whichever order the collision put the geoms in;
* per environment geom (table, floor) a contact sensor with the object (``found, force``,
  :data:`ENV_SLOTS` slots): the table force;
* force and torque at the F/T site on the palm body (they make MuJoCo run ``mj_rnePostConstraint``)
  and its frame orientation: the wrist wrench;
* per body its frame orientation and angular acceleration, and the linear acceleration of the free
  body (the object): ``qacc`` of every hinge and free joint, rebuilt exactly (the warm start of the
  next step's solver, which ``rollout`` takes as an input but does not return).

The compiled sensed model gets every other field of Newton's model copied over (Newton writes some
fields after its compile), and :func:`build_seam_model` checks that nothing but the sensor fields
differs in size: the dynamics are those of the ``mujoco_c`` worlds; the sensors only read.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

#: Contact-sensor slots per hand geom (its contacts with the object); more are counted as overflow.
HAND_SLOTS = 8
#: Contact-sensor slots per environment geom (its contacts with the object).
ENV_SLOTS = 8
#: Values per hand slot: found, force (3, contact frame), dist, pos (3), normal (3), tangent (3).
HAND_FIELDS = 14
#: Values per environment slot: found, force (3).
ENV_FIELDS = 4
# the model fields a sensor adds to or renames (everything else must keep its size)
_SENSOR_SIZES = {"nsensor", "nsensordata", "nnames", "nnames_map", "nbuffer", "signature", "npaths"}


def _condata(*names: str) -> int:
    import mujoco

    return sum(1 << int(getattr(mujoco.mjtConDataField, f"mjCONDATA_{n}")) for n in names)


@contextmanager
def capture_compiled_specs():
    """Within the block, every ``MjSpec.compile`` is recorded: yields a list of (spec, model) pairs.

    Newton's ``SolverMuJoCo`` builds its ``MjSpec`` as a local and keeps only the compiled model; this
    is how the seam model gets the same spec (so the same structure, bit for bit)."""
    import mujoco

    original = mujoco.MjSpec.compile
    seen: list = []

    def compile_and_keep(self, *args, **kwargs):
        model = original(self, *args, **kwargs)
        seen.append((self, model))
        return model

    mujoco.MjSpec.compile = compile_and_keep
    try:
        yield seen
    finally:
        mujoco.MjSpec.compile = original


def ft_site(model, palm_body: int) -> int:
    """The F/T site: the first site of the palm body at its origin (the seam's moment origin).

    Raises:
        ValueError: the palm body has no site at its origin.
    """
    for s in range(model.nsite):
        if int(model.site_bodyid[s]) == palm_body and not np.any(model.site_pos[s]):
            return s
    raise ValueError(f"seam model: body {palm_body} (palm) has no site at its origin for the F/T sensor")


def add_seam_sensors(spec, compiled) -> None:
    """Add the seam's sensors to ``spec``, the spec ``compiled.mj_model`` was compiled from."""
    import mujoco

    m = compiled.mj_model
    obj = mujoco.mjtObj
    sens = mujoco.mjtSensor
    name = lambda t, i: mujoco.mj_id2name(m, t, int(i))  # noqa: E731
    role = np.asarray(compiled.geom_role)
    obj_body = name(obj.mjOBJ_BODY, compiled.obj_body)
    hand_data = _condata("FOUND", "FORCE", "DIST", "POS", "NORMAL", "TANGENT")
    env_data = _condata("FOUND", "FORCE")
    for g in np.nonzero((role >= 0) & (role <= 4))[0]:
        spec.add_sensor(type=sens.mjSENS_CONTACT, objtype=obj.mjOBJ_GEOM, objname=name(obj.mjOBJ_GEOM, g),
                        reftype=obj.mjOBJ_BODY, refname=obj_body, intprm=[hand_data, 0, HAND_SLOTS])  # fmt: skip
    for g in np.nonzero(role == 6)[0]:
        spec.add_sensor(type=sens.mjSENS_CONTACT, objtype=obj.mjOBJ_BODY, objname=obj_body,
                        reftype=obj.mjOBJ_GEOM, refname=name(obj.mjOBJ_GEOM, g), intprm=[env_data, 0, ENV_SLOTS])  # fmt: skip
    site = name(obj.mjOBJ_SITE, ft_site(m, compiled.palm_body))
    for kind in (sens.mjSENS_FORCE, sens.mjSENS_TORQUE, sens.mjSENS_FRAMEQUAT):
        spec.add_sensor(type=kind, objtype=obj.mjOBJ_SITE, objname=site)
    for b in range(1, m.nbody):
        for kind in (sens.mjSENS_FRAMEQUAT, sens.mjSENS_FRAMEANGACC):
            spec.add_sensor(type=kind, objtype=obj.mjOBJ_XBODY, objname=name(obj.mjOBJ_BODY, b))
    for j in range(m.njnt):
        if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
            b = name(obj.mjOBJ_BODY, m.jnt_bodyid[j])
            spec.add_sensor(type=sens.mjSENS_FRAMELINACC, objtype=obj.mjOBJ_XBODY, objname=b)


def check_joints(model) -> None:
    """The warm start is rebuilt for hinge and free joints, one per body.

    Raises:
        ValueError: another joint type, or a hinge body with more than one joint.
    """
    import mujoco

    for j in range(model.njnt):
        t = int(model.jnt_type[j])
        b = int(model.jnt_bodyid[j])
        if t not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_FREE)) or model.body_jntnum[b] != 1:
            raise ValueError(f"seam model: joint {j} (type {t}, body {b}): expected one hinge or free joint per body")


def copy_model_fields(src, dst) -> None:
    """Write every array, option and statistic of ``src`` into ``dst`` (the same spec plus sensors).

    Raises:
        ValueError: a field other than the sensors' differs in size (not the same structure).
    """
    for n in dir(src):
        if n.startswith("_"):
            continue
        a = getattr(src, n)
        if isinstance(a, (int, np.integer)) and not isinstance(a, bool):
            if n not in _SENSOR_SIZES and a != getattr(dst, n):
                raise ValueError(f"seam model: {n} = {getattr(dst, n)}, expected {a} (not the same structure)")
            continue
        if not isinstance(a, np.ndarray) or n.startswith(("name", "path", "sensor_")):
            continue
        b = getattr(dst, n)
        if a.shape != b.shape:
            raise ValueError(f"seam model: {n} has shape {b.shape}, expected {a.shape}")
        b[...] = a
    for group in ("opt", "stat"):
        s, d = getattr(src, group), getattr(dst, group)
        for n in dir(s):
            if n.startswith("_"):
                continue
            v = getattr(s, n)
            if callable(v):
                continue
            if isinstance(v, np.ndarray):
                getattr(d, n)[...] = v
            else:
                try:
                    setattr(d, n, v)
                except (AttributeError, TypeError):  # read-only views
                    pass


def build_seam_model(spec, compiled):
    """Newton's model (``compiled.mj_model``) with the seam sensors: ``spec`` (the spec it was compiled
    from) plus :func:`add_seam_sensors`, compiled, every other field copied from Newton's model."""
    check_joints(compiled.mj_model)
    add_seam_sensors(spec, compiled)
    model = spec.compile()
    copy_model_fields(compiled.mj_model, model)
    return model


__all__ = ["ENV_FIELDS", "ENV_SLOTS", "HAND_FIELDS", "HAND_SLOTS", "add_seam_sensors", "build_seam_model",
           "capture_compiled_specs", "copy_model_fields", "ft_site"]  # fmt: skip
