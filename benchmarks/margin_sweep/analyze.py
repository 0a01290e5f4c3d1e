"""Predicted boundary vs simulated outcomes of the margin sweep: python benchmarks/margin_sweep/analyze.py <sweep dir>.

Prints the agreement and a markdown table (mass x friction: predicted e*, simulated held excursions)
and writes <sweep dir>/margin_boundary.png (wamhand_warp.tasks.case_study.margin_sweep)."""

import sys

from wamhand_warp.tasks.case_study.margin_sweep import analyze_sweep

out = analyze_sweep(sys.argv[1])
a = out["agreement"]
print(f"prediction = simulation (held) on {a['agree']} / {a['total']} variants ({100 * a['fraction']:.0f} %)")
b = out["agreement_live_margin"]
if b["total"]:
    print(f"prediction = sign of the live grasp margin on {b['agree']} / {b['total']} variants ({100 * b['fraction']:.0f} %)")
print("| mass [kg] | mu | predicted e* [cm] | held in sim at [cm] | not held at [cm] | least live margin at 1 / 2 / 4 / 6 cm |")
print("|---|---|---|---|---|---|")
for i, m in enumerate(out["masses"]):
    for j, mu in enumerate(out["frictions"]):
        sel = [r for r in out["rows"] if r["object_mass"] == m and r["friction"] == mu]
        held = ", ".join(f"{100 * r['person_excursion']:g}" for r in sel if r["held"]) or "-"
        bad = ", ".join(f"{100 * r['person_excursion']:g}" for r in sel if not r["held"]) or "-"
        mg = " / ".join(f"{r['grasp_margin_min']:.2f}" if r["grasp_margin_min"] is not None else "-"
                        for r in sorted(sel, key=lambda r: r["person_excursion"]))
        print(f"| {m:g} | {mu:g} | {100 * out['limits'][i, j]:.2f} | {held} | {bad} | {mg} |")
for r in a["disagree"]:
    print("disagree:", r)
