"""MuJoCo's log kept with the run (engines/mujoco_log.py): a world that blows up in the C-free
fallback engine logs MuJoCo's warning into the run folder, not onto the console nor into the working
folder; restored, MuJoCo logs as it does by default."""

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from wamhand_warp.engines import mujoco_log

sys.path.insert(0, str(Path(__file__).parent))
from test_engine import _blast, _engine, _run  # noqa: E402

_ONE_JOINT = '<mujoco><worldbody><body><joint/><geom size=".1"/></body></worldbody></mujoco>'


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A working folder of its own, and MuJoCo's default log again after the test."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    yield cwd
    mujoco_log.restore()


def _nan_step():
    """One mj_step of a state with a NaN velocity: MuJoCo warns "Nan, Inf or huge value in QVEL"."""
    m = mujoco.MjModel.from_xml_string(_ONE_JOINT)
    d = mujoco.MjData(m)
    d.qvel[0] = np.nan
    mujoco.mj_step(m, d)


def test_a_diverged_worlds_warning_goes_to_the_run_folder(tmp_path, workdir, capfd):
    """A 1e12 N wrench on world 1 of 3 (mujoco_rollout): the world is flagged, and MuJoCo's one
    warning about it is the one line of run/mujoco_log.txt; the console and the working folder get none."""
    run = tmp_path / "run"
    run.mkdir()
    assert mujoco_log.keep_in(run) == run.resolve() / "mujoco_log.txt"
    eng = _engine(world_count=3, solver="mujoco_rollout")
    _run(eng, 50)
    assert _blast(eng, 1) == 1
    _run(eng, 5)
    lines = mujoco_log.read(run)
    assert len(lines) == 1 and lines[0].startswith("WARNING ")
    assert "Nan, Inf or huge value in QACC" in lines[0] and "Time = 0.0500" in lines[0]
    out, err = capfd.readouterr()
    assert "Nan, Inf" not in out + err
    assert not (workdir / "MUJOCO_LOG.TXT").exists()
    line = mujoco_log.summary_line(run)
    assert line == (f"MuJoCo logged one line: 'Nan, Inf or huge value in QACC at DOF 1. The simulation is unstable. "
                    f"Time = 0.0500.' (all in {run / 'mujoco_log.txt'})")  # fmt: skip


def test_restore_gives_mujocos_default_log_back(tmp_path, workdir, capfd):
    """Routed, a NaN step logs to the file only; restored, to stderr and MUJOCO_LOG.TXT (the default)."""
    mujoco_log.keep_in(tmp_path)
    _nan_step()
    assert len(mujoco_log.read(tmp_path)) == 1 and "QVEL" in mujoco_log.read(tmp_path)[0]
    assert "Nan, Inf" not in "".join(capfd.readouterr())
    mujoco_log.restore()
    _nan_step()
    assert "WARNING: Nan, Inf or huge value in QVEL" in capfd.readouterr().err
    assert "QVEL" in (workdir / "MUJOCO_LOG.TXT").read_text()
    assert len(mujoco_log.read(tmp_path)) == 1


def test_route_leaves_the_log_alone_where_the_folder_is_not_here(tmp_path, workdir):
    """A sweep folder not on this machine (a Ray node elsewhere), or a path over MuJoCo's 1023 bytes:
    False, and MuJoCo's configuration unchanged."""
    before = mujoco.MjLogConfig.get()
    assert mujoco_log.route(tmp_path / "absent" / "mujoco_log.txt") is False
    assert mujoco_log.route(tmp_path / ("x" * 1100)) is False
    after = mujoco.MjLogConfig.get()
    assert (after.logto_console, after.logto_file, after.logfile) == (before.logto_console, before.logto_file,
                                                                      before.logfile)  # fmt: skip


def test_summary_line_counts_the_lines_and_quotes_the_first(tmp_path):
    assert mujoco_log.summary_line(tmp_path) is None
    (tmp_path / "mujoco_log.txt").write_text("WARNING Tue Dec 22 08:58:52 2026: first thing.\n\n"
                                             "WARNING Tue Dec 22 08:58:55 2026: second thing.\n\n")  # fmt: skip
    assert mujoco_log.read(tmp_path) == ["WARNING Tue Dec 22 08:58:52 2026: first thing.",
                                         "WARNING Tue Dec 22 08:58:55 2026: second thing."]  # fmt: skip
    assert mujoco_log.summary_line(tmp_path) == (f"MuJoCo logged 2 lines, the first: 'first thing.' "
                                                 f"(all in {tmp_path / 'mujoco_log.txt'})")  # fmt: skip
