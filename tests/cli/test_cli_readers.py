"""Readers that survive damage: `show`, `view`, `sweep replay`, `open_run` and `load_sweep` given a
damaged file (binary, the wrong JSON type or schema, a corrupt or truncated Parquet file, a truncated
recording) say in one line which file, what is wrong and the fix; exit 2, no traceback."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from wamhand_warp.cli import app


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A 0.05 s run with its recording, and a 4-variant sweep (made once)."""
    root = tmp_path_factory.mktemp("made")
    env = dict(os.environ, COLUMNS="200")
    for args in (["run", "--duration", "0.05", "--out", str(root / "run")],
                 ["sweep", "--param", "friction=grid(0.4,1.0,4)", "--chunk-size", "2", "--duration", "0.05",
                  "--out", str(root / "sw")]):  # fmt: skip
        res = subprocess.run([sys.executable, "-m", "wamhand_warp", *args], cwd=root, env=env, text=True,
                             capture_output=True, timeout=600)  # fmt: skip
        assert res.returncode == 0, res.stderr
    return root


@pytest.fixture
def run_dir(made, tmp_path):
    return Path(shutil.copytree(made / "run", tmp_path / "run"))


@pytest.fixture
def sweep_dir(made, tmp_path):
    return Path(shutil.copytree(made / "sw", tmp_path / "sw"))


def _one_line(result, *needles):
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize(("content", "what"), [
    (b"\x00\xff\xfe binary", "is not JSON text (a binary byte"),
    (b"[]", "expected a JSON object, got a list"),
    (b"", "is empty"),
    (b'{"worlds": [{"world": 0}]', "is not valid JSON"),
    (b'{"verdict": "held"}', "has no key 'worlds'"),
    (b'{"worlds": "x", "world_count": 1, "duration_s": 1.0, "wall_time_s": 1.0}', "'worlds': expected a list, got a string"),
    (b'{"worlds": [3], "world_count": 1, "duration_s": 1.0, "wall_time_s": 1.0}', "worlds[0]: expected an object"),
    (b'{"worlds": [{"world": 0, "object_slip_m": "abc"}], "world_count": 1, "duration_s": 1.0, "wall_time_s": 1.0}',
     "a value of the wrong type"),
], ids=["binary", "list", "empty", "cut", "no-worlds", "worlds-str", "world-int", "value-str"])  # fmt: skip
def test_show_refuses_a_damaged_summary_in_one_line(run_dir, content, what):
    """`wamhand show RUN` with a damaged summary.json: one line naming the file, the damage and the fix."""
    (run_dir / "summary.json").write_bytes(content)
    _one_line(CliRunner().invoke(app, ["show", str(run_dir)]), str(run_dir / "summary.json"), what, "run it again")


def test_show_of_an_intact_run_still_prints_its_table(run_dir):
    """The intact run's summary prints its table and verdict (exit 0)."""
    res = CliRunner().invoke(app, ["show", str(run_dir)])
    assert res.exit_code == 0, res.output
    assert "verdict:" in res.output and "case study: 1 world(s)" in res.output


def _truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _garble(path):
    data = bytearray(path.read_bytes())
    data[-12:-4] = b"\x00" * 8  # the footer's length and magic
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", [_truncate, _garble], ids=["truncated", "corrupt"])
def test_show_and_load_sweep_refuse_a_damaged_results_table(sweep_dir, damage):
    """A truncated or corrupt results.parquet: `show` and `load_sweep` name it and say to rebuild it
    from the chunks with --resume."""
    from wamhand_warp import load_sweep

    path = sweep_dir / "results.parquet"
    damage(path)
    _one_line(CliRunner().invoke(app, ["show", str(sweep_dir)]), str(path), "is not a whole Parquet file",
              f"wamhand sweep --resume {sweep_dir}")  # fmt: skip
    with pytest.raises(ValueError, match="is not a whole Parquet file.*rebuild it from the chunks"):
        load_sweep(sweep_dir)


def test_the_rebuild_that_show_names_gives_back_the_table(sweep_dir):
    """The fix `show` names (remove the damaged table, resume) rebuilds the same table from the chunks."""
    import pyarrow.parquet as pq

    path = sweep_dir / "results.parquet"
    before = pq.read_table(path)
    _truncate(path)
    path.unlink()
    res = subprocess.run([sys.executable, "-m", "wamhand_warp", "sweep", "--resume", str(sweep_dir)], text=True,
                         capture_output=True, timeout=600)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert pq.read_table(path).equals(before)


def test_show_refuses_a_damaged_sweep_manifest(sweep_dir):
    """A sweep's manifest.json that is a list: one line naming it."""
    (sweep_dir / "manifest.json").write_text("[1, 2]")
    _one_line(CliRunner().invoke(app, ["show", str(sweep_dir)]), str(sweep_dir / "manifest.json"), "got a list")


@pytest.mark.parametrize("damage", [_truncate, _garble], ids=["truncated", "corrupt"])
def test_replay_refuses_a_damaged_chunk_with_the_fix_and_writes_nothing(sweep_dir, damage):
    """`sweep replay` of a row in a truncated or corrupt chunk: one line naming the chunk and the fix
    (delete it and resume); no replay folder made."""
    chunk = sweep_dir / "chunks" / "chunk_00000.parquet"
    damage(chunk)
    res = CliRunner().invoke(app, ["sweep", "replay", str(sweep_dir), "1"])
    _one_line(res, str(chunk), "is not a whole Parquet file", f"rm {chunk} && wamhand sweep --resume {sweep_dir}")
    assert not (sweep_dir / "replay-1").exists()


def test_view_verifies_a_recording_before_it_says_open(run_dir, monkeypatch):
    """`wamhand view` of a truncated recording.rrd: one line (rerun rrd verify's finding), exit 2; the
    intact recording passes (exit 0)."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = CliRunner().invoke(app, ["view", str(run_dir)])
    assert res.exit_code == 0, res.output
    _truncate(run_dir / "recording.rrd", 0.6)
    _one_line(CliRunner().invoke(app, ["view", str(run_dir)]), str(run_dir / "recording.rrd"), "rerun rrd verify says",
              "record it again")  # fmt: skip


def test_open_run_names_a_damaged_summary(run_dir):
    """`open_run` on a summary.json that is a list: ValueError naming the file."""
    from wamhand_warp import open_run

    (run_dir / "summary.json").write_text("[]")
    with pytest.raises(ValueError, match="summary.json: expected a JSON object, got a list; run it again"):
        open_run(run_dir)
