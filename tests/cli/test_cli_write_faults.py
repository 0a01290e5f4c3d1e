"""Write faults (ENOSPC, EIO) at every phase that writes, through the real command: the test hook
``WAMHAND_TEST_FAULT_AT=<phase>:<ERRNO>`` fails the first write of the phase as the disk would. Each
ends in one ``error:`` line naming the fault, exit 2, no traceback, no temp file; a folder is gone or
its manifest says "failed" (never "running" or "completed"); a sweep then resumes to the same table.
The fast set fails one write per phase; the slow set fails every write in turn (of a run, a sweep, a
replay and `validate --json`). A full disk
for real (a small tmpfs, root only) is tested too: a sweep's chunk writes, a replay.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

SWEEP = ["sweep", "--param", "friction=grid(0.4,1.0,4)", "--chunk-size", "2", "--duration", "0.05"]
RUN = ["run", "--duration", "0.05"]
WORDS = {"ENOSPC": "the disk is full", "EIO": "Input/output error"}


def wamhand(args, cwd, fault=None, env=None, timeout=600):
    e = dict(os.environ, COLUMNS="200", **(env or {}))
    if fault is not None:
        e["WAMHAND_TEST_FAULT_AT"] = fault
    return subprocess.run([sys.executable, "-m", "wamhand_warp", *args], cwd=cwd, env=e, text=True,
                          capture_output=True, timeout=timeout)  # fmt: skip


def _one_error(res, word):
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr, res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and word in errors[0], res.stderr
    return errors[0]


def _failed_or_gone(folder: Path, res=None):
    """No folder, or its manifest says "failed" (or still "running" where the fault was the manifest's
    own last rewrite, and the one line says so)."""
    if not folder.exists():
        return None
    assert not [p for p in folder.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name], list(folder.rglob("*"))
    man = json.loads((folder / "manifest.json").read_text())
    if res is not None and 'manifest.json still says "running"' in res.stderr:
        assert man["status"] == "running"
    else:
        assert man["status"] == "failed", man["status"]
    return man


def _cases(phases):
    return [pytest.param(p, ("ENOSPC", "EIO")[i % 2], id=f"{p}-{('ENOSPC', 'EIO')[i % 2]}") for i, p in enumerate(phases)]


@pytest.mark.parametrize(("phase", "code"), _cases(["folder", "loop", "outputs"]))
def test_a_write_fault_in_any_phase_of_run_is_one_line_and_a_failed_manifest(tmp_path, phase, code):
    """`wamhand run` with the first write of a phase failing: one line, exit 2, the folder gone (its
    first file could not be written) or its manifest saying "failed"."""
    out = tmp_path / "run"
    res = wamhand([*RUN, "--out", str(out)], tmp_path, f"{phase}:{code}")
    _one_error(res, WORDS[code])
    man = _failed_or_gone(out)
    assert (man is None) == (phase == "folder")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("ref")
    res = wamhand([*SWEEP, "--out", str(cwd / "sw")], cwd)
    assert res.returncode == 0, res.stderr
    return cwd / "sw"


@pytest.mark.parametrize(("phase", "code"), _cases(["folder", "chunk write", "results"]))
def test_a_write_fault_in_any_phase_of_sweep_fails_the_manifest_and_resumes(tmp_path, reference, phase, code):
    """`wamhand sweep` with the first write of a phase failing (sweep.toml, a chunk, results.parquet):
    one line, exit 2, manifest "failed", only whole chunks; --resume then gives the uninterrupted table."""
    out = tmp_path / "sw"
    res = wamhand([*SWEEP, "--out", str(out)], tmp_path, f"{phase}:{code}")
    _one_error(res, WORDS[code])
    if _failed_or_gone(out) is None:
        return
    for chunk in (out / "chunks").glob("*.parquet"):
        assert pq.read_table(chunk).equals(pq.read_table(reference / "chunks" / chunk.name))
    res = wamhand(["sweep", "--resume", str(out)], tmp_path)
    assert res.returncode == 0, res.stderr
    assert pq.read_table(out / "results.parquet").equals(pq.read_table(reference / "results.parquet"))


@pytest.mark.parametrize("code", ["ENOSPC", "EIO"])
def test_a_write_fault_while_replay_writes_is_one_line_not_a_traceback(tmp_path, reference, code):
    """`sweep replay` whose outputs cannot be written: one line, exit 2, manifest "failed"."""
    dest = tmp_path / "rp"
    res = wamhand(["sweep", "replay", str(reference), "1", "--out", str(dest), "--no-rerun"], tmp_path, f"outputs:{code}")
    _one_error(res, WORDS[code])
    _failed_or_gone(dest)


@pytest.mark.slow
def test_every_write_of_a_run_failing_in_turn_leaves_only_whole_files(tmp_path):
    """Count the writes of a run (WAMHAND_TEST_WRITES_LOG), then fail each one in turn with ENOSPC: every
    case is one line, exit 2, the folder gone or its manifest "failed", no temp file."""
    log = tmp_path / "writes.log"
    res = wamhand([*RUN, "--no-rerun", "--out", str(tmp_path / "count")], tmp_path, env={"WAMHAND_TEST_WRITES_LOG": str(log)})
    assert res.returncode == 0, res.stderr
    count = len(log.read_text().splitlines())
    assert count >= 4
    for n in range(1, count + 1):
        out = tmp_path / f"w{n}"
        res = wamhand([*RUN, "--no-rerun", "--out", str(out)], tmp_path, f"write{n}:ENOSPC")
        _one_error(res, "the disk is full")
        _failed_or_gone(out, res)


@pytest.mark.slow
def test_every_write_of_a_sweep_failing_in_turn_resumes_to_the_same_table(tmp_path, reference):
    """Fail each write of a sweep in turn (EIO): one line, exit 2, manifest "failed" or no folder, and
    --resume completes each to the uninterrupted table."""
    log = tmp_path / "writes.log"
    res = wamhand([*SWEEP, "--out", str(tmp_path / "count")], tmp_path, env={"WAMHAND_TEST_WRITES_LOG": str(log)})
    assert res.returncode == 0, res.stderr
    writes = [ln.split("\t") for ln in log.read_text().splitlines()]
    want = pq.read_table(reference / "results.parquet")
    for n, phase, _path in writes:
        if phase == "outputs" or _path.endswith("sweep_rates.json"):  # the figures (a warning) and the rate
            continue  # cache (for the next estimate) fail without failing the sweep
        out = tmp_path / f"w{n}"
        res = wamhand([*SWEEP, "--out", str(out)], tmp_path, f"write{n}:EIO")
        _one_error(res, "Input/output error")
        if _failed_or_gone(out, res) is not None and (out / "sweep.json").is_file():
            res = wamhand(["sweep", "--resume", str(out)], tmp_path)
            assert res.returncode == 0, res.stderr
            assert pq.read_table(out / "results.parquet").equals(want)


@pytest.mark.slow
def test_every_write_of_a_replay_failing_in_turn_is_one_line_and_a_failed_manifest(tmp_path, reference):
    """Count the writes of `sweep replay` (WAMHAND_TEST_WRITES_LOG), then fail each in turn (ENOSPC, EIO
    alternating): one line, exit 2, the replay folder gone or its manifest "failed", no temp file; the
    sweep replayed from is left as it was."""
    before = {p.name: p.read_bytes() for p in reference.rglob("*") if p.is_file()}
    log = tmp_path / "writes.log"
    args = ["sweep", "replay", str(reference), "1", "--no-rerun"]
    res = wamhand([*args, "--out", str(tmp_path / "count")], tmp_path, env={"WAMHAND_TEST_WRITES_LOG": str(log)})
    assert res.returncode == 0, res.stderr
    count = len(log.read_text().splitlines())
    assert count >= 3
    for n in range(1, count + 1):
        code = ("ENOSPC", "EIO")[n % 2]
        out = tmp_path / f"w{n}"
        res = wamhand([*args, "--out", str(out)], tmp_path, f"write{n}:{code}")
        _one_error(res, WORDS[code])
        _failed_or_gone(out, res)
    assert {p.name: p.read_bytes() for p in reference.rglob("*") if p.is_file()} == before


@pytest.mark.slow
def test_every_write_of_validate_json_failing_in_turn_is_one_line_after_the_table(tmp_path):
    """Count the writes of `validate --quick --json` (the JSON file), then fail each in turn with ENOSPC
    and with EIO: the table is printed (the checks' results are not lost), then one line naming the
    file and the fault, exit 2, neither the file nor a temp file left."""
    import re

    log = tmp_path / "writes.log"
    target = tmp_path / "v.json"
    args = ["validate", "--quick", "--json", str(target)]
    res = wamhand(args, tmp_path, env={"WAMHAND_TEST_WRITES_LOG": str(log)})
    assert res.returncode in (0, 1), res.stderr  # 1: a check failed; the file is written either way
    assert json.loads(target.read_text())["count"] >= 1
    target.unlink()
    writes = log.read_text().splitlines()
    assert len(writes) >= 1 and writes[-1].endswith(str(target))
    for n in range(1, len(writes) + 1):
        for code in ("ENOSPC", "EIO"):
            res = wamhand(args, tmp_path, f"write{n}:{code}")
            line = _one_error(res, WORDS[code])
            assert line.startswith("error: --json:") and str(target) in line, line
            assert re.search(r"\d+/\d+ checks", res.stdout + res.stderr), res.stdout
            assert not target.exists() and not list(tmp_path.rglob("*.tmp"))


@pytest.fixture
def small_disk(tmp_path):
    """A 200 kB tmpfs (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def test_a_full_disk_during_the_chunk_writes_leaves_the_sweep_manifest_failed(tmp_path, small_disk):
    """A sweep whose chunks fill a 200 kB disk: one line naming the chunk, exit 2, manifest "failed" (the
    failed chunk's file is closed and removed first, so the manifest fits), only whole chunks."""
    out = small_disk / "sw"
    res = wamhand(["sweep", "--param", "friction=grid(0.4,1.0,16)", "--chunk-size", "1", "--duration", "0.05",
                   "--out", str(out)], tmp_path)  # fmt: skip
    line = _one_error(res, "the disk is full")
    assert "chunk_" in line
    _failed_or_gone(out)
    for chunk in (out / "chunks").glob("*.parquet"):
        pq.read_table(chunk)


def test_a_full_disk_during_replay_is_one_line(tmp_path, reference, small_disk):
    """A replay into a 200 kB disk that its outputs do not fit: one line, exit 2, not an h5py traceback."""
    filler = small_disk / "filler"
    filler.write_bytes(b"\0" * 150_000)
    res = wamhand(["sweep", "replay", str(reference), "1", "--out", str(small_disk / "rp")], tmp_path)
    _one_error(res, "the disk is full")


@pytest.mark.parametrize("target", ["", "{tmp}", "/proc/x/v.json", "{tmp}/ro/v.json"], ids=["empty", "folder", "proc", "read-only"])
def test_validate_json_into_an_unusable_path_is_refused_before_any_check(tmp_path, monkeypatch, target):
    """`wamhand validate --json` into '', a folder, /proc/x/... or a read-only folder: one line, exit 2,
    before any check runs, and no *.tmp left."""
    from wamhand_warp.cli import app
    from wamhand_warp.tools import validate

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.geteuid() == 0 and target.endswith("ro/v.json"):
        pytest.skip("root writes into a read-only folder")
    monkeypatch.setattr(validate, "run_validation", lambda **k: pytest.fail("a check ran before --json was checked"))
    res = CliRunner().invoke(app, ["validate", "--quick", "--json", target.replace("{tmp}", str(tmp_path))])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: --json:"), res.output
    assert not list(tmp_path.rglob("*.tmp"))
