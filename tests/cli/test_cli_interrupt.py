"""Interrupts and resumes through the real command (subprocesses): SIGINT / SIGTERM during run and
sweep keep what was done; kill -9 then --resume (non-default chunk size) redoes no finished chunk and
gives the uninterrupted table; replay reproduces a row bit for bit."""

import json
import signal

import pyarrow.parquet as pq
import pytest

def _strict_json(path):
    def no_constants(name):
        raise ValueError(f"non-JSON constant {name} in {path}")

    return json.loads(path.read_text(), parse_constant=no_constants)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupting_run_writes_what_was_simulated(cli, tmp_path, sig):
    """Interrupt a 3 s run after 0.5 s: exit 130, say so, keep config, manifest, a summary marked
    interrupted (strict JSON), the time series and figures so far. The run starts with SIGINT ignored
    (a background job of a script): the command still honours it."""
    out = tmp_path / "run"
    proc = cli.start(["run", "--duration", "3", "--out", str(out), "--no-rerun"], tmp_path, sigint_ignored=True)
    cli.wait_for(proc, lambda ln: cli.sim_time(ln) >= 0.5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"interrupted ({signal.Signals(sig).name})" in err and str(out) in err
    summary = _strict_json(out / "summary.json")
    assert summary["interrupted"] is True
    assert 0.5 <= summary["duration_s"] < 3.0
    assert summary["grasp_force_rms_error_n"]["finger1"] is None and "grasp_force_rms_error_n" in summary["null_reasons"]
    for name in ("config.toml", "manifest.json", "timeseries.h5", "figures/fig3_contact_forces.png"):
        assert (out / name).is_file(), name
    from wamhand_warp.io import timeseries

    t = timeseries.read(out / "timeseries.h5")["time"]
    assert t[-1] == pytest.approx(summary["duration_s"])


def _sweep_args(out, chunk_size):
    return ["sweep", "--param", "friction=grid(0.4,1.0,6)", "--duration", "0.2", "--chunk-size", str(chunk_size),
            "--out", str(out)]


def test_sigint_sweep_keeps_finished_chunks_and_resumes(cli, tmp_path):
    """Interrupt a sweep after its 2nd chunk: exit 130 with the resume command; --resume (chunk size
    from sweep.json, with a warning for the options it ignores) finishes only the missing chunks. The
    sweep starts with SIGINT ignored (a background job of a script): the command still honours it."""
    out = tmp_path / "sw"
    # 16 chunks of one 0.2 s variant: the 14 after "chunk 2" take seconds, so the signal lands mid-sweep
    args = [a.replace("grid(0.4,1.0,6)", "grid(0.4,1.0,16)") for a in _sweep_args(out, 1)]
    proc = cli.start(args, tmp_path, sigint_ignored=True)
    cli.wait_for(proc, lambda ln: "chunk 2/16" in ln)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"resume with: wamhand sweep --resume {out}" in err
    done = sorted(p.name for p in (out / "chunks").iterdir())
    assert 2 <= len(done) < 16 and not (out / "results.parquet").exists()
    assert _strict_json(out / "manifest.json")["extra"]["interrupted"] is True
    stamps = {p: p.stat().st_mtime_ns for p in (out / "chunks").iterdir()}
    res = cli.run(["sweep", "--resume", str(out), "--chunk-size", "4",
                  "--seed", "3"], cwd=tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "warning: --chunk-size 4 ignored: the sweep in" in res.stderr and "chunks of 1" in res.stderr
    assert "warning: --seed ignored" in res.stderr
    assert res.stderr.count("(chunk already on disk)") == len(done)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # no finished chunk rewritten
    assert pq.read_table(out / "results.parquet").num_rows == 16


@pytest.mark.slow
def test_kill_9_then_resume_equals_an_uninterrupted_sweep(cli, tmp_path):
    """kill -9 a sweep in chunks of 2 after its first chunk; --resume without --chunk-size redoes no
    finished chunk, and the table equals an uninterrupted run's."""
    ref = tmp_path / "ref"
    res = cli.run(_sweep_args(ref, 2), cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "sw"
    proc = cli.start(_sweep_args(out, 2), tmp_path)
    cli.wait_for(proc, lambda ln: "chunk 1/3" in ln, timeout=600)
    proc.kill()  # SIGKILL: no handler runs
    proc.wait(timeout=60)
    done = sorted((out / "chunks").iterdir())
    assert 1 <= len(done) < 3
    stamps = {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in done}
    res = cli.run(["sweep", "--resume", str(out)], cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stderr.count("(chunk already on disk)") == len(done)
    assert {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in done} == stamps
    a, b = pq.read_table(out / "results.parquet"), pq.read_table(ref / "results.parquet")
    assert a.equals(b)


def _replay_check(cli, tmp_path, chunk_size):
    out = tmp_path / "sw"
    args = ["sweep", "--param", "friction=[0.5,0.9]", "--duration", "0.2", "--chunk-size", str(chunk_size), "--out", str(out)]
    res = cli.run(args, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    res = cli.run(["sweep", "replay", str(out), "1"], cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "metrics equal the row bit for bit" in res.stdout, res.stdout
    rep = out / "replay-1"
    summary = _strict_json(rep / "summary.json")
    assert summary["replay"]["metrics_equal_row"] is True and summary["replay"]["seed"] > 0
    row = pq.read_table(out / "results.parquet").to_pylist()[1]
    assert summary["object_slip_m"] == row["object_slip_m"] and summary["replay"]["seed"] == row["seed"]
    for name in ("config.toml", "manifest.json", "timeseries.h5", "figures/fig3_contact_forces.png", "recording.rrd"):
        assert (rep / name).is_file(), name
    return out


def test_replay_reproduces_a_row_bit_for_bit(cli, tmp_path):
    """Replay row 1 of a sweep in chunks of 2 (mujoco_c), by its chunk and alone as one world: both
    give metrics equal to the row's, bit for bit (a variant does not depend on its batch)."""
    out = _replay_check(cli, tmp_path, 2)
    res = cli.run(["sweep", "replay", str(out), "1", "--alone",
                  "--out", str(tmp_path / "alone")], cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "metrics equal the row bit for bit" in res.stdout, res.stdout
    assert _strict_json(tmp_path / "alone" / "summary.json")["replay"]["batch_worlds"] == 1


@pytest.mark.slow
def test_replay_of_a_mujoco_warp_row_is_bit_for_bit(cli, tmp_path):
    """Replay row 1 of a 2-world mujoco_warp chunk (its chunk rerun): metrics equal the row's."""
    out = tmp_path / "sw"
    args = ["sweep", "--param", "friction=[0.5,0.9]", "--duration", "0.2", "--chunk-size", "2", "--set",
            "sim.solver=mujoco_warp", "--out", str(out)]
    assert cli.run(args, cwd=tmp_path, timeout=600).returncode == 0
    res = cli.run(["sweep", "replay", str(out), "1"], cwd=tmp_path, timeout=600)
    assert res.returncode == 0 and "metrics equal the row bit for bit" in res.stdout, res.stdout + res.stderr


@pytest.mark.slow
def test_pool_and_ray_give_the_single_process_table_with_real_physics(cli, tmp_path):
    """Run the same 4-variant case-study sweep in this process, on a 2-process pool and on a local Ray:
    the three results tables are equal."""
    pytest.importorskip("ray")
    tables = []
    for name, extra in (("serial", []), ("pool", ["--jobs", "2"]), ("ray", ["--ray", "local", "--jobs", "2"])):
        out = tmp_path / name
        args = ["sweep", "--param", "friction=grid(0.4,1.0,4)", "--chunk-size", "1", "--duration", "0.2", "--out", str(out), *extra]
        res = cli.run(args, cwd=tmp_path, timeout=600)
        assert res.returncode == 0, res.stderr
        tables.append(pq.read_table(out / "results.parquet"))
    assert tables[1].equals(tables[0]) and tables[2].equals(tables[0])
