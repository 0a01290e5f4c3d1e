"""Faults of the machine, through the real command: one line, a documented exit code, no traceback,
nothing half-written (a full disk on a small tmpfs, a missing C compiler, an unwritable HOME), and the
run's verdict says when a world diverged (exit 1 under --strict)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

ENV = dict(os.environ, COLUMNS="200")


def _run(args, cwd, env=None, timeout=900):
    return subprocess.run([sys.executable, "-m", "wamhand_warp", *args], cwd=cwd, env=env or ENV, text=True,
                          capture_output=True, timeout=timeout)  # fmt: skip


def _errors(stderr):
    return [ln for ln in stderr.splitlines() if ln.startswith("error:")]


@pytest.fixture
def small_disk(tmp_path):
    """A 300 kB tmpfs (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def _whole_files(folder: Path):
    """No temp file left, every PNG and JSON whole."""
    assert not [p for p in folder.rglob("*") if ".tmp" in p.name], list(folder.rglob("*"))
    for p in folder.rglob("*.png"):
        assert p.stat().st_size > 0 and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
    for p in folder.rglob("*.json"):
        json.loads(p.read_text())


def test_a_full_disk_is_one_line_exit_2_and_leaves_only_whole_files(tmp_path, small_disk):
    """A run whose outputs do not fit on a 300 kB disk: exit 2, one error line saying the disk is
    full, no traceback; what is there is whole, the manifest says failed (or still running when even
    it could not be rewritten)."""
    out = small_disk / "run"
    res = _run(["run", "--duration", "0.3", "--out", str(out)], tmp_path)
    assert res.returncode == 2, res.stderr
    errors = _errors(res.stderr)
    assert len(errors) == 1 and "the disk is full" in errors[0], res.stderr
    assert "Traceback" not in res.stderr
    _whole_files(out)
    assert json.loads((out / "manifest.json").read_text())["status"] in ("failed", "running")
    assert (out / "config.toml").is_file()


def test_no_c_compiler_is_one_line_and_nothing_written(tmp_path):
    """No compiler on PATH and an empty native-engine cache: a working run, on the extension built at
    install time or on the C-free fallback with its warning line (else one line naming the problem,
    exit 2, no run folder)."""
    env = dict(ENV, PATH=str(tmp_path / "no-bin"), WAMHAND_CACHE=str(tmp_path / "cache"))
    env.pop("CC", None)
    out = tmp_path / "run"
    res = _run(["run", "--duration", "0.05", "--out", str(out), "--no-rerun"], tmp_path, env=env)
    assert "Traceback" not in res.stderr
    if res.returncode == 0:  # the extension built at install time, or the C-free fallback with a warning
        from wamhand_warp.engines.mjbatch import extension_path

        assert extension_path() is not None or "running the C-free fallback" in res.stderr, res.stderr
        assert (out / "manifest.json").is_file()
        return
    assert res.returncode == 2, res.stderr
    errors = _errors(res.stderr)
    assert len(errors) == 1 and "compiler" in errors[0], res.stderr
    assert not out.exists()


def test_unwritable_caches_fall_back_with_a_warning(monkeypatch, tmp_path):
    """HOME that cannot be written: both caches move to a folder of the temp dir, one warning each."""
    from wamhand_warp.io import limits

    monkeypatch.setenv("HOME", "/proc/no-home")
    for var in ("XDG_CACHE_HOME", "WARP_CACHE_PATH", "WAMHAND_CACHE"):
        # set, then removed: monkeypatch then restores the variable, also one ensure_caches sets (a
        # cache in tmp_path left in os.environ sent every later subprocess to a cold kernel cache)
        monkeypatch.setenv(var, "")
        monkeypatch.delenv(var)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    lines = limits.ensure_caches()
    assert len(lines) == 2 and all("not writable" in ln for ln in lines), lines
    for var in ("WARP_CACHE_PATH", "WAMHAND_CACHE"):
        assert os.environ[var].startswith(str(tmp_path)) and os.access(os.environ[var], os.W_OK)
    assert limits.ensure_caches() == []  # now writable: no second warning


@pytest.mark.slow
def test_a_run_with_home_unwritable_works_with_a_warning(tmp_path):
    """The whole run with HOME unwritable: warnings, exit 0, outputs written (kernels compiled once
    into the fallback cache)."""
    env = dict(ENV, HOME="/proc/no-home")
    for var in ("XDG_CACHE_HOME", "WARP_CACHE_PATH", "WAMHAND_CACHE", "MPLCONFIGDIR"):
        env.pop(var, None)
    out = tmp_path / "run"
    res = _run(["run", "--duration", "0.05", "--out", str(out), "--no-rerun"], tmp_path, env=env, timeout=3000)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and "warning: Warp kernel cache" in res.stderr
    assert json.loads((out / "manifest.json").read_text())["status"] == "completed"


def _fake_run(monkeypatch, *, held, diverged, duration, on_run=None):
    """Replace the physics of `wamhand run` by a one-world result (``held``, ``diverged``); ``on_run()``
    is called where the loop would run. Returns the CLI app."""
    from wamhand_warp.cli import app
    from wamhand_warp.tasks.case_study import study

    world = {"world": 0, "held": held, "diverged": diverged, "object_slip_m": None, "object_twist_deg_max": None,
             "grasp_force_rms_error_n": {}, "carry_force_rms_error_n": {}, "tactile_estimate_rms_error_n": {},
             "y_error_max_m": None, "table_contact_time_s": None}  # fmt: skip
    summary = {"world_count": 1, "duration_s": duration, "wall_time_s": 0.5, "real_time_factor": duration / 0.5,
               "solver": "mujoco_c", "interrupted": False, "worlds": [world],
               "aggregate": {"held_fraction": None if held is None else float(held), "diverged_count": int(diverged)}}  # fmt: skip
    if held is None:
        summary.update(held=None, verdict=f"not judged: run ended at {duration:g} s, before the grasp is established at 11 s")

    class FakeCase:
        scene_cfg = None

        def __init__(self, cfg):
            self.cfg = cfg

        def run(self, progress=None, should_stop=None, sink=None):
            if on_run is not None:
                on_run()
            return {"record": {"time": __import__("numpy").zeros(0)}, "summary": summary, "phases": {}}

    monkeypatch.setattr(study, "CaseStudy", FakeCase)
    monkeypatch.setattr("wamhand_warp.model.scene.scene_mjcf", lambda cfg: "")
    monkeypatch.setattr("wamhand_warp.tasks.case_study.outputs.write_outputs", lambda *a, **k: [])
    return app


def test_a_diverged_world_is_in_the_verdict_and_fails_strict(tmp_path, monkeypatch):
    """A run whose world diverged says DIVERGED on stderr and exits 1 under --strict (0 without);
    the manifest records the count. MuJoCo's warning is in the run folder's mujoco_log.txt, named on
    stderr. (The physics is replaced by a result with one diverged world, and one MuJoCo step of a NaN
    state.)"""
    import mujoco

    def nan_step():
        m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint/><geom size=".1"/></body></worldbody></mujoco>')
        d = mujoco.MjData(m)
        d.qvel[0] = float("nan")
        mujoco.mj_step(m, d)

    app = _fake_run(monkeypatch, held=False, diverged=True, duration=0.1, on_run=nan_step)
    runner = CliRunner()
    for strict, code in ((True, 1), (False, 0)):
        out = tmp_path / f"run-{strict}"
        res = runner.invoke(app, ["run", "--duration", "0.1", "--out", str(out), "--no-rerun", *(["--strict"] if strict else [])])
        assert res.exit_code == code, res.output
        assert "DIVERGED in 1 of 1 world(s)" in res.output
        assert "MuJoCo logged one line: 'Nan, Inf or huge value in QVEL at DOF 0." in res.output
        assert f"(all in {out.resolve() / 'mujoco_log.txt'})" in res.output
        assert "QVEL" in (out / "mujoco_log.txt").read_text()
        man = json.loads((out / "manifest.json").read_text())
        assert man["status"] == "completed" and man["extra"]["diverged_count"] == 1
        assert man["extra"]["mujoco_log_lines"] == 1
    assert mujoco.MjLogConfig.get().logto_console  # the command gave MuJoCo's default log back


def test_a_run_too_short_to_judge_says_so_not_that_the_object_was_dropped(tmp_path, monkeypatch):
    """A 2 s run decides no outcome (held_fraction None): no "not held in 100 %" line; exit 0, and
    under --strict exit 1 with a line saying that nothing was judged."""
    app = _fake_run(monkeypatch, held=None, diverged=False, duration=2.0)
    runner = CliRunner()
    for strict, code in ((False, 0), (True, 1)):
        out = tmp_path / f"run-{strict}"
        res = runner.invoke(app, ["run", "--duration", "2", "--out", str(out), "--no-rerun", *(["--strict"] if strict else [])])
        assert res.exit_code == code, res.output
        assert "verdict: not judged: run ended at 2 s" in res.output
        assert "not held in" not in res.output
        assert ("--strict: no world's outcome was judged" in res.output) is strict
