"""The case study as sweep chunks: per-seed randomization, one solver per sweep, honest figure titles."""

import dataclasses

import pytest

from wamhand_warp import config

from wamhand_warp import sweep

from wamhand_warp.tasks.case_study import sweep_chunks as sweep_case
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg


def _randomized_base():
    return config.apply_overrides(ExperimentCfg(), ["scenario.randomize.enabled=true", "scenario.randomize.object_yaw_offset_range=[0.0, 0.0]"])


def test_randomization_follows_the_seed_not_the_place_in_the_chunk():
    """Draw each variant's mass, friction and pushes from its seed: replicates differ, and a variant
    gets the same draws in any chunk, at any place."""
    spec = sweep.SweepSpec.from_cli(["object_mass=[0.3]"], replicates=4)
    vs = sweep.variants(spec)
    base = _randomized_base()
    a = sweep_case.variant_cfgs(base, vs)
    b = sweep_case.variant_cfgs(base, vs[::-1])[::-1]
    assert a == b
    assert len({c.scene.object_mass for c in a}) == 4 and len({c.scenario.push.seed for c in a}) == 4
    assert all(not c.scenario.randomize.enabled for c in a)
    lo, hi = base.scenario.randomize.object_mass_scale_range
    assert all(0.3 * lo <= c.scene.object_mass <= 0.3 * hi for c in a)
    plain = sweep_case.variant_cfgs(ExperimentCfg(), vs)
    assert {c.scene.object_mass for c in plain} == {0.3}  # without randomize: only the noise seed differs


def test_a_randomized_start_yaw_is_refused_before_work():
    """Refuse scenario.randomize.enabled with a start-yaw range: it cannot vary per world of a batch."""
    base = config.apply_overrides(ExperimentCfg(), ["scenario.randomize.enabled=true"])
    with pytest.raises(ValueError, match=r"scenario.randomize.object_yaw_offset_range: .* set it to \[0, 0\]"):
        sweep_case.check_base(base)
    sweep_case.check_base(_randomized_base())


def test_every_chunk_of_a_sweep_uses_one_solver():
    """Resolve 'auto' once for the sweep: every chunk, also a last shorter one, runs that solver."""
    base = ExperimentCfg()
    assert sweep_case.chunk_base(base, 64).sim.solver == sweep_case.chunk_base(base, 1).sim.solver == "mujoco_c"
    cuda = config.apply_overrides(base, ["sim.device=cuda:0"])
    assert sweep_case.chunk_base(cuda, 1).sim.solver == "mujoco_warp"
    assert sweep_case.chunk_base(base, 8).record_rate_hz == sweep_case.SWEEP_RECORD_RATE_HZ


@pytest.mark.parametrize("duration, closing, text", [
    (2.0, True, "no outcome judged: the runs end at 2 s, before the grasp is established at 11 s (friction)"),
    (2.0, False, "grasp only (judged 0-2 s, no transport)"),
    (15.0, True, "grasp only (judged 11-15 s, no transport)"),
    (30.0, True, "part of the transport (0-30 s of 40 s)"),
    (None, True, "grasp-and-transport success")])  # fmt: skip
def test_success_figure_title_says_what_the_runs_covered(duration, closing, text):
    """Title a short sweep's success figure as what it judged: nothing before the grasp is established
    (11 s with the closing phase, 0 s without), the grasp only before the transport."""
    base = dataclasses.replace(ExperimentCfg(), duration=duration)
    base = dataclasses.replace(base, scenario=dataclasses.replace(base.scenario, grasp=dataclasses.replace(base.scenario.grasp, closing=closing)))
    assert text in sweep_case.success_title(base, "friction")


def test_a_chunk_logs_mujocos_warnings_into_the_sweep_folder(tmp_path, monkeypatch, capfd):
    """``CaseStudyChunks(..., mujoco_log=F)``: the process that runs a chunk (here this one; a ``--jobs``
    or Ray worker gets the same object) logs MuJoCo's warnings into F, not onto the console. (The
    chunk's physics is one MuJoCo step of a NaN state.)"""
    import mujoco
    import numpy as np

    from wamhand_warp.engines import mujoco_log

    def nan_chunk(run_base, chunk, keep="none"):
        m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint/><geom size=".1"/></body></worldbody></mujoco>')
        d = mujoco.MjData(m)
        d.qvel[0] = np.nan
        mujoco.mj_step(m, d)
        return None, [], {"summary": {"worlds": []}}

    monkeypatch.setattr(sweep_case, "run_chunk_case", nan_chunk)
    monkeypatch.chdir(tmp_path)
    log = tmp_path / "sw" / mujoco_log.LOG_NAME
    log.parent.mkdir()
    run_chunk = sweep_case.CaseStudyChunks(ExperimentCfg(duration=0.1), 1, mujoco_log=str(log))
    try:
        assert run_chunk([]) == []
    finally:
        mujoco_log.restore()
    assert "Nan, Inf or huge value in QVEL" in log.read_text()
    assert "Nan, Inf" not in "".join(capfd.readouterr()) and not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_replicates_are_matched_across_points_and_vary_the_person():
    """Give replicate r the same person seed and noise key at every point, another one per replicate,
    and replicate 0 the base config's (a lone run's noise key 0); the same for the let-go end; --vary
    noise keeps the person fixed."""
    from wamhand_warp.tasks.case_study.variants import noise_key

    spec = sweep.SweepSpec.from_cli(["friction=[0.6,0.8,1.0]", "object_mass=[0.2,0.3]"], replicates=4)
    vs = sweep.variants(spec)
    cfgs = sweep_case.variant_cfgs(ExperimentCfg(), vs)
    person, release = {}, {}
    for v, c in zip(vs, cfgs):
        person.setdefault(v["replicate"], set()).add((c.scenario.push.seed, noise_key(v)))
        release.setdefault(v["replicate"], set()).add(c.scenario.handover.release)
        assert c.scene.friction == v["params"]["friction"] and c.scene.object_mass == v["params"]["object_mass"]
    assert all(len(s) == 1 for s in release.values()) and len(set.union(*release.values())) == 4
    assert release[0] == {ExperimentCfg().scenario.handover.release}
    assert all(len(s) == 1 for s in person.values())  # one (person, noise) pair per replicate, in all 6 cells
    pairs = [next(iter(person[r])) for r in range(4)]
    assert pairs[0] == (ExperimentCfg().scenario.push.seed, 0) and len({p for p, _ in pairs}) == 4
    assert len({k for _, k in pairs}) == 4
    fixed = sweep_case.variant_cfgs(ExperimentCfg(), sweep.variants(sweep.SweepSpec.from_cli(["friction=[0.8]"], replicates=3, vary="noise")))
    assert {c.scenario.push.seed for c in fixed} == {ExperimentCfg().scenario.push.seed}
    with pytest.raises(ValueError, match=r"vary: expected distinct names from noise, person, handover, got \['table'\]"):
        sweep.SweepSpec.from_cli(["friction=[0.8]"], vary="table")
    assert sweep.SweepSpec.from_cli(["friction=[0.8]"], vary="none").vary == ()


@pytest.mark.slow
def test_four_matched_replicates_of_the_case_study_spread_the_twist(tmp_path):
    """Run 4 replicates of the default case study at two frictions: 4 person seeds, the same per
    replicate in both cells, and a twist spread over 1 deg at the default friction."""
    import pyarrow.parquet as pq

    spec = sweep.SweepSpec.from_cli(["friction=[0.8,0.9]"], replicates=4)
    run_chunk = sweep_case.CaseStudyChunks(sweep_case.base_config(spec), 8, spec.names)
    sweep.run_sweep(spec, tmp_path, run_chunk, 8)
    rows = pq.read_table(sweep.results_path(tmp_path)).to_pylist()
    assert pq.read_table(sweep.results_path(tmp_path)).schema.field("seed.person").type == "int64"
    seeds = {r["replicate"]: {(x["seed.person"], x["seed.noise"]) for x in rows if x["replicate"] == r["replicate"]} for r in rows}
    assert all(len(s) == 1 for s in seeds.values()) and len({next(iter(s))[0] for s in seeds.values()}) == 4
    twist = [r["object_twist_deg_max"] for r in rows if r["param.friction"] == 0.8]
    assert max(twist) - min(twist) > 1.0  # measured 1.23 .. 5.20 deg (mujoco_c)


def test_a_worlds_own_let_go_changes_only_that_world():
    """Give world 2 of 3 its own hand-over end (9.4 s instead of 10 s): worlds 0 and 1 stay bit for bit
    those of a batch where every world lets go at 10 s; world 2's object moves otherwise."""
    import numpy as np

    from wamhand_warp.tasks.case_study.variants import batch_of_variants, handover_release

    base = config.apply_overrides(ExperimentCfg(), ["duration=10.5", "record_rate_hz=100.0", "record_scene=false"])
    own = config.replace_path(base, "scenario.handover.release", (8.0, 9.4))
    runs = []
    for cfgs in ([base] * 3, [base, base, own]):
        runs.append(batch_of_variants(base, cfgs, keys=[0, 1, 2]).run(keep="all")["record"]["object_pose"])
    same, other = runs
    np.testing.assert_array_equal(same[:, :2], other[:, :2])
    assert np.abs(same[:, 2] - other[:, 2]).max() > 1e-6
    lo, hi = handover_release(base, 7)
    assert lo == 8.0 and abs(hi - 10.0) <= base.scenario.handover.release_jitter and hi != 10.0


def test_a_key_of_the_build_groups_a_chunk_into_one_batch_per_value():
    """Sweep a per-build key (controller.h_comp_mode) with a per-world one (scene.friction) in one chunk:
    it runs as one batch per mode, and every row equals the same variant run alone (mujoco_c: a world's
    result does not depend on its batch), so the grouping changes nothing but the builds."""
    import dataclasses

    from wamhand_warp import sweep as sw
    from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks, build_groups, count_builds, variant_cfgs

    base = dataclasses.replace(ExperimentCfg(duration=0.25, record_scene=False, record_rate_hz=100.0),
                               scenario=dataclasses.replace(ExperimentCfg().scenario,
                                                            grasp=dataclasses.replace(ExperimentCfg().scenario.grasp, closing=False)))
    base = dataclasses.replace(base, sim=dataclasses.replace(base.sim, solver="mujoco_c"))
    spec = sw.SweepSpec.from_cli(["controller.h_comp_mode=[static,full]", "scene.friction=[0.6,0.9]"])
    chunk = sw.variants(spec)
    assert [v["params"] for v in chunk][:2] == [{"controller.h_comp_mode": "static", "scene.friction": 0.6},
                                                {"controller.h_comp_mode": "static", "scene.friction": 0.9}]
    run = CaseStudyChunks(base, len(chunk))
    assert build_groups(run.base, variant_cfgs(run.base, chunk)) == [[0, 1], [2, 3]]
    assert count_builds(run.base, [chunk]) == 2 and count_builds(run.base, [chunk[:2], chunk[2:]]) == 2
    rows = run(chunk)
    alone = [CaseStudyChunks(base, 1)([v])[0] for v in chunk]
    for r, a in zip(rows, alone, strict=True):
        assert r["object_slip_m"] == a["object_slip_m"] and r["tactile_estimate_rms_error_n"] == a["tactile_estimate_rms_error_n"]
    assert rows[0]["object_slip_m"] != rows[1]["object_slip_m"]  # the friction reached its worlds
    with pytest.raises(ValueError, match="scene.friction: value 'high': expected|cannot parse"):
        sw.SweepSpec.from_cli(["scene.friction=[high]"])
    with pytest.raises(ValueError, match="controller.h_comp_mode: value 'partial': expected one of off, static, full"):
        sw.SweepSpec.from_cli(["controller.h_comp_mode=[partial]"])
