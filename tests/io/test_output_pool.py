"""OutputPool: spawned output workers draw the figures and write the recording (the same files as this
process draws), report a failed write as the OSError it was, a dead worker as one RuntimeError, and
leave no process behind."""

import errno
import os
import signal

import numpy as np
import pytest

from wamhand_warp.tasks.case_study.figures import FIGURE_FILES
from wamhand_warp.io.output_pool import OutputPool

FIGS = "wamhand_warp.tasks.case_study.figures"


def _record(n=3000):
    t = 0.002 * np.arange(1, n + 1)
    rng = np.random.default_rng(2)
    return {"time": t, "true_force": 5 + rng.random((n, 1, 4)), "tactile_force": 5 + rng.random((n, 1, 4)),
            "desired_force": np.full((n, 1, 3), 5.0), "interaction_wrench": rng.standard_normal((n, 1, 6)),
            "clik_error": 1e-4 * rng.standard_normal((n, 1, 9)), "object_pose_error": 1e-3 * rng.standard_normal((n, 1, 6)),
            "push_wrench": rng.standard_normal((n, 1, 6)), "grasp_margin": rng.random((n, 1)),
            "grasp_load": rng.random((n, 1, 6)), "grasp_capacity": np.full((n, 1, 6), 2.0)}  # fmt: skip


def test_the_workers_write_the_figures_a_process_draws_itself(tmp_path):
    """Six figures from two spawned workers, byte for byte the PNGs this process draws from the same
    record (the same code, Agg, no time stamps in the files); no temp file left; the workers exit."""
    from wamhand_warp.io.figure_worker import write_figures_atomic

    rec = _record()
    phases = {"motion start": 2.0, "motion end": 5.0}
    (tmp_path / "a").mkdir()
    pool = OutputPool(2, figures=FIGS, rerun=False).start()
    procs = [w.proc for w in pool._workers]
    try:
        written = pool.write(tmp_path / "a", phases, rec)
    finally:
        pool.close()
    assert sorted(os.path.basename(p) for p in written) == sorted(FIGURE_FILES)
    assert all(not p.is_alive() for p in procs)
    (tmp_path / "b").mkdir()
    write_figures_atomic(rec, tmp_path / "b", phases, FIGS)
    for name in FIGURE_FILES:
        assert (tmp_path / "a" / "figures" / name).read_bytes() == (tmp_path / "b" / "figures" / name).read_bytes(), name
    assert not [p for p in tmp_path.rglob("*") if ".tmp" in p.name]


def test_a_failed_write_is_the_oserror_it_was(tmp_path):
    """``figures`` is a file, not a folder: every figure task fails; the parent raises that OSError."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "figures").write_text("not a folder")
    with OutputPool(2, figures=FIGS, rerun=False) as pool, pytest.raises(OSError) as info:
        pool.write(out, {}, _record(200))
    assert info.value.errno in (errno.EEXIST, errno.ENOTDIR) and "figures" in str(info.value.filename)


def test_a_worker_that_dies_idle_leaves_its_share_to_the_other(tmp_path):
    """A worker killed (SIGKILL) while it waits: the survivor draws every figure, no error."""
    pool = OutputPool(2, figures=FIGS, rerun=False).start()
    try:
        assert pool.wait_ready(120)
        victim = pool._workers[1].proc
        os.kill(victim.pid, signal.SIGKILL)
        victim.join(30)
        written = pool.write(tmp_path, {}, _record(200))
    finally:
        pool.close()
    assert sorted(os.path.basename(p) for p in written) == sorted(FIGURE_FILES)


def test_a_worker_that_dies_busy_is_one_runtime_error(tmp_path):
    """A worker killed while it draws: the tasks begun elsewhere finish, then one RuntimeError names
    the figures and the exit code; nothing hangs, no temp file is left as a figure."""
    pool = OutputPool(2, figures=FIGS, rerun=False).start()
    try:
        assert pool.wait_ready(120)
        victim = pool._workers[1]

        def kill():  # called once both workers have a task
            assert victim.busy is not None
            os.kill(victim.proc.pid, signal.SIGKILL)

        with pytest.raises(RuntimeError, match=r"figures: drawing failed \(exit code -9\)"):
            pool.write(tmp_path, {}, _record(200), meanwhile=kill)
    finally:
        pool.close()
    for png in (tmp_path / "figures").glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_stop_flag_skips_a_recording_not_yet_begun(tmp_path):
    """stop() True when the recording would be handed out: the figures are drawn, no recording."""
    rec = _record(200)
    with OutputPool(1, figures=FIGS, rerun=False) as pool:
        written = pool.write(tmp_path, {}, rec, recording={"record": rec, "mjcf_text": None}, stop=lambda: True)
    assert not (tmp_path / "recording.rrd").exists()
    assert len(written) == len(FIGURE_FILES)
