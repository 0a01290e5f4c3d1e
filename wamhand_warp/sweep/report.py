"""``wamhand sweep report DIR``: the statistics of a sweep folder as report.json, report.md and figures.

What it holds (:mod:`~wamhand_warp.sweep.stats` computes it): the held fraction of every cell with
its 95 % Wilson interval; the mean and a 95 % bootstrap interval of twist, slip, y error and least
grasp margin per cell; main effects per parameter; for a ``mode = "sobol"`` sweep the first-order and
total Sobol indices of held and of twist with their 95 % intervals; for two or more parameters the map
of the held fraction over the first two with its 50 % contour (and the task's analytic boundary where
it declares one). Rows added by ``wamhand sweep refine`` count as cells of their own (never in the
Sobol indices: those need the design's points alone).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from wamhand_warp.sweep import stats
from wamhand_warp.sweep.spec import SweepSpec

#: ``boundary(a, b, xs) -> {"label", "y": [...]} | None``: the task's analytic held/not-held boundary
#: of parameter ``b`` as a function of ``a`` (at the values ``xs``), where it has one.
Boundary = Callable[[str, str, np.ndarray], "dict[str, Any] | None"]


def _value_text(v, spec: str) -> str:
    """A parameter value in a table or a tick: a number by ``spec``, a boolean / choice / tuple as its text."""
    return format(v, spec) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _clean(value):
    """JSON-safe: NaN/inf -> None, numpy scalars and arrays -> Python."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def build_report(rows: list[dict[str, Any]], spec: SweepSpec, *, map_params: tuple[str, str] | None = None,
                 boundary: Boundary | None = None) -> dict[str, Any]:  # fmt: skip
    """The report's numbers (report.json's content, before the figures' paths)."""
    names = list(spec.names)
    rep: dict[str, Any] = {"variants": len(rows), "parameters": names, "mode": spec.mode,
                           "replicates": spec.replicates, "vary": list(spec.vary),
                           "refined_variants": sum(1 for r in rows if int(r.get("point", 0)) >= spec.point_count)}  # fmt: skip
    rep["cells"] = stats.cells(rows, names)
    rep["main_effects"] = stats.main_effects(rows, names)  # distinct values if <= 12, else 6 bins
    if spec.mode == "sobol":
        from wamhand_warp.sweep.design import sobol_indices

        y = stats.sobol_outputs(rows, spec.point_count)
        rep["sobol"] = {"base_samples": spec.samples, "design_points": spec.point_count,
                        "held": sobol_indices(spec.params, y["held"], seed=spec.seed),
                        "twist": sobol_indices(spec.params, y["twist"], seed=spec.seed)}  # fmt: skip
    if len(names) >= 2:
        a, b = map_params or (names[0], names[1])
        m = stats.held_map(rows, a, b)
        rep["map"] = {"x": a, "y": b, "kind": m["kind"]}
        if m["kind"] != "empty":
            rep["map"]["contour_50"] = contour_50(m)
            if boundary is not None:
                line = boundary(a, b, np.asarray(m["xs"]))
                if line is not None:
                    rep["map"]["analytic_boundary"] = {"label": line["label"], "x": list(m["xs"]), "y": list(line["y"])}
    return rep


def contour_50(m: dict[str, Any]) -> list[list[list[float]]]:
    """The polylines where the map's held fraction crosses 0.5 ([[x, y], ...] each; [] if it never does)."""
    frac = np.asarray(m["fraction"], dtype=np.float64)
    if frac.ndim != 2 or min(frac.shape) < 2 or not (np.nanmin(frac) < 0.5 < np.nanmax(frac)):
        return []
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    try:
        cs = ax.contour(m["xs"], m["ys"], frac, levels=[0.5])
        return [seg.tolist() for seg in cs.allsegs[0] if len(seg) >= 2]
    finally:
        plt.close(fig)


def write_report(out_dir: str | os.PathLike, rows: list[dict[str, Any]], spec: SweepSpec, *,
                 map_params: tuple[str, str] | None = None, boundary: Boundary | None = None,
                 warn: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Write ``report.json``, ``report.md`` and ``figures/report_*.png`` in ``out_dir``; returns the report.

    A figure that fails is left out with a warning naming it (``warn``); the numbers are written first."""
    from wamhand_warp import config
    from wamhand_warp.sweep import report_figures

    out = Path(out_dir)
    rep = build_report(rows, spec, map_params=map_params, boundary=boundary)
    rep["figures"] = []
    config.write_text_atomic(out / "report.json", json.dumps(_clean(rep), indent=1) + "\n")
    for name, draw in report_figures.FIGURES.items():
        path = out / "figures" / f"report_{name}.png"
        try:
            if draw(rep, rows, path):
                rep["figures"].append(str(path.relative_to(out)))
        except Exception as exc:  # noqa: BLE001 - a figure is a view of the numbers, never their end
            if warn is not None:
                warn(f"figure {path} not drawn ({type(exc).__name__}: {' '.join(str(exc).split())[:160]})")
    config.write_text_atomic(out / "report.json", json.dumps(_clean(rep), indent=1) + "\n")
    config.write_text_atomic(out / "report.md", markdown(rep))
    return rep


def _ci(ci, fmt: str = ".3g") -> str:
    return "-" if ci is None else f"[{ci[0]:{fmt}}, {ci[1]:{fmt}}]"


def _num(v, fmt: str = ".3g") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{fmt}}"


def markdown(rep: dict[str, Any]) -> str:
    """report.md: the same numbers as report.json, as tables."""
    names = rep["parameters"]
    lines = [f"# Sweep report: {rep['variants']} variants, mode {rep['mode']}, {rep['replicates']} replicate(s) "
             f"(vary: {', '.join(rep['vary']) or 'none'})", ""]  # fmt: skip
    if rep["refined_variants"]:
        lines += [f"{rep['refined_variants']} variants were added by `wamhand sweep refine`.", ""]
    lines += ["## Cells", "", "Held = held and not diverged, over the judged rows; 95 % Wilson interval. "
              "Means with 95 % bootstrap intervals (BCa) over the cell's rows.", ""]  # fmt: skip
    head = names + ["held", "held 95 %", "twist [deg]", "slip [mm]", "y error [mm]", "least margin"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in rep["cells"]:
        def m(name, scale=1.0):
            d = c[name]
            if d["mean"] is None:
                return "-"
            if d["ci"] is None:
                return f"{d['mean'] * scale:.3g}"
            return f"{d['mean'] * scale:.3g} {_ci([d['ci'][0] * scale, d['ci'][1] * scale])}"
        held = f"{c['held']}/{c['judged']}"
        lines.append("| " + " | ".join([_value_text(c['params'][n], ".4g") for n in names]
                                       + [held, _ci(c["held_ci"], ".2f"), m("twist"), m("slip", 1e3), m("y_error", 1e3),
                                          m("least_margin")]) + " |")  # fmt: skip
    lines += ["", "## Main effects", "", "Marginal means over every other parameter; range = largest minus smallest.", ""]
    lines += ["| parameter | held range | twist range [deg] | levels (held fraction / twist) |", "|---|---|---|---|"]
    for n, e in rep["main_effects"].items():
        lv = "; ".join(f"{x['label']}: {_num(x['held_fraction'], '.2f')} / {_num(x['twist_mean'])}" for x in e["levels"])
        lines.append(f"| {n} | {_num(e['held_range'], '.2f')} | {_num(e['twist_range'])} | {lv} |")
    if "sobol" in rep:
        s = rep["sobol"]
        lines += ["", "## Sobol indices", "", f"Saltelli design, {s['base_samples']} base samples, {s['design_points']} points; "
                  "S1 first-order, ST total, 95 % bootstrap intervals (SALib).", ""]  # fmt: skip
        lines += ["| output | parameter | S1 | S1 95 % | ST | ST 95 % |", "|---|---|---|---|---|---|"]
        for out in ("held", "twist"):
            if s[out]["variance"] is None:
                lines.append(f"| {out} | - | no variance: every design point alike | | | |")
                continue
            for n, d in s[out]["indices"].items():
                lines.append(f"| {out} | {n} | {_num(d['S1'])} | {_ci(d['S1_ci'])} | {_num(d['ST'])} | {_ci(d['ST_ci'])} |")
    if "map" in rep:
        mp = rep["map"]
        seg = mp.get("contour_50", [])
        lines += ["", "## Held-fraction map", "", f"{mp['y']} over {mp['x']} ({mp['kind']}); the 50 % contour: "
                  + (f"{len(seg)} line(s), {sum(len(s) for s in seg)} points" if seg else "none (the fraction never crosses 0.5)")]  # fmt: skip
        if "analytic_boundary" in mp:
            lines.append(f"Analytic boundary: {mp['analytic_boundary']['label']}.")
    if rep.get("figures"):
        lines += ["", "## Figures", ""] + [f"- {f}" for f in rep["figures"]]
    return "\n".join(lines) + "\n"
