"""The case study's task descriptor: what it declares is what it records, and the registry finds it."""

import numpy as np
import pytest

import wamhand_warp as w
from wamhand_warp.tasks.case_study.series import RECORD_FIELDS, SCENE_FIELDS
from wamhand_warp.tasks.registry import get_task, task_names


def test_the_series_and_record_sizes_are_those_of_a_real_record():
    """Record 0.1 s with the scene: every series the run records is declared with its dims (and no more
    dims than the array has), and the memory estimate's per-sample sizes are the arrays' own."""
    task = get_task("case_study")
    res = w.simulate(w.make_config(overrides={"duration": 0.1, "record_rate_hz": 100.0}))
    declared = {**RECORD_FIELDS, **SCENE_FIELDS}
    for key, value in res.record.items():
        if key in ("time", "body_names"):
            continue
        arr = np.asarray(value)
        assert key in task.series, key
        assert len(task.series[key].dims) == arr.ndim, key
        assert declared[key] == (int(np.prod(arr.shape[2:])), arr.dtype.itemsize), key
    assert set(declared) == {k for k in res.record if k not in ("time", "body_names")}
    assert task.record_bytes == (sum(n * b for n, b in RECORD_FIELDS.values()), sum(n * b for n, b in SCENE_FIELDS.values()))


def test_the_registry_lists_the_tasks_and_refuses_another_name():
    """Find case_study in the registry with its config class; an unknown name names the known ones."""
    assert "case_study" in task_names()
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    assert get_task("case_study").config() is ExperimentCfg
    with pytest.raises(ValueError, match="task: expected one of case_study"):
        get_task("nope")
