"""Predicted boundary vs simulated outcomes of the margin sweep: python benchmarks/margin_sweep/analyze.py <sweep dir>.

Prints the agreement and a markdown table (mass x friction: predicted e*, simulated held excursions)
and writes <sweep dir>/margin_boundary.png (wamhand_warp.tasks.case_study.margin_sweep)."""

import sys

from wamhand_warp.tasks.case_study.margin_sweep import analyze_sweep

out = analyze_sweep(sys.argv[1])
a = out["agreement"]
print(f"prediction = simulation on {a['agree']} / {a['total']} variants ({100 * a['fraction']:.0f} %)")
print("| mass [kg] | mu | predicted e* [cm] | held in sim at [cm] | not held at [cm] |")
print("|---|---|---|---|---|")
for i, m in enumerate(out["masses"]):
    for j, mu in enumerate(out["frictions"]):
        sel = [r for r in out["rows"] if r["object_mass"] == m and r["friction"] == mu]
        held = ", ".join(f"{100 * r['person_excursion']:g}" for r in sel if r["held"]) or "-"
        bad = ", ".join(f"{100 * r['person_excursion']:g}" for r in sel if not r["held"]) or "-"
        print(f"| {m:g} | {mu:g} | {100 * out['limits'][i, j]:.2f} | {held} | {bad} |")
for r in a["disagree"]:
    print("disagree:", r)
