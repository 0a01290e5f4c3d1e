"""The case study's short sweep names (``wamhand sweep --param friction=...``): aliases of its config
keys, with the ranges a sweep may take and how each applies (a factor, a 6-vector's force or torque
part). Any other dotted key of :class:`~wamhand_warp.tasks.case_study.cfg.ExperimentCfg` may be swept
too, by its full name (its range from the field's ``Bounds``)."""

from __future__ import annotations

import math

from wamhand_warp.sweep.spec import SweepParam

#: name -> SweepParam (the registry of the case study's sweep names).
SWEEP_PARAMS: dict[str, SweepParam] = {
    p.name: p
    for p in (
        SweepParam("object_mass", ("scene.object_mass",), 0.01, 5.0, "kg", "object mass"),
        SweepParam("friction", ("scene.friction",), 0.05, 2.0, "-",
                   "pad/object friction coefficient (sliding, and the pads' torsion with it)"),
        SweepParam("link_friction", ("scene.link_friction",), 0.05, 2.0, "-",
                   "object/hand-link friction coefficient (palm, knuckles, links)"),
        SweepParam("table_friction", ("scene.table_friction",), 0.05, 2.0, "-",
                   "object/table and object/floor friction coefficient"),
        SweepParam("push_amplitude", ("scenario.push.amplitude_scale",), 0.0, 5.0, "x",
                   "factor on the person's push forces"),
        SweepParam("push_yaw", ("scenario.push.yaw",), -math.pi, math.pi, "rad",
                   "rotation of the push directions about base z"),
        SweepParam("person_excursion", ("scenario.person.excursion",), 0.0, 0.2, "m",
                   "peak excursion of the person's hand target (arm model)"),
        SweepParam("person_stiffness", ("scenario.person.stiffness",), 10.0, 5000.0, "N/m",
                   "the person's arm endpoint stiffness (arm model)"),
        SweepParam("person_damping", ("scenario.person.damping",), 0.0, 200.0, "N s/m",
                   "the person's arm endpoint damping (arm model)"),
        SweepParam("tactile_rate", ("sensors.tactile_rate_hz",), 5.0, 1000.0, "Hz", "tactile sample rate"),
        SweepParam("tactile_noise", ("sensors.tactile_noise_sigma_n_cm2",), 0.0, 2.0, "N/cm^2",
                   "tactile cell noise sigma"),
        SweepParam("ft_bias_force", ("sensors.ft_bias",), -20.0, 20.0, "N",
                   "F/T bias on each force axis (torques 0)", "force3"),
        SweepParam("ft_bias_torque", ("sensors.ft_bias",), -1.0, 1.0, "N m",
                   "F/T bias on each torque axis (forces 0)", "torque3"),
        SweepParam("ft_noise", ("sensors.ft_noise_sigma",), 0.0, 50.0, "x", "factor on the F/T noise sigma",
                   "scale"),
        SweepParam("impedance_stiffness",
                   ("controller.impedance.stiffness_p", "controller.impedance.stiffness_o"),
                   0.05, 20.0, "x", "factor on the wrist impedance K_p and K_o", "scale"),
        SweepParam("impedance_damping", ("controller.impedance.damping",), 0.05, 20.0, "x",
                   "factor on the wrist impedance K_d", "scale"),
        SweepParam("planner_gain", ("controller.planner.force_gain", "controller.planner.integral_gain"),
                   0.05, 20.0, "x", "factor on the finger planner's C_f and C_I", "scale"),
        SweepParam("internal_force", ("scenario.grasp.desired_normal_forces",), 0.1, 5.0, "x",
                   "factor on the desired normal (internal) forces", "scale"),
    )
}  # fmt: skip

__all__ = ["SWEEP_PARAMS"]
