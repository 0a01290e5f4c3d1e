"""A signal at every phase of run, sweep, sweep replay and validate, delivered by the test hook
``WAMHAND_TEST_SIGNAL_AT=<phase>[:SIG]`` (the process signals itself as it enters the phase): each
ends like a signal in the loop (exit 130, one line naming the signal and the phase, no traceback),
leaves either no folder or one whose manifest says "interrupted" (nothing unfinished looks
finished), and a resume (or a second replay) completes it to the same table.

SIGINT cases start with SIGINT ignored (as a background job of a script inherits it): wamhand
overrides an inherited ignored SIGINT in every command.
"""

import json
import os
import signal
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

SWEEP = ["sweep", "--param", "friction=grid(0.4,1.0,4)", "--chunk-size", "2", "--duration", "0.05"]
RUN = ["run", "--duration", "0.05", "--no-rerun"]


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def wamhand(args, cwd, *, at=None, sig="SIGTERM", env=None, timeout=600):
    """Run the command with the signal hook at phase ``at`` (SIGINT: started with SIGINT ignored)."""
    e = dict(os.environ, COLUMNS="200", **(env or {}))
    if at is not None:
        e["WAMHAND_TEST_SIGNAL_AT"] = f"{at}:{sig}"
    return subprocess.run([sys.executable, "-m", "wamhand_warp", *args], cwd=cwd, env=e, text=True,
                          capture_output=True, timeout=timeout,
                          preexec_fn=_ignore_sigint if sig == "SIGINT" else None)  # fmt: skip


def _interrupted_line(res, sig, phase):
    assert res.returncode == 130, res.stderr
    assert "Traceback" not in res.stderr, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith(f"interrupted ({sig})")]
    assert len(lines) == 1, res.stderr
    assert f"during {phase}" in lines[0] or (phase == "outputs" and "while" in lines[0]), lines[0]
    return lines[0]


def _nothing_unfinished_looks_finished(folder):
    """No folder, or a folder whose manifest says "interrupted" (never "running" or "completed"), and no
    temp file."""
    if not folder.exists():
        return None
    assert not [p for p in folder.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name], list(folder.rglob("*"))
    man = json.loads((folder / "manifest.json").read_text())
    assert man["status"] == "interrupted", man["status"]
    return man


def _phase_cases(phases):
    # one instant per phase; SIGINT and SIGTERM alternate over the phases
    return [pytest.param(p, ("SIGTERM", "SIGINT")[i % 2], id=f"{p}-{('SIGTERM', 'SIGINT')[i % 2]}")
            for i, p in enumerate(phases)]  # fmt: skip


RUN_PHASES = ["config", "device check", "folder", "build", "IK", "loop", "outputs"]


@pytest.mark.parametrize(("phase", "sig"), _phase_cases(RUN_PHASES))
def test_a_signal_in_any_phase_of_run_ends_like_one_in_the_loop(tmp_path, phase, sig):
    """`wamhand run` signalled as it enters each phase: exit 130, one line naming the phase, and no
    folder (before the simulation) or a manifest saying "interrupted" (once it simulated)."""
    out = tmp_path / "run"
    res = wamhand([*RUN, "--out", str(out)], tmp_path, at=phase, sig=sig)
    _interrupted_line(res, sig, phase)
    man = _nothing_unfinished_looks_finished(out)
    if phase in ("loop", "outputs"):
        assert man is not None and (out / "timeseries.h5").is_file()
    else:
        assert man is None, list(out.iterdir())


def test_a_sigint_during_the_build_of_a_background_run_is_not_lost(tmp_path):
    """A run started with SIGINT ignored (``cmd &`` in a script) and sent SIGINT during the scene build
    stops (exit 130), not runs to the end."""
    res = wamhand([*RUN, "--out", str(tmp_path / "r")], tmp_path, at="build", sig="SIGINT")
    _interrupted_line(res, "SIGINT", "build")
    assert not (tmp_path / "r").exists()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The table of the uninterrupted sweep."""
    cwd = tmp_path_factory.mktemp("ref")
    res = wamhand([*SWEEP, "--out", str(cwd / "sw")], cwd)
    assert res.returncode == 0, res.stderr
    return pq.read_table(cwd / "sw" / "results.parquet")


SWEEP_PHASES = ["config", "device check", "folder", "chunks", "chunk write", "results", "outputs"]


@pytest.mark.parametrize(("phase", "sig"), _phase_cases(SWEEP_PHASES))
def test_a_signal_in_any_phase_of_sweep_leaves_a_resumable_folder(tmp_path, reference, phase, sig):
    """`wamhand sweep` signalled as it enters each phase: exit 130, one line naming the phase; no folder,
    or one whose manifest says "interrupted" with only whole chunks; --resume then gives the table of
    the uninterrupted sweep."""
    out = tmp_path / "sw"
    res = wamhand([*SWEEP, "--out", str(out)], tmp_path, at=phase, sig=sig)
    _interrupted_line(res, sig, phase)
    man = _nothing_unfinished_looks_finished(out)
    if man is None:
        assert phase in ("config", "device check", "folder")
        return
    if phase != "outputs":
        assert not (out / "results.parquet").exists()
        assert f"resume with: wamhand sweep --resume {out}" in res.stderr
    res = wamhand(["sweep", "--resume", str(out)], tmp_path)
    assert res.returncode == 0, res.stderr
    assert pq.read_table(out / "results.parquet").equals(reference)
    assert json.loads((out / "manifest.json").read_text())["status"] == "completed"


REPLAY_PHASES = ["config", "folder", "replay set-up", "build", "IK", "loop", "outputs"]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("replayed")
    res = wamhand([*SWEEP, "--out", str(cwd / "sw")], cwd)
    assert res.returncode == 0, res.stderr
    return cwd / "sw"


@pytest.mark.parametrize(("phase", "sig"), _phase_cases(REPLAY_PHASES))
def test_a_signal_in_any_phase_of_replay_leaves_no_half_replay(tmp_path, swept, phase, sig):
    """`wamhand sweep replay` signalled as it enters each phase (its set-up included): exit 130, one line
    naming the phase, no folder left (or a manifest saying "interrupted"); the replay run again
    reproduces the row bit for bit."""
    dest = tmp_path / "rp"
    res = wamhand(["sweep", "replay", str(swept), "1", "--out", str(dest), "--no-rerun"], tmp_path, at=phase, sig=sig)
    _interrupted_line(res, sig, phase)
    _nothing_unfinished_looks_finished(dest)
    if dest.exists():
        import shutil

        shutil.rmtree(dest)
    res = wamhand(["sweep", "replay", str(swept), "1", "--out", str(dest), "--no-rerun"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "metrics equal the row bit for bit" in res.stdout
    assert json.loads((dest / "manifest.json").read_text())["status"] == "completed"


@pytest.mark.parametrize(("phase", "sig"), _phase_cases(["config", "checks"]))
def test_a_signal_in_validate_ends_in_one_line_and_writes_nothing(tmp_path, phase, sig):
    """`wamhand validate --quick --json F` signalled before or during its checks: exit 130, one line
    naming the phase, no JSON file and no temp file."""
    res = wamhand(["validate", "--quick", "--json", str(tmp_path / "v.json")], tmp_path, at=phase, sig=sig)
    _interrupted_line(res, sig, phase)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_signal_while_validate_writes_its_json_leaves_a_whole_file_or_none(tmp_path):
    """Validate signalled as it writes its JSON (after every check): exit 130, no temp file, the JSON
    whole or absent."""
    res = wamhand(["validate", "--quick", "--json", str(tmp_path / "v.json")], tmp_path, at="outputs")
    _interrupted_line(res, "SIGTERM", "outputs")
    assert [p.name for p in tmp_path.iterdir()] in ([], ["v.json"])


def _stopped(pid, timeout=300.0):
    """Wait until process ``pid`` is stopped (state T in /proc), e.g. by its own SIGSTOP."""
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        if state == "T":
            return True
        time.sleep(0.1)
    return False


def test_a_resume_beside_a_live_sweep_is_refused_then_takes_over_after_kill_9(tmp_path, reference):
    """A sweep holding its folder (stopped by its own SIGSTOP as it starts its chunks): `--resume` beside
    it is refused in one line naming its PID, and writes nothing; after `kill -9` of the first sweep,
    the same resume takes over the stale lock, says so, and completes to the uninterrupted table."""
    out = tmp_path / "sw"
    env = dict(os.environ, COLUMNS="200", WAMHAND_TEST_SIGNAL_AT="chunks:SIGSTOP")
    first = subprocess.Popen([sys.executable, "-m", "wamhand_warp", *SWEEP, "--out", str(out)], cwd=tmp_path, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        assert _stopped(first.pid), "the first sweep never reached its chunks"
        before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
        res = wamhand(["sweep", "--resume", str(out)], tmp_path)
        assert res.returncode == 2, res.stderr
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
        assert len(errors) == 1 and f"process {first.pid}" in errors[0] and f"kill {first.pid}" in errors[0], res.stderr
        assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
    finally:
        first.kill()  # SIGKILL: the lock file keeps its PID, the kernel drops the flock
        first.wait()
    assert (out / ".wamhand.lock").read_text().split()[0] == str(first.pid)
    res = wamhand(["sweep", "--resume", str(out)], tmp_path)
    assert res.returncode == 0, res.stderr
    assert f"took over the lock of {out} from process {first.pid}" in res.stderr
    assert pq.read_table(out / "results.parquet").equals(reference)
    assert not (out / ".wamhand.lock").exists()


def test_the_folder_lock_names_a_live_holder_and_takes_over_a_dead_one(tmp_path):
    """Library level: a lock held by a live process is refused naming its PID; after that process is
    killed (-9), the lock is taken over and the dead PID reported; release removes the file."""
    from wamhand_warp.io import folder_lock

    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom wamhand_warp.io.folder_lock import lock_folder\n"
                               f"lock_folder({str(tmp_path)!r})\nprint('held', flush=True)\ntime.sleep(600)"],
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(folder_lock.FolderLocked, match=f"being written by process {holder.pid}"):
            folder_lock.FolderLock(tmp_path, "out").acquire()
    finally:
        holder.kill()
        holder.wait()
    said = []
    lock = folder_lock.lock_folder(tmp_path, "out", say=said.append)
    assert lock.took_over == holder.pid and len(said) == 1 and str(holder.pid) in said[0]
    assert folder_lock.holds(tmp_path)
    folder_lock.release_folder(tmp_path)
    assert not (tmp_path / ".wamhand.lock").exists() and not folder_lock.holds(tmp_path)
