"""The margin sweep's analysis: predicted vs simulated outcomes of a finished sweep, and its figure.

Owns the agreement count (:func:`agreement`), the predicted limit of ``held`` on an excursion grid
(:func:`held_limit`), the figure of outcomes over the predicted boundaries (:func:`plot_boundary`) and
the analysis of a sweep folder (:func:`analyze_sweep`, run by ``benchmarks/margin_sweep/analyze.py``).
The predictions are :mod:`wamhand_warp.margin_study.capacity` (capacity boundary) and
:mod:`wamhand_warp.margin_study.twist` (slip and twist).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["agreement", "analyze_sweep", "held_limit", "plot_boundary"]


def agreement(rows: list[dict], limits=None, predicted=None) -> dict:
    """Count the variants the prediction classifies as the simulation does. ``rows``: dicts with
    ``friction``, ``person_excursion``, ``object_mass`` and ``held`` (bool); the prediction is either
    ``limits``, a function ``(mass, friction) -> e*`` (held iff the excursion is below it), or
    ``predicted``, a function ``row -> bool``. Returns ``{"agree", "total", "fraction", "disagree": [rows]}``."""
    if (limits is None) == (predicted is None):
        raise ValueError("agreement: give exactly one of limits, predicted")
    if predicted is None:
        predicted = lambda r: r["person_excursion"] < limits(r["object_mass"], r["friction"])  # noqa: E731
    agree, bad = 0, []
    for r in rows:
        pred = bool(predicted(r))
        if bool(r["held"]) == pred:
            agree += 1
        else:
            bad.append({**r, "predicted_held": pred})
    n = len(rows)
    return {"agree": agree, "total": n, "fraction": agree / n if n else None, "disagree": bad}


def held_limit(twist: dict) -> np.ndarray:
    """The largest excursion [m] (M, F) predicted held on ``twist``'s excursion grid (:func:`predict_twist`
    of :mod:`~wamhand_warp.margin_study.twist`), interpolated linearly in the twist at the
    first crossing of 5 deg (0 when the smallest is not held, the grid's end when all are)."""
    from wamhand_warp.tasks.case_study.outcomes import TWIST_DEG

    ex, tw, held = np.asarray(twist["excursions"]), twist["twist_deg"], twist["held"]
    out = np.full(held.shape[:2], ex[-1])
    for i, j in np.ndindex(*out.shape):
        bad = np.nonzero(~held[i, j])[0]
        if bad.size == 0:
            continue
        k = bad[0]
        if k == 0:
            out[i, j] = 0.0
        elif tw[i, j, k] >= TWIST_DEG > tw[i, j, k - 1]:
            out[i, j] = ex[k - 1] + (ex[k] - ex[k - 1]) * (TWIST_DEG - tw[i, j, k - 1]) / (tw[i, j, k] - tw[i, j, k - 1])
        else:  # the slide, not the twist, crossed first
            out[i, j] = ex[k - 1]
    return out


def plot_boundary(rows: list[dict], masses, frictions, limits: np.ndarray, path: str | Path,
                  held_limits: np.ndarray | None = None) -> Path:  # fmt: skip
    """Outcomes (held / not held) over the predicted capacity boundary ``e*(mu)`` and, with
    ``held_limits`` (:func:`held_limit`), the predicted limit of ``held`` (twist < 5 deg), one panel per
    mass; points are labelled "simulated / predicted twist [deg]" where rows carry them, and a last
    panel compares the two twists."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from wamhand_warp.tasks.case_study.outcomes import TWIST_DEG

    masses = list(masses)
    with_twist = any(r.get("predicted_twist_deg") is not None and r.get("twist_deg") is not None for r in rows)
    ncol = len(masses) + int(with_twist)
    fig, axes = plt.subplots(1, ncol, figsize=(4.0 * ncol, 4.2), squeeze=False)
    top = max(7.0, float(np.nanmax(100 * np.minimum(limits, 0.07))))
    for i, (ax, m) in enumerate(zip(axes[0], masses)):
        ax.plot(frictions, 100 * limits[i], color="k", linewidth=1.2, label="capacity limit e* (no overload)")
        ax.fill_between(frictions, 0, 100 * limits[i], color="tab:green", alpha=0.12)
        if held_limits is not None:
            ax.plot(frictions, 100 * held_limits[i], color="tab:blue", linestyle="--", linewidth=1.4,
                    label=f"predicted held (twist < {TWIST_DEG:g} deg)")  # fmt: skip
            ax.fill_between(frictions, 100 * limits[i], np.maximum(100 * held_limits[i], 100 * limits[i]),
                            color="tab:blue", alpha=0.08)  # fmt: skip
        sel = [r for r in rows if abs(r["object_mass"] - m) < 1e-9]
        for held, mk, col, lab in ((True, "o", "tab:green", "held (sim)"), (False, "x", "tab:red", "not held (sim)")):
            pts = [(r["friction"], 100 * r["person_excursion"]) for r in sel if bool(r["held"]) == held]
            if pts:
                ax.scatter(*zip(*pts), marker=mk, color=col, label=lab, zorder=3)
        miss = [(r["friction"], 100 * r["person_excursion"]) for r in sel
                if r.get("predicted_held") is not None and bool(r["predicted_held"]) != bool(r["held"])]  # fmt: skip
        if miss:
            ax.scatter(*zip(*miss), marker="s", s=110, facecolors="none", edgecolors="k", linewidths=1.0,
                       label="prediction disagrees", zorder=4)  # fmt: skip
        for r in sel:
            if r.get("twist_deg") is not None and r.get("predicted_twist_deg") is not None:
                ax.annotate(f"{r['twist_deg']:.1f}/{r['predicted_twist_deg']:.1f}", (r["friction"], 100 * r["person_excursion"]),
                            textcoords="offset points", xytext=(4, 3), fontsize=6.5)  # fmt: skip
        ax.set_title(f"object mass {m:g} kg", fontsize=10)
        ax.set_xlabel("friction mu")
        ax.set_ylim(0, top)
        ax.grid(True, linewidth=0.4, alpha=0.6)
    axes[0][0].set_ylabel("person excursion [cm]")
    handles = {}
    for ax in axes[0][: len(masses)]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles.keys()), loc="lower center", ncol=len(handles), fontsize=7.5,
               frameon=False)  # fmt: skip
    if with_twist:
        ax = axes[0][-1]
        sim = np.array([r["twist_deg"] for r in rows if r.get("predicted_twist_deg") is not None], float)
        pre = np.array([r["predicted_twist_deg"] for r in rows if r.get("predicted_twist_deg") is not None], float)
        held = np.array([bool(r["held"]) for r in rows if r.get("predicted_twist_deg") is not None])
        ax.scatter(pre[held], sim[held], marker="o", color="tab:green", label="held (sim)")
        ax.scatter(pre[~held], sim[~held], marker="x", color="tab:red", label="not held (sim)")
        lo, hi = 0.2, max(100.0, float(np.nanmax(np.r_[pre, sim])) * 1.2)
        ax.plot([lo, hi], [lo, hi], color="0.5", linewidth=0.8, label="sim = predicted")
        ax.axhline(TWIST_DEG, color="tab:red", linewidth=0.8, linestyle=":")
        ax.axvline(TWIST_DEG, color="tab:blue", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_xlabel("predicted twist [deg] (slip + elastic)")
        ax.set_ylabel("simulated twist (max) [deg]")
        ax.set_title("twist: simulated vs predicted", fontsize=10)
        ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
        ax.legend(fontsize=6.5, loc="upper left")
    fig.suptitle("Margin sweep: simulated outcomes over the predicted boundaries"
                 + (" (labels: simulated / predicted twist [deg])" if with_twist else ""), fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 0.94))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def analyze_sweep(out_dir: str | Path, cfg=None, figure: str | Path | None = None) -> dict:
    """Predicted vs simulated outcomes of a finished margin sweep in ``out_dir`` (rows with
    ``param.friction``, ``param.person_excursion``, ``param.object_mass`` and ``success``).

    Returns ``{"rows"`` (each with the simulated and ``predicted_twist_deg`` / ``predicted_held``),
    ``"masses", "frictions", "limits"`` (the capacity boundary e* on the sweep's grid, the payload below
    the F/T sensor included; ``"limits_bare"`` without it), ``"held_limits"`` (the predicted limit of
    held), ``"agreement"`` (the twist prediction vs the simulated held), ``"agreement_capacity"`` (the
    capacity boundary vs the simulated held), ``"agreement_live_margin"}`` (the capacity boundary vs
    the sign of the least live grasp margin, the overload it predicts; ``_bare``: the same without the
    payload) and
    draws ``figure`` (default ``out_dir/margin_boundary.png``)."""
    from wamhand_warp.sweep.storage import load_results
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.margin_study.capacity import boundary, nominal_grasp
    from wamhand_warp.margin_study.twist import payload_boundary, predict_twist

    cfg = ExperimentCfg() if cfg is None else cfg
    rows = []
    for r in load_results(out_dir):
        held = r.get("success", r.get("held"))
        rows.append({"friction": float(r["param.friction"]), "person_excursion": float(r["param.person_excursion"]),
                     "object_mass": float(r["param.object_mass"]), "held": bool(held),
                     "grasp_margin_min": r.get("grasp_margin_min"), "twist_deg": r.get("object_twist_deg_max"),
                     "slip_m": r.get("object_slip_m"), "verdict": r.get("verdict"),
                     "variant": r.get("variant_id", r.get("id", r.get("variant")))})  # fmt: skip
    masses = sorted({r["object_mass"] for r in rows})
    fr = sorted({r["friction"] for r in rows})
    ex = sorted({r["person_excursion"] for r in rows})
    fine = np.linspace(min(fr), max(fr), 19)
    g = nominal_grasp(cfg)
    lim_fine = payload_boundary(cfg, masses, fine, g)
    lim_grid = payload_boundary(cfg, masses, fr, g)
    lim_bare = boundary(cfg, masses, fr, g)
    tw = predict_twist(cfg, masses, fr, ex, g)
    ex_fine = np.linspace(0.0025, max(0.07, max(ex)), 28)
    held_fine = held_limit(predict_twist(cfg, masses, fine, ex_fine, g))
    for r in rows:
        i, j, k = masses.index(r["object_mass"]), fr.index(r["friction"]), ex.index(r["person_excursion"])
        r.update(predicted_twist_deg=float(tw["twist_deg"][i, j, k]), predicted_slide_m=float(tw["slide_m"][i, j, k]),
                 predicted_held=bool(tw["held"][i, j, k]), predicted_overloaded=bool(tw["overloaded"][i, j, k]),
                 excursion_limit=float(lim_grid[i, j]))  # fmt: skip

    def limit(m, mu):
        return float(lim_grid[masses.index(m), fr.index(mu)])

    def limit_bare(m, mu):
        return float(lim_bare[masses.index(m), fr.index(mu)])

    # the boundary predicts the onset of overload: compare it also with the sign of the live margin
    live = [{**r, "held": r["grasp_margin_min"] > 0.0} for r in rows if r.get("grasp_margin_min") is not None]
    plot_boundary(rows, masses, fine, lim_fine, figure or Path(out_dir) / "margin_boundary.png", held_limits=held_fine)
    return {"rows": rows, "masses": masses, "frictions": fr, "limits": lim_grid, "limits_bare": lim_bare, "twist": tw,
            "held_limits": held_limit(predict_twist(cfg, masses, fr, ex_fine, g)),
            "agreement": agreement(rows, predicted=lambda r: r["predicted_held"]),
            "agreement_capacity": agreement(rows, limit), "agreement_live_margin": agreement(live, limit),
            "agreement_capacity_bare": agreement(rows, limit_bare),
            "agreement_live_margin_bare": agreement(live, limit_bare)}  # fmt: skip
