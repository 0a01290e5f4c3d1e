"""Memory estimates from the recorder's shapes and the keep mode; the run folder's lifecycle
(exclusive default names, atomic manifest with a status, discard)."""

import dataclasses
import json
from datetime import datetime

import pytest

from wamhand_warp.io import limits
from wamhand_warp.io.run_folder import DeferSignals, RunFolder, new_run_dir
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.task import TASK as CASE_STUDY

#: The case study's record sizes (its descriptor's), what a run's estimate counts.
REC = CASE_STUDY.record_bytes

GIB = 1024**3


def _cfg(worlds, duration):
    cfg = ExperimentCfg(duration=duration)
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, world_count=worlds))


def test_256_worlds_for_40_s_pass_the_check_with_4_gib():
    """The issue's run (854 MB measured) passes with 4 GiB available; the estimate stays under 1.5 GB."""
    need = limits.check_run(_cfg(256, 40.0), available=4 * GIB, record=REC)
    assert 0.85e9 < need < 1.5 * 854e6  # within 1.5 x of the measured peak


def test_a_run_that_cannot_fit_is_refused_naming_the_field():
    with pytest.raises(limits.LimitError, match="world_count"):
        limits.check_run(_cfg(100_000, 1.0), available=4 * GIB, record=REC)
    with pytest.raises(limits.LimitError, match="duration"):
        limits.check_run(_cfg(1, 86400.0), available=4 * GIB, record=REC)  # a day: the longest run the config allows


def test_the_estimate_follows_the_keep_mode_and_the_field_shapes():
    """What is kept grows with duration x kept worlds x the derived bytes per sample (704 B without
    the scene: every series the case study records, tests/tasks/test_task.py), nothing else does."""
    dt, rate = 0.001, 500.0
    per = REC[0]
    assert per == 704
    a = {k: limits.run_bytes(16, 10.0, dt, rate, False, keep=k, record=REC) for k in ("all", "first", "none")}
    b = {k: limits.run_bytes(16, 20.0, dt, rate, False, keep=k, record=REC) for k in ("all", "first", "none")}
    samples = limits.record_samples(20.0, dt, rate) - limits.record_samples(10.0, dt, rate)
    steps = 10_000
    assert b["all"] - a["all"] == 2 * samples * 16 * per + 8 * steps
    assert b["first"] - a["first"] == 2 * samples * 1 * per + 8 * steps
    assert b["none"] - a["none"] == 8 * steps
    assert a["none"] < a["first"] < a["all"]


def test_default_run_folders_never_collide(tmp_path):
    now = datetime(2026, 12, 17, 5, 0, 0)
    made = [new_run_dir(tmp_path / "runs", now=now) for _ in range(3)]
    assert [p.name for p in made] == ["20261217-050000", "20261217-050000-2", "20261217-050000-3"]
    assert new_run_dir(tmp_path / "runs", "sweep-", now=now).name == "sweep-20261217-050000"


def test_run_folder_lifecycle(tmp_path):
    """start: config.toml + manifest "running"; finish: the status; discard: nothing left."""
    folder = RunFolder(tmp_path / "r")
    folder.start(ExperimentCfg(duration=1.0), extra={"kind": "run"})
    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert man["status"] == "running" and man["extra"]["kind"] == "run"
    assert (tmp_path / "r" / "config.toml").is_file()
    folder.finish("interrupted", wall_time_s=2.5, extra={"diverged_count": 0})
    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert man["status"] == "interrupted" and man["wall_time_s"] == 2.5 and man["extra"]["kind"] == "run"
    with pytest.raises(ValueError, match="status"):
        folder.finish("done")
    assert not [p for p in (tmp_path / "r").iterdir() if p.name.startswith(".")]
    folder.discard()
    assert not (tmp_path / "r").exists()


def test_deferred_signals_are_recorded_not_raised():
    import os
    import signal

    with DeferSignals() as late:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)
    assert late.signal == signal.SIGINT and late.count == 2
