"""Interruption is a result, through the real command (subprocesses, real SIGINT / SIGTERM):

- a sweep (serial, ``--jobs 2``, ``--ray local``) signalled in the middle of a chunk exits 130, keeps
  only whole chunks (the cut chunk is not written), its manifest says ``interrupted``, it prints the
  resume command, and ``--resume`` then gives the table of an uninterrupted sweep;
- a run killed with SIGKILL leaves config.toml, a manifest saying ``running`` and a readable
  timeseries.h5; two runs started at once with the default folder both succeed;
- a signal while a run writes its outputs finishes the files being written, then exits 130.
"""

import json
import signal
import time

import pyarrow.parquet as pq
import pytest

SWEEP = ["sweep", "--param", "friction=grid(0.4,1.0,8)", "--chunk-size", "2", "--duration", "1"]


@pytest.fixture(scope="module")
def reference(cli, tmp_path_factory):
    """The results table of the uninterrupted sweep."""
    out = tmp_path_factory.mktemp("ref") / "sw"
    res = cli.run([*SWEEP, "--out", str(out)], timeout=900)
    assert res.returncode == 0, res.stderr
    return pq.read_table(out / "results.parquet")


def _interrupt_then_resume(cli, tmp_path, reference, sig, extra):
    out = tmp_path / "sw"
    proc = cli.start([*SWEEP, "--out", str(out), *extra], tmp_path)
    cli.wait_for(proc, lambda ln: "chunk 1/4" in ln)
    # at once, in the middle of the next chunk(s): a chunk of two 1 s worlds takes 0.3-0.6 s here, so
    # a wait of a second found a serial sweep finished, drawing its figures (exit 130, the results
    # complete, and no resume line, rightly)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert f"resume with: wamhand sweep --resume {out}" in err
    assert "Traceback" not in err
    done = sorted((out / "chunks").glob("chunk_*.parquet"))
    assert 1 <= len(done) < 4, done
    for path in done:  # only whole chunks: two rows, every metric of a 1 s run where it should be
        rows = pq.read_table(path).to_pylist()
        assert len(rows) == 2
        ref = {r["id"]: r for r in reference.to_pylist()}
        assert all(r == ref[r["id"]] for r in rows), path
    assert not list((out / "chunks").glob(".*tmp"))
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "interrupted" and man["extra"]["interrupted"] is True
    assert man["extra"]["chunks_done"] == len(done)
    res = cli.run(["sweep", "--resume", str(out), *extra], cwd=tmp_path, timeout=900)
    assert res.returncode == 0, res.stderr
    assert res.stderr.count("(chunk already on disk)") == len(done)
    assert pq.read_table(out / "results.parquet").equals(reference)
    assert json.loads((out / "manifest.json").read_text())["status"] == "completed"


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_serial_sweep_signal_mid_chunk_keeps_whole_chunks_and_resumes(cli, tmp_path, reference, sig):
    """Serial sweep, signal right after "chunk 1/4": exit 130, the cut chunk is not written, --resume
    gives the uninterrupted table."""
    _interrupt_then_resume(cli, tmp_path, reference, sig, [])


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_pool_sweep_signal_mid_chunk_keeps_whole_chunks_and_resumes(cli, tmp_path, reference, sig):
    """The same with --jobs 2 (the workers ignore the signal, the driver kills them)."""
    _interrupt_then_resume(cli, tmp_path, reference, sig, ["--jobs", "2"])


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_ray_sweep_signal_mid_chunk_keeps_whole_chunks_and_resumes(cli, tmp_path, reference, sig):
    """The same with --ray local (its tasks are cancelled; Ray's own SIGTERM handler does not win)."""
    pytest.importorskip("ray")
    _interrupt_then_resume(cli, tmp_path, reference, sig, ["--ray", "local", "--jobs", "2"])


@pytest.mark.slow
def test_kill_9_leaves_config_manifest_running_and_a_readable_timeseries(cli, tmp_path):
    """SIGKILL a run once it has simulated some time: config.toml, manifest.json saying "running"
    and a timeseries.h5 that reads, with the samples flushed so far. A block of the time series
    (1536 rows, about 3 s at N = 1) is written once the thread has compressed it, at the latest when
    the next block is made: past 6 s the first one is on disk whatever the machine's speed."""
    out = tmp_path / "run"
    proc = cli.start(["run", "--duration", "8", "--out", str(out), "--no-rerun"], tmp_path)
    cli.wait_for(proc, lambda ln: cli.sim_time(ln) >= 6.2)
    proc.kill()
    proc.wait(timeout=60)
    assert (out / "config.toml").is_file()
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"
    from wamhand_warp import config
    from wamhand_warp.io import timeseries
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    assert config.load_toml(ExperimentCfg, out / "config.toml").duration == 8.0
    t = timeseries.read(out / "timeseries.h5")["time"]
    assert len(t) > 0 and 0.0 < t[-1] <= 8.0
    assert not list(out.glob(".*tmp*"))


def test_two_default_folder_runs_started_together_both_succeed(cli, tmp_path):
    """Two runs with the default --out started in the same second get two folders."""
    procs = [cli.start(["run", "--duration", "0.05", "--no-rerun"], tmp_path) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1] for o in outs]
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 2
    for f in folders:
        assert json.loads((f / "manifest.json").read_text())["status"] == "completed"


def test_a_signal_while_writing_outputs_finishes_the_files_then_exits_130(cli, tmp_path):
    """SIGINT once "writing outputs" is printed: no traceback, exit 130, every file whole (the
    figures too), the manifest says interrupted."""
    out = tmp_path / "run"
    proc = cli.start(["run", "--duration", "0.3", "--out", str(out)], tmp_path)
    cli.wait_for(proc, lambda ln: ln.startswith("writing outputs"))
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)  # a second one
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "while writing the outputs" in err
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "interrupted"
    assert json.loads((out / "summary.json").read_text())["interrupted"] is False
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) >= 5 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert not list(out.rglob(".*tmp*"))
