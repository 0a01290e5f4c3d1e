"""Checks of a resolved case-study config against this machine and the robot, before any build and
before any output folder is made.

The declared ranges of the config fields (:mod:`wamhand_warp.config`) are checked when the config is
built; what they cannot know is checked here, each refusal one ``ValueError`` line naming the key,
the value and what is allowed:

- :func:`check_device`: a ``cuda`` device exists (Warp's device count; the CUDA driver's own warning
  is kept off the terminal);
- :func:`check_setup`: the set-up of the case study (NumPy): the object's mesh file is a solid the
  hand can take (``scene.object_mesh``), the fingers can close on the object (``scene.object_size``) and the arm's IK reaches the palm pose within the joint stops
  (``scene.palm_position``). The IK is cached per scene, so the build that follows reuses it.
"""

from __future__ import annotations

import contextlib
import os

from wamhand_warp.tasks.case_study.cfg import ExperimentCfg


@contextlib.contextmanager
def _silenced_fds():
    """Send the process's stdout/stderr file descriptors to /dev/null (the CUDA driver prints from C)."""
    saved = []
    try:
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # pragma: no cover
        yield
        return
    try:
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(null, fd)
            except OSError:  # pragma: no cover - no such descriptor
                pass
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


def cuda_device_count() -> int:
    """Number of CUDA devices Warp sees (0 without a driver); initializes Warp quietly."""
    import warp as wp

    wp.config.quiet = True
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    with _silenced_fds():
        wp.init()
    return int(wp.get_cuda_device_count())


def check_device(device: str, key: str = "sim.device") -> None:
    """Refuse a ``cuda`` / ``cuda:N`` device this machine does not have (``cpu`` always passes)."""
    if device == "cpu":
        return
    count = cuda_device_count()
    index = 0 if device == "cuda" else int(device.split(":", 1)[1])
    if count == 0:
        raise ValueError(f"{key}: {device!r} needs a CUDA GPU and this machine has none (no CUDA driver); allowed here: cpu")
    if index >= count:
        allowed = ", ".join(["cpu", "cuda"] + [f"cuda:{i}" for i in range(count)])
        raise ValueError(f"{key}: expected one of {allowed} on this machine, got {device!r}")


def check_setup(cfg: ExperimentCfg) -> None:
    """Solve the case study's set-up (finger contact angles, arm IK; NumPy, cached) and refuse a
    config whose object the hand cannot grasp or whose palm pose the arm cannot reach."""
    from wamhand_warp.model import grasp_geometry, robot
    from wamhand_warp.model.scene import check_object, initial_configuration
    from wamhand_warp.tasks.case_study.scenario import scene_for_scenario

    if cfg.scene.object_shape != "box":  # the mesh file and the pads on the body's surface
        check_object(cfg.scene)
    check_handle_point(cfg)
    half = 0.5 * cfg.scene.object_size[1]
    try:
        for f in range(robot.FINGER_COUNT if cfg.scene.object_shape == "box" else 0):
            grasp_geometry.finger_contact_angle(f, half)
    except ValueError as exc:
        raise ValueError(f"scene.object_size: the fingers cannot close on a {cfg.scene.object_size[1]:g} m wide "
                         f"object ({exc})") from None  # fmt: skip
    try:
        initial_configuration(scene_for_scenario(cfg.scenario, cfg.scene))
    except ValueError as exc:
        if not str(exc).startswith("arm IK"):  # the scene the scenario derives (e.g. its table height)
            raise ValueError(f"scenario.{exc}") from None
        raise ValueError(
            f"scene.palm_position: {tuple(cfg.scene.palm_position)} m at yaw scenario.motion.initial_yaw = "
            f"{cfg.scenario.motion.initial_yaw:g} rad is not reachable within the arm's joint stops ({exc})"
        ) from None


def check_handle_point(cfg: ExperimentCfg) -> None:
    """Refuse a grab point (``scenario.person.handle_point``) that is not on the object: more than
    ``object_mesh.GRAB_TOLERANCE`` from its surface (outside, or that deep inside), when a person pushes."""
    from wamhand_warp.model.object_mesh import GRAB_TOLERANCE, surface_distance

    sc = cfg.scenario
    if sc.person.model == "none" or not sc.push.enabled:
        return
    d = float(surface_distance(cfg.scene, sc.person.handle_point))
    if abs(d) > GRAB_TOLERANCE:
        where = "outside" if d > 0 else "inside"
        raise ValueError(f"scenario.person.handle_point: {tuple(sc.person.handle_point)} m is {abs(d):.3g} m {where} the "
                         f"object's surface (shape {cfg.scene.object_shape!r}, handle {'on' if cfg.scene.handle else 'off'}); "
                         f"expected within {GRAB_TOLERANCE:g} m of it, where a hand can hold it")  # fmt: skip


def check_before_build(cfg: ExperimentCfg) -> None:
    """Every check of :mod:`preflight` (device first: it is the cheapest to fix)."""
    check_device(cfg.sim.device)
    check_setup(cfg)
