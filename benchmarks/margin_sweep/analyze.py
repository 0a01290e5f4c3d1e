"""Predicted vs simulated outcomes of the margin sweep:
python benchmarks/margin_sweep/analyze.py <sweep dir> [figure.png] [--ablations].

Prints the three agreement counts (capacity boundary vs the live margin's sign and vs the simulated
held; the slip/twist prediction vs held), a markdown table per (mass, friction) and the disagreements,
and draws the figure (default <sweep dir>/margin_boundary.png). --ablations also counts the agreement
with each part of the twist model switched off or its ESTIMATE compliance halved / doubled. Models:
wamhand_warp.margin_study.capacity (capacity boundary e*), .twist (slip and twist),
.analysis (this analysis)."""

import sys

from wamhand_warp.margin_study.analysis import analyze_sweep


def pct(a):
    return f"{a['agree']} / {a['total']} variants ({100 * a['fraction']:.0f} %)"


args = [a for a in sys.argv[1:] if not a.startswith("--")]
out = analyze_sweep(args[0], figure=args[1] if len(args) > 1 else None)
print(f"capacity boundary e* (bare wrist) = sign of the live grasp margin: {pct(out['agreement_live_margin_bare'])}")
print(f"capacity boundary e* (bare wrist) = simulated held:               {pct(out['agreement_capacity_bare'])}")
print(f"capacity boundary e* (with payload) = sign of the live grasp margin: {pct(out['agreement_live_margin'])}")
print(f"capacity boundary e* (with payload) = simulated held:               {pct(out['agreement_capacity'])}")
print(f"slip/twist prediction = simulated held:                            {pct(out['agreement'])}")
ex = sorted({r["person_excursion"] for r in out["rows"]})
cols = " / ".join(f"{100 * e:g}" for e in ex)
print(f"| mass [kg] | mu | e* bare / with payload [cm] | predicted held up to [cm] | held in sim at [cm] | not held at [cm] "
      f"| sim twist at {cols} cm [deg] | predicted twist [deg] | least live margin |")
print("|---|---|---|---|---|---|---|---|---|")
for i, m in enumerate(out["masses"]):
    for j, mu in enumerate(out["frictions"]):
        sel = sorted((r for r in out["rows"] if r["object_mass"] == m and r["friction"] == mu), key=lambda r: r["person_excursion"])
        held = ", ".join(f"{100 * r['person_excursion']:g}" for r in sel if r["held"]) or "-"
        bad = ", ".join(f"{100 * r['person_excursion']:g}" for r in sel if not r["held"]) or "-"
        fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
        tw = " / ".join(fmt(r["twist_deg"], ".1f") for r in sel)
        pt = " / ".join(("**" if r["predicted_held"] != r["held"] else "") + fmt(r["predicted_twist_deg"], ".1f")
                        + ("**" if r["predicted_held"] != r["held"] else "") for r in sel)
        mg = " / ".join(fmt(r["grasp_margin_min"], ".2f") for r in sel)
        hl = out["held_limits"][i, j] if out["held_limits"] is not None else float("nan")
        print(f"| {m:g} | {mu:g} | {100 * out['limits_bare'][i, j]:.2f} / {100 * out['limits'][i, j]:.2f} | {100 * hl:.2f} | {held} | {bad} | {tw} | {pt} | {mg} |")
for name in ("agreement", "agreement_capacity", "agreement_live_margin_bare", "agreement_live_margin"):
    for r in out[name]["disagree"]:
        print(f"disagree ({name}): m {r['object_mass']:g} mu {r['friction']:g} e {100 * r['person_excursion']:g} cm: "
              f"sim {'live margin > 0' if 'live' in name else 'held'} {r['held']} (twist {r['twist_deg']:.2f} deg, slip {1000 * (r['slip_m'] or 0):.1f} mm, "
              f"margin {r['grasp_margin_min']:.3f}), predicted held {r['predicted_held']} "
              f"(twist {r['predicted_twist_deg']:.2f} deg, slide {1000 * r['predicted_slide_m']:.1f} mm): {r['verdict']}")
rows = out["rows"]
close = [r for r in rows if abs(r["predicted_twist_deg"] - 5.0) < 1.0]
print(f"predictions within 1 deg of the 5 deg threshold: {len(close)}: "
      + "; ".join(f"m {r['object_mass']:g} mu {r['friction']:g} e {100 * r['person_excursion']:g} cm "
                  f"(predicted {r['predicted_twist_deg']:.2f}, sim {r['twist_deg']:.2f})" for r in close))
live = [r for r in rows if r["grasp_margin_min"] is not None]
ov = sum(bool(r["predicted_overloaded"]) == (r["grasp_margin_min"] < 0.0) for r in live)
print(f"twist model's overload (a pulse slips) = live margin < 0: {ov} / {len(live)}")
if "--ablations" in sys.argv:
    import numpy as np

    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.margin_study.analysis import agreement
    from wamhand_warp.margin_study.capacity import nominal_grasp
    from wamhand_warp.margin_study.twist import PAD_COMPLIANCE_DEG_PER_NM as C, predict_twist

    cfg = ExperimentCfg()
    g = nominal_grasp(cfg)
    ex = sorted({r["person_excursion"] for r in rows})
    for label, kw in (("full model", {}), ("no payload below the sensor", {"payload": False}),
                      ("one-sided (no slip back under the rebound)", {"two_sided": False}),
                      ("no elastic twist", {"pad_compliance": 0.0}), ("elastic compliance x 0.5", {"pad_compliance": 0.5 * C}),
                      ("elastic compliance x 2", {"pad_compliance": 2.0 * C}),
                      ("no payload, one-sided, no elastic", {"payload": False, "two_sided": False, "pad_compliance": 0.0})):
        tw = predict_twist(cfg, out["masses"], out["frictions"], ex, g, **kw)

        def at(r, key, tw=tw):
            i, j = out["masses"].index(r["object_mass"]), out["frictions"].index(r["friction"])
            return tw[key][i, j, ex.index(r["person_excursion"])]

        a = agreement(rows, predicted=lambda r: bool(at(r, "held")))
        err = np.log([max(at(r, "twist_deg"), 1e-3) / r["twist_deg"] for r in rows if r["twist_deg"] < 10])
        print(f"ablation {label}: {pct(a)}; twist ratio predicted / sim where sim < 10 deg: median "
              f"{np.exp(np.median(err)):.2f}, range {np.exp(err.min()):.2f}-{np.exp(err.max()):.2f}")
