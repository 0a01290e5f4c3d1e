"""Sobol sensitivity designs: the Saltelli sample of a ``mode = "sobol"`` sweep and its problem for SALib.

A parameter's range is its distribution's ``[low, high]`` (``uniform``, ``grid``; a ``list``: its
smallest to its largest value); ``loguniform`` is sampled uniformly in ``log``. The design is SALib's
Saltelli extension of a scrambled Sobol sequence (Saltelli 2002; Saltelli et al. 2010,
Comput Phys Commun 181:259-270) without second-order terms: ``samples`` x (D + 2) points, ordered in
blocks of D + 2 (A, AB_1 .. AB_D, B), which :func:`sobol_indices` reads back in the same order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def param_bounds(params: Sequence[Any]) -> list[tuple[float, float, bool]]:
    """``(low, high, log)`` per parameter (a ``ParamValues``); ``ValueError`` when a range is empty."""
    out = []
    for p in params:
        if p.kind == "list":
            lo, hi = float(min(p.values)), float(max(p.values))
        else:
            lo, hi = float(p.low), float(p.high)
        if not hi > lo:
            raise ValueError(f"{p.name}: sobol mode needs a range low < high (uniform(a,b), grid(a,b,n) or a list "
                             f"of two or more values), got [{lo:g}, {hi:g}]")  # fmt: skip
        log = p.kind == "loguniform"
        out.append((math.log(lo), math.log(hi), True) if log else (lo, hi, False))
    return out


def problem(params: Sequence[Any]) -> dict[str, Any]:
    """SALib's problem dict of the sweep's parameters (bounds in log where loguniform)."""
    b = param_bounds(params)
    return {"num_vars": len(b), "names": [p.name for p in params], "bounds": [[lo, hi] for lo, hi, _ in b]}


def saltelli_table(params: Sequence[Any], samples: int, seed: int) -> np.ndarray:
    """(samples * (D + 2), D) parameter values of the Saltelli design (scrambled, seeded)."""
    import warnings

    from SALib.sample import sobol as sobol_sample

    with warnings.catch_warnings():  # SALib warns that a sample count is not a power of 2; the docs say so
        warnings.simplefilter("ignore")
        x = sobol_sample.sample(problem(params), int(samples), calc_second_order=False, scramble=True, seed=int(seed))
    for j, (_, _, log) in enumerate(param_bounds(params)):
        if log:
            x[:, j] = np.exp(x[:, j])
    return x


def sobol_indices(params: Sequence[Any], y: np.ndarray, *, seed: int = 0, resamples: int = 200) -> dict[str, Any]:
    """First-order (S1) and total (ST) Sobol indices of output ``y`` (one value per design point, in
    the design's order) with their 95 % bootstrap confidence intervals, per parameter.

    Returns ``{name: {"S1", "S1_ci": [lo, hi], "ST", "ST_ci": [lo, hi]}}`` and ``"variance"``; indices
    are None where ``y`` has no variance (every point alike: nothing to attribute) or is not finite."""
    from SALib.analyze import sobol as sobol_analyze

    y = np.asarray(y, dtype=np.float64)
    names = [p.name for p in params]
    var = float(np.var(y)) if y.size and np.all(np.isfinite(y)) else float("nan")
    empty = {n: {"S1": None, "S1_ci": None, "ST": None, "ST_ci": None} for n in names}
    if not (var > 1e-15):
        return {"variance": None if math.isnan(var) else var, "indices": empty}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sobol_analyze.analyze(problem(params), y, calc_second_order=False, num_resamples=resamples,
                                    conf_level=0.95, seed=int(seed))  # fmt: skip
    out = {}
    for j, n in enumerate(names):
        s1, c1, st, ct = (float(res[k][j]) for k in ("S1", "S1_conf", "ST", "ST_conf"))
        out[n] = {"S1": s1, "S1_ci": [s1 - c1, s1 + c1], "ST": st, "ST_ci": [st - ct, st + ct]}
    return {"variance": var, "indices": out}
