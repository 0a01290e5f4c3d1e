"""write_outputs draws the figures in a spawned process (never forked while the native thread pool lives)."""

import multiprocessing

import numpy as np


def _result(n=200):
    t = 0.01 * np.arange(1, n + 1)
    rng = np.random.default_rng(1)
    record = {"time": t, "true_force": rng.random((n, 1, 4)), "tactile_force": rng.random((n, 1, 4)),
              "desired_force": np.full((n, 1, 3), 5.0), "interaction_wrench": rng.random((n, 1, 6)),
              "push_wrench": rng.random((n, 1, 6))}  # fmt: skip
    summary = {"world_count": 1, "duration_s": t[-1], "wall_time_s": 1.0, "solver": "mujoco_c", "worlds": []}
    return {"summary": summary, "record": record, "phases": {"motion start": 1.0}}


def test_figures_come_from_a_spawned_process(tmp_path, monkeypatch):
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.outputs import write_outputs

    asked = []
    real = multiprocessing.get_context

    def spy(method=None):
        asked.append(method)
        return real(method)

    monkeypatch.setattr(multiprocessing, "get_context", spy)
    monkeypatch.delenv("WAMHAND_FIGURES_INLINE", raising=False)
    paths = write_outputs(tmp_path, ExperimentCfg(duration=2.0), _result(), rerun=False)
    assert asked == ["spawn"]
    names = {p.name for p in paths}
    assert "fig3_contact_forces.png" in names and (tmp_path / "figures" / "fig3_contact_forces.png").stat().st_size > 1000
    inline = tmp_path / "inline"
    monkeypatch.setenv("WAMHAND_FIGURES_INLINE", "1")
    asked.clear()
    inline_paths = write_outputs(inline, ExperimentCfg(duration=2.0), _result(), rerun=False)
    assert asked == [] and {p.name for p in inline_paths} == names
