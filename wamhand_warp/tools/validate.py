"""Physics cross-checks of the real robot model, scene and controller blocks (``wamhand validate``).

Each check computes one number from the real WAM / BH8-280 (``robot.py``), the generated MJCF, the
Newton scene or a controller block, and compares it with an answer obtained independently (the DH
table, finite differences of the NumPy kinematics, the published mass properties, the simulator's
joint wrench, a closed-form linear response). Each would fail if the equation behind it were wrong.

    results = run_validation(quick=False)   # list[CheckResult]
    print(format_table(results))

``quick=True`` shortens the simulator checks (h_comp cross-check on a shorter trajectory, one F/T
orientation) and skips the 5 s closed loop and the grasp breakaway fixtures (4.5 s each, 3 of them
for solver independence), for the test suite.

Comparison kinds (``CheckResult.bound``): ``"<="`` the measured error must not exceed the tolerance;
``">="`` the measured value must reach it (a ratio, a smallest eigenvalue); ``"=="`` equality (a rank).
"""

from __future__ import annotations

import time

import numpy as np

from wamhand_warp.tools.checks import CheckResult, format_table
from wamhand_warp.tools.checks_control import (
    check_clik,
    check_closed_loop,
    check_grasp,
    check_impedance,
    check_planner,
    check_soft_contact,
    check_torqueswitch,
)
from wamhand_warp.tools.checks_grasp import check_breakaway, check_solver_independence
from wamhand_warp.tools.checks_model import (
    check_arm_kinematics,
    check_ft_sensor,
    check_hand_model,
    check_hcomp,
    check_mjcf_tool_plate,
)

__all__ = ["CheckResult", "format_table", "run_validation"]




def run_validation(quick: bool = False, echo=print) -> list[CheckResult]:
    """Run the physics cross-checks; return one CheckResult per measured quantity.

    Args:
        quick: shorten the simulator checks (h_comp over 0.8 s, one F/T orientation) and skip the
            5 s closed loop.
        echo: called with one progress line per check group (``None``: silent).
    """
    import warp as wp

    wp.config.quiet = True
    rng = np.random.default_rng(20240611)
    groups = [
        ("MJCF vs DH table", lambda: check_mjcf_tool_plate(rng)),
        ("arm kinematics", lambda: check_arm_kinematics(rng)),
        ("hand model", lambda: check_hand_model(rng)),
        ("h_comp vs simulator", (lambda: check_hcomp(steps=800, start=400, every=20)) if quick else check_hcomp),
        ("F/T sensor", (lambda: check_ft_sensor(rng, orientations=1, settle_steps=1000)) if quick
         else (lambda: check_ft_sensor(rng))),
        ("grasp matrix", check_grasp),
        ("impedance", check_impedance),
        ("CLIK", check_clik),
        ("planner", check_planner),
        ("soft-finger pad contact", check_soft_contact),
        ("TorqueSwitch", check_torqueswitch),
    ]  # fmt: skip
    if not quick:
        groups.append(("closed loop", check_closed_loop))
        shared: dict = {}
        groups.append(("grasp breakaway vs analytic capacity", lambda: check_breakaway(out=shared)))
        groups.append(("breakaway solver independence", lambda: check_solver_independence(base=shared.get("base"))))
    results: list[CheckResult] = []
    for label, fn in groups:
        t0 = time.perf_counter()
        out = fn()
        results.extend(out)
        if echo is not None:
            status = "ok" if all(r.passed for r in out) else "FAIL"
            echo(f"{label}: {status} ({time.perf_counter() - t0:.1f} s)")
    return results
