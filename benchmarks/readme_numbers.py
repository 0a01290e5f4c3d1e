"""Regenerate the numbers the README quotes from the files the benchmarks and ``wamhand validate`` write.

The README's measured numbers live between markers ``<!-- numbers:NAME -->`` ... ``<!-- /numbers:NAME -->``;
this script rewrites each block from a results file, so the README says what the last measurement
wrote and nothing else (``tests/tools/test_readme_numbers.py`` fails when a block differs from what
the committed files give, or when the quoted check count differs from what ``run_validation`` returns):

| block | source |
|---|---|
| ``validate-count``, ``validate-table`` | ``benchmarks/validate.json`` (``wamhand validate --json``) |
| ``case-study`` | ``benchmarks/case_study/summary.json`` (the default ``wamhand run``) |
| ``run-timing`` | ``benchmarks/case_study/timing.json`` (this script's ``--run N``: N warm default runs) |

Usage (from the repo root)::

    python benchmarks/readme_numbers.py              # rewrite the README blocks from the files
    python benchmarks/readme_numbers.py --check      # exit 1 if a block differs (what the test checks)
    python benchmarks/readme_numbers.py --validate   # first run `wamhand validate --json benchmarks/validate.json`
    python benchmarks/readme_numbers.py --run 3      # first run the default `wamhand run` 3 times (timing, summary)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
VALIDATE_JSON = ROOT / "benchmarks" / "validate.json"
CASE_DIR = ROOT / "benchmarks" / "case_study"
SUMMARY_JSON = CASE_DIR / "summary.json"
TIMING_JSON = CASE_DIR / "timing.json"
_BLOCK = re.compile(r"(<!-- numbers:(?P<name>[a-z-]+) -->)(?P<body>.*?)(<!-- /numbers:(?P=name) -->)", re.S)


def _g(x, spec=".3g", unit=""):
    return "-" if x is None else f"{format(x, spec)}{(' ' + unit) if unit else ''}"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def _fingers(d, spec=".2f"):
    d = d or {}
    return " / ".join(_g(d.get(k), spec) for k in ("finger1", "finger2", "thumb"))


# ------------------------------------------------------------------------------------------ blocks
def validate_count(v: dict) -> str:
    return str(int(v["count"]))


def validate_table(v: dict) -> str:
    lines = ["", "| check | what is compared | measured | tolerance | |", "|---|---|---|---|---|"]
    for r in v["checks"]:
        unit = r.get("unit") or ""
        lines.append(f"| `{r['name']}` | {_cell(r['description'])} | {_g(r['error'], '.2g', unit)} | "
                     f"{r.get('bound', '<=')} {_g(r['tolerance'], '.2g', unit)} | {'pass' if r['passed'] else '**FAIL**'} |")
    lines.append("")
    lines.append(f"{v['passed']} of {v['count']} checks pass{' (quick mode)' if v.get('quick') else ''}.")
    lines.append("")
    return "\n".join(lines)


def case_study(s: dict) -> str:
    w = s["worlds"][0] if s.get("worlds") else s
    from wamhand_warp.cli.show import verdict_line  # the terminal's verdict line (summary["verdict"])

    verdict = verdict_line(s)
    rows = [
        ("verdict", verdict),
        ("object slip in the hand (max)", _g(_mm(w.get("object_slip_m")), ".1f", "mm")),
        ("object twist in the hand (max)", _g(w.get("object_twist_deg_max"), ".1f", "deg")),
        ("grasp-force RMS error 19-24 s, finger 1 / 2 / thumb", _fingers(w.get("grasp_force_rms_error_n")) + " N"),
        ("carry-phase force RMS error 24-40 s", _fingers(w.get("carry_force_rms_error_n")) + " N"),
        ("minimum normal force during the motion", _fingers(w.get("min_normal_force_motion_n"), ".1f") + " N"),
        ("tactile estimate RMS error", _fingers(w.get("tactile_estimate_rms_error_n"), ".3f") + " N"),
        ("y error max (stiff axis)", _g(_mm(w.get("y_error_max_m")), ".1f", "mm")),
        ("table contact", _g(w.get("table_contact_time_s"), ".1f", "s")),
        ("steady orientation error after the contact", _g(w.get("steady_orientation_error_deg"), ".1f", "deg")),
    ]
    if w.get("grasp_margin_min") is not None:
        rows.append(("grasp margin (min)", f"{w['grasp_margin_min']:.2f} at {_g(w.get('grasp_margin_min_time_s'), '.1f', 's')}"))
    lines = ["", f"`wamhand run` with the defaults ({s['duration_s']:g} s simulated, {s['world_count']} world, "
             f"{s.get('solver', '?')}), from `benchmarks/case_study/summary.json`:", "", "| metric | value |", "|---|---|"]  # fmt: skip
    lines += [f"| {k} | {v} |" for k, v in rows]
    lines.append("")
    return "\n".join(lines)


def _mm(x):
    return None if x is None else 1000.0 * x


def run_timing(t: dict) -> str:
    runs = t["runs"]
    totals = ", ".join(f"{r['total_s']:.1f}" for r in runs)
    loads = [r["load_average_1min"] for r in runs if r.get("load_average_1min") is not None]
    load = f", load average {min(loads):.1f}-{max(loads):.1f}" if loads else ""
    over = [r["total_s"] - r["loop_s"] for r in runs]
    overs = ", ".join(f"{x:.1f}" for x in over)
    return (f"\nWarm default `wamhand run` on this machine ({t['cpu_count']} cores{load}, {t['date']}, "
            f"{len(runs)} runs): whole command **{t['median_total_s']:.1f} s** median ({totals} s), of which the "
            f"loop (`wall_time_s`) {t['median_loop_s']:.1f} s: start-up and outputs "
            f"**{statistics.median(over):.1f} s** median per run ({overs} s; goal <= 5 s)"
            f"{('; ' + t['note']) if t.get('note') else ''}. From `benchmarks/case_study/timing.json`.\n")


def blocks() -> dict[str, str]:
    out = {}
    if VALIDATE_JSON.is_file():
        v = json.loads(VALIDATE_JSON.read_text())
        out["validate-count"] = validate_count(v)
        out["validate-table"] = validate_table(v)
    if SUMMARY_JSON.is_file():
        out["case-study"] = case_study(json.loads(SUMMARY_JSON.read_text()))
    if TIMING_JSON.is_file():
        out["run-timing"] = run_timing(json.loads(TIMING_JSON.read_text()))
    return out


def render(text: str, values: dict[str, str]) -> str:
    """``text`` with every known block replaced by its value (unknown blocks kept)."""
    return _BLOCK.sub(lambda m: m.group(1) + values.get(m.group("name"), m.group("body")) + m.group(4), text)


def block_names(text: str) -> list[str]:
    return [m.group("name") for m in _BLOCK.finditer(text)]


# ------------------------------------------------------------------------------------------ measure
def _wamhand(*args, **kw):
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", str(ROOT))}
    return subprocess.run([sys.executable, "-m", "wamhand_warp", *args], cwd=ROOT, env=env, **kw)


def run_validate() -> None:
    _wamhand("validate", "--json", str(VALIDATE_JSON), check=False)


def run_case_study(n: int) -> None:
    """``n`` default runs after one warm-up (kernel and start-up caches filled): median whole-command
    wall time and loop time; the last run's summary becomes benchmarks/case_study/summary.json."""
    import tempfile

    CASE_DIR.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="readme-numbers-"))
    _wamhand("run", "--duration", "0.5", "--no-rerun", "--out", str(tmp / "warm"), check=True, capture_output=True)
    runs = []
    for i in range(n):
        out = tmp / f"run{i}"
        t0 = time.perf_counter()
        _wamhand("run", "--out", str(out), check=True, capture_output=True)
        total = time.perf_counter() - t0
        s = json.loads((out / "summary.json").read_text())
        runs.append({"total_s": round(total, 2), "loop_s": round(s["wall_time_s"], 2),
                     "load_average_1min": round(os.getloadavg()[0], 2)})  # other jobs on the machine
        print(f"run {i}: whole command {total:.2f} s, loop {s['wall_time_s']:.2f} s", flush=True)
    shutil.copy(out / "summary.json", SUMMARY_JSON)
    timing = {"runs": runs, "median_total_s": statistics.median(r["total_s"] for r in runs),
              "median_loop_s": statistics.median(r["loop_s"] for r in runs), "cpu_count": os.cpu_count(),
              "date": datetime.now(timezone.utc).strftime("%Y-%m-%d")}  # fmt: skip
    TIMING_JSON.write_text(json.dumps(timing, indent=2) + "\n")
    shutil.rmtree(tmp, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a README block differs from the files")
    ap.add_argument("--validate", action="store_true", help="run wamhand validate --json first")
    ap.add_argument("--run", type=int, default=0, metavar="N", help="run the default wamhand run N times first")
    args = ap.parse_args(argv)
    if args.validate:
        run_validate()
    if args.run:
        run_case_study(args.run)
    text = README.read_text(encoding="utf-8")
    new = render(text, blocks())
    if args.check:
        if new != text:
            print("README.md: numbers differ from the results files; run python benchmarks/readme_numbers.py")
            return 1
        return 0
    if new != text:
        README.write_text(new, encoding="utf-8")
        print(f"README.md: rewrote {', '.join(block_names(text))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
