"""The paper's controller blocks switched off one at a time on the default case study.

``python benchmarks/ablation.py [--seeds 8] [--duration 40]``: for each row of :data:`BLOCKS` (the
default, then one block off), one batch of ``--seeds`` worlds that differ only in the person's push
seed (0 .. seeds-1; seed 0 is the default run's, sensor-noise key 0 in every world), one multi-world
run each. Writes ``benchmarks/ablation/results.json`` (every world's metrics) and the table between
the ``<!-- ablation -->`` markers of ``benchmarks/RESULTS.md``.

Columns: held (fraction of the worlds), in-hand twist (median and max over worlds) [deg], slip (max)
[mm], y error (max, the stiff axis) [mm], peak interaction force (median of each world's largest
|force| the wrist filter sees in the free motion, 24 s to the table contact at 32 s) [N], carry-phase force RMS error (median over worlds of the
mean over the three fingers, 24-40 s) [N].
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "ablation"
RESULTS_MD = ROOT / "benchmarks" / "RESULTS.md"
MARK_BEGIN, MARK_END = "<!-- ablation -->", "<!-- /ablation -->"

#: (row name, the block switched off, its overrides).
BLOCKS = [
    ("all blocks on (the paper)", "-", []),
    ("hand-dynamics compensation off", "h_comp (25)", ["controller.h_comp_mode=off"]),
    ("internal-force regulation off", "grasp (20)-(21) + planner (22): fixed finger torques",
     ["controller.force_regulation=false"]),
    ("integral force term off", "planner (22), C_I = 0", ["controller.planner.integral_gain=[0.0,0.0,0.0]"]),
    ("tactile normals off", "contact normals from the pads -> nominal", ["controller.contact_normals=nominal"]),
    ("wrist compliance off", "impedance (23)-(24): selection all 0", ["scenario.motion.wrist_selection=[0,0,0,0,0,0]"]),
]


def run_block(overrides: list[str], seeds: int, duration: float) -> list[dict]:
    """One batch: ``seeds`` worlds of the case study with these overrides, person seeds 0 .. seeds-1."""
    from wamhand_warp import config
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.variants import PERSON_SEED_PATH, batch_of_variants

    base = config.apply_overrides(ExperimentCfg(), [*overrides, f"duration={duration}"])
    variants = [config.replace_path(base, PERSON_SEED_PATH, s) for s in range(seeds)]
    case = batch_of_variants(base, variants, keys=[0] * seeds)
    worlds = case.run()["summary"]["worlds"]
    for s, w in zip(range(seeds), worlds):
        w["person_seed"] = s
    return worlds


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def _max(xs):
    xs = [x for x in xs if x is not None]
    return max(xs) if xs else None


def row_stats(worlds: list[dict]) -> dict:
    judged = [w["held"] for w in worlds if w["held"] is not None]
    carry = [statistics.fmean(w["carry_force_rms_error_n"].values()) if w.get("carry_force_rms_error_n")
             and None not in w["carry_force_rms_error_n"].values() else None for w in worlds]  # fmt: skip
    return {
        "held": sum(judged), "judged": len(judged), "worlds": len(worlds),
        "twist_median_deg": _median([w["object_twist_deg_max"] for w in worlds]),
        "twist_max_deg": _max([w["object_twist_deg_max"] for w in worlds]),
        "slip_max_mm": None if _max([w["object_slip_m"] for w in worlds]) is None else 1e3 * _max([w["object_slip_m"] for w in worlds]),
        "y_error_max_mm": None if _max([w["y_error_max_m"] for w in worlds]) is None else 1e3 * _max([w["y_error_max_m"] for w in worlds]),
        "interaction_peak_median_n": _median([w.get("interaction_force_peak_n") for w in worlds]),
        "carry_rms_median_n": _median(carry),
    }


def _f(x, spec=".2f"):
    return "-" if x is None else format(x, spec)


def table(rows: list[dict], seeds: int, duration: float, stamp: str) -> str:
    lines = [MARK_BEGIN, "",
             f"`python benchmarks/ablation.py --seeds {seeds} --duration {duration:g}` ({stamp}): the default case study "
             f"with one block off per row, {seeds} worlds per row (person push seeds 0-{seeds - 1}, noise key 0), one "
             "batched run per row (mujoco_c). twist: median / max over the worlds; slip, y error: max; peak interaction "
             "force: median of each world's largest |force| of h_h - h_comp in the free motion (24-32 s, the pushes); "
             "carry force error: median of "
             "the mean finger RMS error in 24-40 s. From `benchmarks/ablation/results.json`.", "",
             "| block off | what it switches | held | twist deg | slip mm | y err mm | peak interaction N | carry RMS N |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        s = r["stats"]
        lines.append(f"| {r['name']} | {r['what']} | {s['held']}/{s['judged']} | {_f(s['twist_median_deg'])} / "
                     f"{_f(s['twist_max_deg'])} | {_f(s['slip_max_mm'], '.1f')} | {_f(s['y_error_max_mm'], '.1f')} | "
                     f"{_f(s['interaction_peak_median_n'], '.1f')} | {_f(s['carry_rms_median_n'])} |")  # fmt: skip
    lines += ["", MARK_END]
    return "\n".join(lines)


def write_results_md(text: str) -> None:
    md = RESULTS_MD.read_text(encoding="utf-8")
    if MARK_BEGIN in md and MARK_END in md:
        head, rest = md.split(MARK_BEGIN, 1)
        md = head + text + rest.split(MARK_END, 1)[1]
    else:
        md = md.rstrip("\n") + "\n\n## Ablation: the controller's blocks switched off one at a time\n\n" + text + "\n"
    RESULTS_MD.write_text(md, encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="person push seeds (worlds) per row (default 8)")
    ap.add_argument("--duration", type=float, default=40.0, help="simulated time [s] (default 40, the case study)")
    ap.add_argument("--no-write", action="store_true", help="print the table, leave RESULTS.md and results.json")
    args = ap.parse_args(argv)
    rows = []
    for name, what, overrides in BLOCKS:
        t0 = time.perf_counter()
        worlds = run_block(overrides, args.seeds, args.duration)
        rows.append({"name": name, "what": what, "overrides": overrides, "wall_s": time.perf_counter() - t0,
                     "stats": row_stats(worlds), "worlds": worlds})  # fmt: skip
        print(f"{name}: {rows[-1]['stats']} ({rows[-1]['wall_s']:.0f} s)", file=sys.stderr)
    stamp = time.strftime("%Y-%m-%d", time.gmtime())
    text = table(rows, args.seeds, args.duration, stamp)
    print(text)
    if not args.no_write:
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "results.json").write_text(json.dumps({"seeds": args.seeds, "duration_s": args.duration, "date": stamp,
                                                      "rows": rows}, indent=1, allow_nan=False, default=str))  # fmt: skip
        write_results_md(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
