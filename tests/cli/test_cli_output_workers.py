"""`wamhand run` with its output workers started before the loop (WAMHAND_OUTPUTS_AHEAD=1) writes the
same run folder as with the outputs drawn after it in the main process (=0): summary.json equal but for
the wall-time fields, every figure byte for byte, a recording; a signal while the outputs are written
still finishes every file and exits 130; no worker process outlives the command."""

import json
import os
import signal
import subprocess
import sys
import time

WALL = {"wall_time_s", "env_steps_per_s", "real_time_factor"}


def _env(ahead: str) -> dict:
    return dict(os.environ, COLUMNS="200", WAMHAND_OUTPUTS_AHEAD=ahead, WAMHAND_TIMING="1")


def _run(out, ahead: str):
    return subprocess.run([sys.executable, "-m", "wamhand_warp", "run", "--duration", "0.4", "--out", str(out)],
                          env=_env(ahead), text=True, capture_output=True, timeout=600)  # fmt: skip


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in WALL}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def _children_of(pid: int) -> list[int]:
    """The output workers among ``pid``'s children (not multiprocessing's resource tracker, which
    exits on its own once its pipe closes)."""
    out = []
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            kids = [int(p) for p in f.read().split()]
    except OSError:  # pragma: no cover - not Linux
        return []
    for k in kids:
        try:
            with open(f"/proc/{k}/cmdline") as f:
                if "spawn_main" in f.read():
                    out.append(k)
        except OSError:
            pass
    return out


def _gone(pid: int) -> bool:
    """Exited (a zombie counts: this sandbox's init may not reap orphans)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def test_ahead_and_inline_write_the_same_run_folder(tmp_path):
    ahead, inline = tmp_path / "ahead", tmp_path / "inline"
    ra = _run(ahead, "1")
    assert ra.returncode == 0, ra.stderr
    assert "output workers started" in ra.stderr  # the workers did run before the loop
    assert "did ('recording_end',)" in ra.stderr  # the recording was written from the rows streamed during it
    ri = _run(inline, "0")
    assert ri.returncode == 0, ri.stderr
    assert "output workers started" not in ri.stderr
    sa, si = (json.loads((d / "summary.json").read_text()) for d in (ahead, inline))
    assert _strip(sa) == _strip(si)
    names = sorted(p.name for p in (ahead / "figures").glob("*.png"))
    assert len(names) == 6 and names == sorted(p.name for p in (inline / "figures").glob("*.png"))
    for n in names:
        assert (ahead / "figures" / n).read_bytes() == (inline / "figures" / n).read_bytes(), n
    for d in (ahead, inline):
        assert (d / "recording.rrd").stat().st_size > 10_000
        assert json.loads((d / "manifest.json").read_text())["status"] == "completed"
        assert not [p for p in d.rglob("*") if ".tmp" in p.name]


def _start_watching_workers(args, until):
    """Start ``wamhand run ARGS`` with the workers forced ahead; read its stderr until ``until(line)``.
    Returns the process and the pids of its children once it said "output workers started"."""
    proc = subprocess.Popen([sys.executable, "-m", "wamhand_warp", "run", *args], env=_env("1"), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    workers: list[int] = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300:
        line = proc.stderr.readline()
        if not line:
            break
        if "output workers started" in line:
            workers = _children_of(proc.pid)
        if until(line):
            break
    return proc, workers


def test_a_signal_while_the_workers_write_finishes_the_files_then_exits_130(tmp_path):
    """SIGINT (twice) once "writing outputs" is printed, the workers started ahead: exit 130, no
    traceback, every figure whole, manifest "interrupted", and the workers gone with the command."""
    out = tmp_path / "run"
    proc, workers = _start_watching_workers(["--duration", "0.4", "--out", str(out)],
                                            lambda line: line.startswith("writing outputs"))
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "while writing the outputs" in err
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) == 6 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert not list(out.rglob(".*tmp*"))
    assert len(workers) >= 1
    assert all(_gone(pid) for pid in workers), workers


def test_kill_9_of_the_command_leaves_no_worker(tmp_path):
    """SIGKILL the command during its loop: its warmed-up workers see their pipe close and exit."""
    out = tmp_path / "run"
    proc, workers = _start_watching_workers(["--duration", "20", "--no-rerun", "--out", str(out)],
                                            lambda line: line.startswith("sim ") and float(line.split()[1]) >= 1.0)
    assert len(workers) >= 1
    proc.kill()
    proc.wait(timeout=60)
    deadline = time.monotonic() + 60
    alive = list(workers)
    while alive and time.monotonic() < deadline:
        time.sleep(0.5)
        alive = [p for p in alive if not _gone(p)]
    assert not alive, alive
