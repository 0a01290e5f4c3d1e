"""Predicted vs simulated outcomes of the margin sweep: python benchmarks/margin_sweep/analyze.py <sweep dir> [figure.png].

Prints the three agreement counts (capacity boundary vs the live margin's sign and vs the simulated
held; the slip/twist prediction vs held), a markdown table per (mass, friction) and the disagreements,
and draws the figure (default <sweep dir>/margin_boundary.png). Models:
wamhand_warp.tasks.case_study.margin_sweep (capacity boundary e*) and .margin_twist (slip and twist)."""

import sys

from wamhand_warp.tasks.case_study.margin_sweep import analyze_sweep


def pct(a):
    return f"{a['agree']} / {a['total']} variants ({100 * a['fraction']:.0f} %)"


out = analyze_sweep(sys.argv[1], figure=sys.argv[2] if len(sys.argv) > 2 else None)
print(f"capacity boundary e* = sign of the live grasp margin: {pct(out['agreement_live_margin'])}")
print(f"capacity boundary e* = simulated held:               {pct(out['agreement_capacity'])}")
print(f"slip/twist prediction = simulated held:              {pct(out['agreement'])}")
ex = sorted({r["person_excursion"] for r in out["rows"]})
cols = " / ".join(f"{100 * e:g}" for e in ex)
print(f"| mass [kg] | mu | e* [cm] | predicted held up to [cm] | held in sim at [cm] | not held at [cm] "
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
        print(f"| {m:g} | {mu:g} | {100 * out['limits'][i, j]:.2f} | {100 * hl:.2f} | {held} | {bad} | {tw} | {pt} | {mg} |")
for name in ("agreement", "agreement_capacity"):
    for r in out[name]["disagree"]:
        print(f"disagree ({name}): m {r['object_mass']:g} mu {r['friction']:g} e {100 * r['person_excursion']:g} cm: "
              f"sim held {r['held']} (twist {r['twist_deg']:.2f} deg, slip {1000 * (r['slip_m'] or 0):.1f} mm, "
              f"margin {r['grasp_margin_min']:.3f}), predicted held {r['predicted_held']} "
              f"(twist {r['predicted_twist_deg']:.2f} deg, slide {1000 * r['predicted_slide_m']:.1f} mm): {r['verdict']}")
