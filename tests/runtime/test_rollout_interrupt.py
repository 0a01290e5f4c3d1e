"""Interruption is a result: a loop cut by KeyboardInterrupt returns ``interrupted`` to a caller that
polls ``should_stop`` and re-raises (``RolloutInterrupted``) to any other, so a sweep chunk cut short
is never returned as finished."""

import pickle

import pytest

from wamhand_warp.runtime.rollout import Event, Rollout, RolloutInterrupted
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.study import CaseStudy


def _interrupting_loop(case, at_s):
    def boom():
        raise KeyboardInterrupt

    return Rollout(case.engine, case.sensors, case.servos, case.controller, desired=case.desired,
                   inputs=[case._trajectory()], events=[Event(at_s, boom, "ctrl-c")])  # fmt: skip


def test_ctrl_c_is_re_raised_without_should_stop_and_returned_with_it():
    """Ctrl-C after 50 of 100 steps: without should_stop it comes back as RolloutInterrupted (50 of
    100 steps, picklable for a pool worker); with should_stop the loop returns interrupted after 50."""
    case = CaseStudy(ExperimentCfg(duration=0.1, record_scene=False))
    dt = case.cfg.sim.dt
    with pytest.raises(RolloutInterrupted) as info:
        _interrupting_loop(case, 50 * dt).run(100)
    assert isinstance(info.value, KeyboardInterrupt)
    assert (info.value.steps_done, info.value.steps) == (49, 100)
    again = pickle.loads(pickle.dumps(info.value))
    assert (again.steps_done, again.steps) == (49, 100)
    loop = _interrupting_loop(case, 50 * dt)
    out = loop.run(100, should_stop=lambda: False)
    assert out["interrupted"] is True and out["steps"] == 49 and loop.steps_done == 49


def test_a_sweep_chunk_cut_short_raises_instead_of_returning_rows(monkeypatch):
    """The case-study chunk runner never returns the metrics of an interrupted chunk."""
    from wamhand_warp.tasks.case_study import sweep_chunks

    base = ExperimentCfg(duration=0.05)
    run_chunk = sweep_chunks.CaseStudyChunks(base, 1)
    real = sweep_chunks.run_chunk_case

    def cut(run_base, chunk, keep="none"):
        case, cfgs, result = real(run_base, chunk, keep=keep)
        result["summary"]["interrupted"] = True  # as if should_stop had ended it
        return case, cfgs, result

    monkeypatch.setattr(sweep_chunks, "run_chunk_case", cut)
    with pytest.raises(KeyboardInterrupt):
        run_chunk([{"id": 0, "seed": 1, "params": {}}])
