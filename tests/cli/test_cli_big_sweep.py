"""Big work announced before it starts: a sweep's first line is its size (variants, chunks, estimated
time and where its rate came from, memory), its variants are made lazily (10^6 of them cost no memory
before their chunk), and one estimated at more than an hour waits 5 s unless --yes (Ctrl-C in the
wait: nothing written)."""

import json
import os
import subprocess
import sys

import pytest

#: Runs the command, then prints its peak RSS [kB] as the last stderr line: VmHWM of /proc/self/status
#: (ru_maxrss would keep the forking test process's own peak across the exec).
WRAP = ("import runpy, sys\nsys.argv = ['wamhand', *sys.argv[1:]]\ntry:\n"
        "    runpy.run_module('wamhand_warp', run_name='__main__')\nfinally:\n"
        "    hwm = [ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM')]\n"
        "    print('maxrss_kb', hwm[0], file=sys.stderr)\n")  # fmt: skip

GRID_1E6 = ["--param", "friction=grid(0.3,1.0,1000)", "--param", "object_mass=grid(0.2,0.5,1000)"]
SAMPLES_1E6 = ["--param", "friction=uniform(0.3,1.0)", "--samples", "1000000"]


def sweep(args, tmp_path, at, sig="SIGTERM"):
    env = dict(os.environ, COLUMNS="200", WAMHAND_TEST_SIGNAL_AT=f"{at}:{sig}")
    res = subprocess.run([sys.executable, "-c", WRAP, "sweep", *args, "--out", str(tmp_path / "sw")], cwd=tmp_path, env=env,
                         text=True, capture_output=True, timeout=600)  # fmt: skip
    rss = int(res.stderr.splitlines()[-1].split()[1])
    return res, rss


@pytest.mark.parametrize("args", [GRID_1E6, SAMPLES_1E6], ids=["grid", "samples"])
def test_a_sweep_of_a_million_variants_announces_itself_first_and_waits(tmp_path, args):
    """10^6 variants (a 1000 x 1000 grid, or --samples 1000000): the first stderr line is the size line
    (1000000 variants, 15625 chunks, an estimate over an hour and its source, memory); the wait that
    follows (no --yes) ends with Ctrl-C as exit 130 with nothing written; the process stayed under
    200 MB RSS, within 20 MB of a 4-variant sweep stopped at the same instant (the variants are not
    made: 670 MB and 60-188 s before)."""
    (tmp_path / "small").mkdir()
    small, rss_small = sweep(["--param", "friction=grid(0.3,1.0,4)"], tmp_path / "small", "size line")
    assert small.returncode == 130 and small.stderr.startswith("sweep size: 4 variants"), small.stderr
    res, rss = sweep(args, tmp_path, "size wait", "SIGINT")
    lines = res.stderr.splitlines()
    assert lines[0].startswith("sweep size: 1000000 variants in 15625 chunks of 64, 4e+07 world-seconds; estimated "), lines[0]
    assert "world-s/s" in lines[0] and "memory ~" in lines[0]
    assert lines[1].startswith("this sweep is estimated at more than 1 h: it starts in 5 s")
    assert res.returncode == 130 and "interrupted (SIGINT) during size wait: nothing written" in res.stderr
    assert not (tmp_path / "sw").exists()  # the folder made for it is removed again
    assert rss < 200_000 and rss - rss_small < 20_000, (rss, rss_small)


def test_the_variants_of_a_million_cost_no_memory_before_the_first_chunk(tmp_path):
    """Stopped as its chunks start (engine loaded, folder made, sweep.json written): a sweep of 10^6
    variants holds less than 20 MB more than one of 4 (the engine's own start-up is the same for both)."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    small, rss_small = sweep(["--param", "friction=grid(0.3,1.0,4)", "--yes"], tmp_path / "a", "chunks")
    assert small.returncode == 130, small.stderr
    big, rss_big = sweep([*GRID_1E6, "--yes"], tmp_path / "b", "chunks")
    assert big.returncode == 130, big.stderr
    assert "this sweep is estimated" not in big.stderr  # --yes: no wait
    assert json.loads((tmp_path / "b" / "sw" / "sweep.json").read_text())["variant_count"] == 1_000_000
    assert rss_big - rss_small < 20_000, (rss_small, rss_big)


def test_a_small_sweep_says_its_size_and_does_not_wait(tmp_path):
    """4 short variants: the size line, no wait line."""
    res, _ = sweep(["--param", "friction=grid(0.3,1.0,4)", "--duration", "0.05"], tmp_path, "chunks")
    assert res.stderr.splitlines()[0].startswith("sweep size: 4 variants in 1 chunks of 64, 0.2 world-seconds")
    assert "this sweep is estimated" not in res.stderr


def test_the_estimate_uses_this_folder_then_this_machine_then_the_fallback(tmp_path, monkeypatch):
    """The rate comes from the folder's manifest (a resume), else from the last sweep on this machine,
    else the stated fallback per core; the time is world-seconds over it."""
    from wamhand_warp.sweep import size

    monkeypatch.setenv("WAMHAND_CACHE", str(tmp_path / "cache"))  # no rate measured here yet
    seconds, source = size.estimate(1000, 10.0, "mujoco_c", 10, None, cores=2)
    assert seconds == pytest.approx(10_000 / (2 * size.FALLBACK_WORLD_S_PER_S)) and "ESTIMATE" in source
    size.remember_rate("mujoco_c", world_seconds=400.0, wall_s=8.0, chunk_world_s=640.0)  # 50 world-s/s
    size.remember_rate("mujoco_c", world_seconds=4.0, wall_s=8.0, chunk_world_s=20.0)  # shorter chunks: not kept
    seconds, source = size.estimate(1000, 10.0, "mujoco_c", 10, None, cores=2)
    assert seconds == pytest.approx(200.0) and "measured on this machine" in source
    assert size.estimate(1000, 10.0, "mujoco_warp", 10, None, cores=2)[1].endswith("measured on this machine yet")
    folder = tmp_path / "sw"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps({"wall_time_s": 20.0, "extra": {"chunks_done": 4}}))
    seconds, source = size.estimate(1000, 10.0, "mujoco_c", 10, folder, cores=2)  # 4 x 10 x 10 s in 20 s: 20 world-s/s
    assert seconds == pytest.approx(500.0) and "this folder" in source
    assert size.is_big(3601.0) and not size.is_big(3600.0)
