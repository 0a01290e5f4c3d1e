"""The physics cross-checks of wamhand_warp.tools.validate (quick mode) and their table."""

import math

from wamhand_warp.tools.validate import CheckResult, format_table, run_validation


def test_quick_validation_passes_and_table_has_a_row_per_check():
    """Run every quick check on the real model: all pass, each has a row marked PASS in the table."""
    lines = []
    results = run_validation(quick=True, echo=lines.append)
    assert results and lines
    failed = [r for r in results if not r.passed]
    assert not failed, format_table(failed)
    names = [r.name for r in results]
    assert len(set(names)) == len(names)
    for prefix in ("mjcf_", "arm_", "hand_", "hcomp_", "ft_", "grasp_", "impedance_", "clik_", "planner_", "pad_torsion",
                   "torqueswitch_"):
        assert any(n.startswith(prefix) for n in names), prefix
    for r in results:
        assert isinstance(r, CheckResult) and math.isfinite(r.error) and r.unit is not None
    table = format_table(results)
    rows = table.splitlines()
    assert rows[0].split() == ["check", "measured", "error", "tolerance", "pass/fail"]
    for r in results:
        row = [line for line in rows if line.split() and line.split()[0] == r.name]
        assert len(row) == 1 and row[0].rstrip().endswith("PASS"), r.name
    assert "FAIL" not in table


def test_failed_check_is_reported_as_fail():
    """A result with passed=False shows FAIL in its row; the summary counts it."""
    results = [
        CheckResult("good", "ok", 1e-9, 1e-6, "m", True),
        CheckResult("bad", "too large", 0.5, 0.01, "N", False),
    ]
    rows = format_table(results).splitlines()
    assert len(rows) == 2 + len(results) + 1  # header, rule, one row per check, summary
    bad = next(line for line in rows if line.startswith("bad"))
    good = next(line for line in rows if line.startswith("good"))
    assert bad.rstrip().endswith("FAIL") and "0.5 N" in bad
    assert good.rstrip().endswith("PASS")
    assert rows[-1] == "1/2 checks passed"
