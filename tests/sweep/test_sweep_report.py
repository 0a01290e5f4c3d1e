"""`wamhand sweep report` and `refine` on fake sweeps with known answers: intervals, Sobol indices of an
additive model, the 50 % contour, the analytic boundary, bisection of a step."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from wamhand_warp import sweep
from wamhand_warp.sweep import SweepSpec, refine, stats
from wamhand_warp.sweep.report import write_report

sys.path.insert(0, str(Path(__file__).parent))
import _fake_stats  # noqa: E402


def test_bootstrap_interval_of_the_mean_matches_the_normal_theory_one():
    """Give a 95 % bootstrap interval close to mean +- 1.96 s / sqrt(n) on 400 normal draws; [v, v]
    without spread; None below two values."""
    x = np.random.default_rng(3).normal(2.0, 0.5, 400)
    lo, hi = stats.bootstrap_ci(x)
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert lo == pytest.approx(x.mean() - half, abs=0.15 * half) and hi == pytest.approx(x.mean() + half, abs=0.15 * half)
    assert stats.bootstrap_ci(np.full(5, 1.25)) == [1.25, 1.25]
    assert stats.bootstrap_ci(np.array([1.0, np.nan])) is None


def test_cells_count_held_and_summarize_each_point():
    """Group rows by point: held counts over the judged rows, Wilson interval, metric means."""
    rows = []
    for i, (mu, held, tw) in enumerate([(0.5, True, 1.0), (0.5, False, 3.0), (0.5, None, None), (0.9, True, 2.0)]):
        rows.append({"id": i, "point": int(mu == 0.9), "param.friction": mu, "held": held, "diverged": False,
                     "object_twist_deg_max": tw})  # fmt: skip
    c = stats.cells(rows)
    assert [(x["params"]["friction"], x["rows"], x["judged"], x["held"]) for x in c] == [(0.5, 3, 2, 1), (0.9, 1, 1, 1)]
    assert c[0]["held_fraction"] == 0.5 and c[0]["held_ci"] == list(sweep.wilson_interval(1, 2))
    assert c[0]["twist"]["mean"] == 2.0 and c[0]["twist"]["n"] == 2 and c[1]["twist"]["ci"] is None


def test_sobol_indices_of_an_additive_model_are_its_variance_shares(tmp_path):
    """Recover S1 = ST = 0.2 / 0.8 of twist = x1 + 2 x2 (equal ranges) within their intervals, and
    equal indices for the symmetric held = x1 + x2 < 1, from a Saltelli sweep."""
    spec = SweepSpec.from_cli(["friction=uniform(0.1,0.9)", "tactile_noise=uniform(0.1,0.9)"], mode="sobol", samples=256)
    assert spec.variant_count == 256 * 4
    rows = sweep.run_sweep(spec, tmp_path, _fake_stats.additive, chunk_size=512)
    rep = write_report(tmp_path, rows, spec)
    tw = rep["sobol"]["twist"]["indices"]
    for name, share in (("friction", 0.2), ("tactile_noise", 0.8)):
        for key in ("S1", "ST"):
            assert tw[name][key] == pytest.approx(share, abs=0.06), (name, key, tw[name])
            lo, hi = tw[name][f"{key}_ci"]
            assert lo < tw[name][key] < hi and hi - lo < 0.3
    held = rep["sobol"]["held"]["indices"]
    assert held["friction"]["ST"] == pytest.approx(held["tactile_noise"]["ST"], abs=0.12)
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert set(on_disk["sobol"]["held"]["indices"]["friction"]) == {"S1", "S1_ci", "ST", "ST_ci"}
    assert "figures/report_sobol.png" in on_disk["figures"] and "figures/report_map.png" in on_disk["figures"]
    assert "| twist | tactile_noise |" in (tmp_path / "report.md").read_text()


def test_the_50_percent_contour_follows_a_known_boundary(tmp_path):
    """Draw the 50 % contour of held = friction > 0.7312 + 0.1 mass on a 9 x 5 grid within a grid
    step of the true line, and the analytic boundary the task gives."""
    spec = SweepSpec.from_cli(["friction=grid(0.5,1.0,9)", "object_mass=grid(0.2,1.8,5)"])
    rows = sweep.run_sweep(spec, tmp_path, _fake_stats.step, chunk_size=64)

    def boundary(a, b, xs):
        return {"label": "true line", "y": list((np.asarray(xs) - _fake_stats.BOUNDARY) / 0.1)}

    rep = write_report(tmp_path, rows, spec, boundary=boundary)
    seg = np.concatenate([np.asarray(s) for s in rep["map"]["contour_50"]])
    assert rep["map"]["kind"] == "grid" and len(seg) >= 5
    assert np.all(np.abs(seg[:, 0] - (_fake_stats.BOUNDARY + 0.1 * seg[:, 1])) <= 0.0625 + 1e-9)
    assert rep["map"]["analytic_boundary"]["label"] == "true line"
    assert (tmp_path / "figures" / "report_map.png").stat().st_size > 10_000
    eff = rep["main_effects"]
    assert eff["friction"]["held_range"] == 1.0 and eff["friction"]["twist_range"] == pytest.approx(1.0)


def test_refine_bisects_a_step_within_its_budget_and_never_reruns(tmp_path):
    """Bisect held = friction > 0.7312 from [0.5, 1.0]: 8 added variants bracket it within
    0.5 / 2^8; a second call adds new points only; the table holds every row once."""
    seen = []

    def counting(chunk):
        seen.extend(v["id"] for v in chunk)
        return _fake_stats.step(chunk)

    spec = SweepSpec.from_cli(["friction=[0.5,1.0]"])
    sweep.run_sweep(spec, tmp_path, counting, chunk_size=4)
    res = refine.refine(spec, tmp_path, counting, 4, "friction", 8)
    lo, hi = res["interval"]
    assert res["added"] == 8 and lo < _fake_stats.BOUNDARY < hi and hi - lo == pytest.approx(0.5 / 2**8)
    res2 = refine.refine(spec, tmp_path, counting, 4, "friction", 2)
    assert res2["added"] == 2 and res2["width"] == pytest.approx(0.5 / 2**10)
    assert len(seen) == len(set(seen)) == 12
    rows = sweep.load_results(tmp_path)
    assert sorted(int(r["id"]) for r in rows) == list(range(12))
    assert refine.boundary_line(res2, "-") == "friction: boundary in [0.730957, 0.731445] - (width 0.0004883)"
    with pytest.raises(ValueError, match="budget: expected an integer >= 1"):
        refine.refine(spec, tmp_path, counting, 4, "friction", 0)


def test_refine_on_lines_with_replicates_keeps_matched_seeds_and_resumes_a_cut_round(tmp_path):
    """Refine every line of a 2-parameter grid with 2 replicates: the added rows carry their
    replicate's nuisance seeds; a round cut by an interrupt runs only its missing chunk next time."""
    spec = SweepSpec.from_cli(["friction=[0.5,1.0]", "object_mass=[0.2,1.0]"], replicates=2)
    sweep.run_sweep(spec, tmp_path, _fake_stats.step, chunk_size=2)
    calls = []

    def cut(chunk):
        calls.append([v["id"] for v in chunk])
        if len(calls) == 2:
            raise KeyboardInterrupt
        return _fake_stats.step(chunk)

    with pytest.raises(KeyboardInterrupt):
        refine.refine(spec, tmp_path, cut, 2, "friction", 4)
    res = refine.refine(spec, tmp_path, lambda c: calls.append([v["id"] for v in c]) or _fake_stats.step(c), 2, "friction", 4)
    ids = [i for c in calls for i in c]
    # the cut chunk once more, then the 2 variants left of the budget: one more point, on one line
    assert calls[0] == [8, 9] and calls[1] == calls[2] == [10, 11] and calls[3] == [12, 13] and len(ids) == 8
    new = refine._round_variants(spec, json.loads((tmp_path / "refine.json").read_text())["rounds"][0])
    assert [v["nuisance"] for v in new] == [sweep.variants(spec)[r]["nuisance"] for r in (0, 1)] * 2
    assert sorted(int(r["id"]) for r in refine.all_rows(tmp_path)) == list(range(14))
    assert len(res["lines"]) == 2 and all(line["interval"] is not None for line in res["lines"])


def test_refine_on_a_process_pool_adds_the_same_rows_as_in_this_process(tmp_path):
    """Refine on 2 worker processes: the same added points and rows as the serial refinement."""
    from wamhand_warp.sweep.executors import ProcessExecutor

    spec = SweepSpec.from_cli(["friction=[0.5,1.0]", "object_mass=[0.2,1.0]"])
    out = {}
    for name, ex in (("serial", None), ("pool", ProcessExecutor(2))):
        sweep.run_sweep(spec, tmp_path / name, _fake_stats.step, chunk_size=1)
        refine.refine(spec, tmp_path / name, _fake_stats.step, 1, "friction", 6, executor=ex)
        out[name] = [(r["id"], r["param.friction"], r["param.object_mass"], r["held"]) for r in refine.all_rows(tmp_path / name)]
    assert out["serial"] == out["pool"] and len(out["pool"]) == 10
