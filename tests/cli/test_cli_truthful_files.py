"""Files and settings that tell the truth: every output follows the umask, a --set the sweep overrides
is refused (or applied and said), every environment variable wamhand reads is checked with one line
naming it, its value and what it accepts, and an empty Warp cache path is named with what happens."""

import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from wamhand_warp.cli import app
from wamhand_warp.io import environment

ROOT = Path(__file__).resolve().parents[2]
SWEEP = ["sweep", "--param", "friction=grid(0.4,1.0,4)", "--chunk-size", "2", "--duration", "0.05"]


@pytest.mark.parametrize("umask", [0o022, 0o077], ids=["022", "077"])
def test_every_sweep_file_follows_the_umask(tmp_path, umask):
    """A sweep run under umask 022 writes every file 0644 (chunks and results.parquet included, which
    were 0600 whatever the umask), under 077 every file 0600."""
    out = tmp_path / "sw"
    res = subprocess.run([sys.executable, "-m", "wamhand_warp", *SWEEP, "--out", str(out)], cwd=tmp_path, text=True,
                         capture_output=True, timeout=600, preexec_fn=lambda: os.umask(umask))  # fmt: skip
    assert res.returncode == 0, res.stderr
    files = [p for p in out.rglob("*") if p.is_file()]
    assert {"results.parquet", "chunk_00000.parquet", "chunk_00001.parquet", "sweep.json", "manifest.json"} <= {p.name for p in files}
    modes = {str(p.relative_to(out)): oct(stat.S_IMODE(p.stat().st_mode)) for p in files}
    assert set(modes.values()) == {oct(0o666 & ~umask)}, modes


@pytest.mark.parametrize("how", ["--set", "spec"])
def test_a_sweep_refuses_a_world_count_it_would_override(tmp_path, how):
    """`--set sim.world_count=100` (or the same override in a spec file) in a sweep: one line naming the key
    and --chunk-size, exit 2, nothing written (the sweep sets the batch size itself)."""
    args = [*SWEEP, "--out", str(tmp_path / "sw")]
    if how == "--set":
        args += ["--set", "sim.world_count=100"]
    else:
        spec = tmp_path / "s.toml"
        spec.write_text('overrides = ["sim.world_count=100"]\n[params]\nfriction = [0.5, 0.8]\n')
        args = ["sweep", str(spec), "--out", str(tmp_path / "sw")]
    res = CliRunner().invoke(app, args)
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and "sim.world_count" in lines[0] and "--chunk-size 100" in lines[0], res.output
    assert not (tmp_path / "sw").exists()


def test_a_record_rate_the_sweep_caps_is_said():
    """A record rate the sweep's chunks replace is applied and said in one line; the default is silent."""
    from wamhand_warp import config
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
    from wamhand_warp.tasks.case_study.sweep_chunks import SWEEP_RECORD_RATE_HZ, sweep_changes

    assert sweep_changes(ExperimentCfg()) == []
    (line,) = sweep_changes(config.apply_overrides(ExperimentCfg(), ["record_rate_hz=1000"]))
    assert "record_rate_hz = 1000" in line and f"{SWEEP_RECORD_RATE_HZ:g} Hz" in line


BAD = {"WAMHAND_THREADS": "abc", "WAMHAND_STEP_TIMEOUT": "-1", "WAMHAND_NATIVE": "maybe",
       "WAMHAND_STARTUP_CACHE": "2", "WAMHAND_OUTPUTS_AHEAD": "yes", "WAMHAND_FIGURES_INLINE": "true",
       "WAMHAND_TIMING": "on", "WAMHAND_TEST_SIGNAL_AT": "build:SIGHUP", "WAMHAND_TEST_FAULT_AT": "folder:EPERM"}  # fmt: skip


@pytest.mark.parametrize(("name", "value"), list(BAD.items()), ids=list(BAD))
def test_a_bad_environment_variable_is_one_line_naming_it(tmp_path, name, value):
    """Each variable wamhand reads, set to a bad value: any command stops first with one line naming the
    variable, its value and what it accepts (exit 2, nothing written)."""
    res = CliRunner().invoke(app, ["run", "--duration", "0.05", "--out", str(tmp_path / "r")], env={name: value})
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1 and f"{name}={value!r}: expected" in lines[0], res.output
    assert environment.VARIABLES[name][0] in lines[0]
    assert not (tmp_path / "r").exists()


def test_good_values_of_every_variable_pass():
    """The values the README gives pass the check."""
    good = {"WAMHAND_THREADS": "2", "WAMHAND_STEP_TIMEOUT": "30", "WAMHAND_NATIVE": "off", "WAMHAND_STARTUP_CACHE": "0",
            "WAMHAND_OUTPUTS_AHEAD": "0", "WAMHAND_FIGURES_INLINE": "1", "WAMHAND_TIMING": "1", "WAMHAND_CACHE": "/tmp/c",
            "WARP_CACHE_PATH": "/tmp/w", "WAMHAND_TEST_SIGNAL_AT": "loop:SIGINT", "WAMHAND_TEST_FAULT_AT": "write3:EIO",
            "WAMHAND_TEST_WRITES_LOG": "/tmp/log"}  # fmt: skip
    assert set(good) == set(environment.VARIABLES)
    assert environment.check_environment(environ=dict(good)) == []


@pytest.mark.parametrize("name", ["WARP_CACHE_PATH", "WAMHAND_CACHE"])
def test_an_empty_cache_path_is_named_with_what_happens_instead(name):
    """An empty WARP_CACHE_PATH (Warp compiled 69 files into the working folder) or WAMHAND_CACHE: one
    warning naming it and the default cache used instead, and the variable then points there."""
    env = {name: "", "HOME": "/home/u"}
    said = []
    environment.check_environment(warn=said.append, environ=env)
    assert len(said) == 1 and name in said[0] and "using /home/u/.cache/" in said[0]
    assert env[name].startswith("/home/u/.cache/")


def test_the_cli_warns_for_an_empty_warp_cache_path(tmp_path):
    """Through the command: `WARP_CACHE_PATH= wamhand config show` says so in one warning line."""
    res = CliRunner().invoke(app, ["config", "show"], env={"WARP_CACHE_PATH": ""})
    assert res.exit_code == 0, res.output
    assert sum(ln.startswith("warning: WARP_CACHE_PATH is empty") for ln in res.output.splitlines()) == 1


def test_every_variable_the_code_or_the_readme_names_is_checked():
    """Every WAMHAND_* variable (and WARP_CACHE_PATH) named in the package's code or the README is in
    the checked list, and the list names no other."""
    names = set()
    for path in [ROOT / "README.md", *(ROOT / "wamhand_warp").rglob("*.py"), *(ROOT / "cli").rglob("*.py")]:
        names |= set(re.findall(r"\b(WAMHAND_[A-Z][A-Z_]*[A-Z]|WARP_CACHE_PATH)\b", path.read_text(encoding="utf-8")))
    assert names == set(environment.VARIABLES), (names ^ set(environment.VARIABLES))
