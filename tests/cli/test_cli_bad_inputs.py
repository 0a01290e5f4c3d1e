"""Bad input, through the real command line: exit code 2, one line naming the field, nothing written.

Every case fails before anything is allocated or simulated: the size limits are estimated from the
shapes (world count, duration x record rate, grid points, samples, chunk size), so none of these
allocates more than the CLI's imports.
"""

import os

import pytest
from typer.testing import CliRunner

from wamhand_warp.cli import app

runner = CliRunner()
HUGE = "1000000000"


def _snapshot(root):
    return {p: p.stat().st_mtime_ns for p in root.rglob("*")}


# (args, the text the one line must contain); "{tmp}" is the test's folder, "{file}" an existing file,
# "{full}" a non-empty folder, "{empty}" an empty folder, "{bad_toml}" a file that is not TOML
CASES = [
    # run: sizes
    (["run", "--world-count", "0"], "world_count"),
    (["run", "--world-count", HUGE], "world_count"),
    (["run", "--world-count", "100000"], "world_count"),
    (["run", "--set", f"sim.world_count={HUGE}"], "world_count"),
    (["run", "--duration", "1e9"], "duration"),
    (["run", "--duration", "1e7", "--world-count", "4"], "duration"),
    (["run", "--duration", "0"], "duration"),
    (["run", "--duration", "-1"], "duration"),
    (["run", "--duration", "nan"], "duration"),
    (["run", "--duration", "inf"], "duration"),
    (["run", "--set", "record_rate_hz=0"], "record_rate_hz"),
    (["run", "--set", "sim.dt=0"], "dt"),
    # run: paths and files
    (["run", "--out", "/proc/x"], "out"),
    (["run", "--out", ""], "out"),
    (["run", "--out", "{file}"], "out"),
    (["run", "--out", "{full}"], "out"),
    (["run", "--config", "{tmp}/missing.toml"], "config"),
    (["run", "--config", "{empty}"], "config"),
    (["run", "--config", ""], "config"),
    (["run", "--config", "{bad_toml}"], "bad.toml"),
    # run: values and options
    (["run", "--set", "scene.objct_mass=0.5"], "objct_mass"),
    (["run", "--set", "scene.object_mass=-1"], "object_mass"),
    (["run", "--set", "nonsense"], "override"),
    (["run", "--solver", "bogus"], "--solver"),
    (["run", "--seed", "-1"], "seed"),
    (["run", "--world-count", "abc"], "--world-count"),
    (["run", "--bogus-flag"], "--bogus-flag"),
    # sweep: sizes
    (["sweep", "--param", f"friction=grid(0.1,1,{HUGE})"], "params"),
    (["sweep", "--param", "friction=uniform(0.1,1)", "--samples", HUGE], "samples"),
    (["sweep", "--param", "friction=uniform(0.1,1)", "--samples", "1e9"], "--samples"),
    (["sweep", "--param", "friction=[0.5]", "--replicates", HUGE], "replicates"),
    (["sweep", "--param", "friction=grid(0.1,1,100000)", "--chunk-size", "100000"], "chunk-size"),
    (["sweep", "--param", "friction=[0.5]", "--duration", "1e9"], "duration"),
    (["sweep", "--param", "friction=[0.5]", "--chunk-size", "0"], "chunk-size"),
    (["sweep", "--param", "friction=[0.5]", "--jobs", "0"], "jobs"),
    (["sweep", "--param", "friction=[0.5]", "--replicates", "0"], "replicates"),
    (["sweep", "--param", "friction=[0.5]", "--duration", "0"], "duration"),
    # sweep: spec, values, paths
    (["sweep", "{tmp}/missing.toml"], "spec"),
    (["sweep", "{empty}"], "spec"),
    (["sweep", "{bad_toml}"], "sweep TOML"),
    (["sweep"], "sweep"),
    (["sweep", "--param", "objct_mass=[0.2]"], "objct_mass"),
    (["sweep", "--param", "object_mass=[0.2,9.0]"], "object_mass"),
    (["sweep", "--param", "friction"], "friction"),
    (["sweep", "--param", "friction=[0.5]", "--mode", "bogus"], "--mode"),
    (["sweep", "--param", "friction=[0.5]", "--seed", "-1"], "seed"),
    (["sweep", "--param", "friction=[0.5]", "--set", "scene.objct_mass=1"], "objct_mass"),
    (["sweep", "--param", "friction=[0.5]", "--out", "/proc/x"], "out"),
    (["sweep", "--param", "friction=[0.5]", "--out", ""], "out"),
    (["sweep", "--param", "friction=[0.5]", "--out", "{full}"], "out"),
    (["sweep", "--resume", "{tmp}/missing"], "resume"),
    (["sweep", "--resume", "{file}"], "resume"),
    (["sweep", "--resume", "{empty}"], "resume"),
    (["sweep", "--resume", ""], "resume"),
    (["sweep", "replay"], "replay"),
    (["sweep", "replay", "{tmp}/missing", "0"], "replay"),
    (["sweep", "replay", "{empty}", "0"], "replay"),
    # bench, view, config
    (["bench", "--world-counts", "0"], "world-counts"),
    (["bench", "--world-counts", HUGE], "world-counts"),
    (["bench", "--world-counts", "a,b"], "world-counts"),
    (["bench", "--steps", "0"], "steps"),
    (["bench", "--mode", "bogus"], "--mode"),
    (["bench", "--threads", "-1"], "threads"),
    (["bench", "--out", "/proc/x"], "out"),
    (["view", "{tmp}/missing"], "folder"),
    (["config", "show", "no_such_key_anywhere"], "config show"),
]


def test_the_table_has_at_least_40_cases():
    """Keep at least 40 bad inputs in the table."""
    assert len(CASES) >= 40


@pytest.mark.parametrize("args, field", CASES, ids=[" ".join(a) or "empty" for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, monkeypatch, args, field):
    """Reject the input with exit 2 and one line naming the field; leave every folder as it was."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad.toml").write_text("this is = = not toml")
    subs = {"{tmp}": str(tmp_path), "{file}": str(tmp_path / "afile"), "{full}": str(tmp_path / "full"),
            "{empty}": str(tmp_path / "empty"), "{bad_toml}": str(tmp_path / "bad.toml")}  # fmt: skip
    argv = []
    for a in args:
        for k, v in subs.items():
            a = a.replace(k, v)
        argv.append(a)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, argv)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1, result.output
    assert lines[0].startswith("error: ") and field in lines[0], lines[0]
    assert "Traceback" not in result.output
    assert _snapshot(tmp_path) == before
    assert not os.path.exists("/proc/x")


# Checks before the work (issue 14 item 4) and one owner per config key (issue 13 item 4): refused while
# the config is built or by the pre-build checks (tasks/case_study/preflight.py), before any model build
# and before the output folder; "{derived_toml}" is a config file that sets a derived key.
CONFIG_CASES = [
    (["run", "--set", "scene.object_mass=1e30"], "scene.object_mass: expected a finite number > 0 and <= 10 kg, got 1e+30"),
    (["run", "--set", "scene.object_size=[1e-6,0.1,0.1]"], "scene.object_size[0]: expected a finite number >= 0.01"),
    (["run", "--set", "scene.object_size=[0.1,0.3,0.1]"], "scene.object_size: the fingers cannot close on a 0.3 m wide"),
    (["run", "--set", "scene.palm_position=[1.5,0,1]"], "scene.palm_position: expected within the arm's reach"),
    (["run", "--duration", "1e-9"], "duration: expected at least one physics step, sim.dt = 0.001 s, got 1e-09"),
    (["run", "--seed", str(2**70)], f"sim.seed: expected an integer >= 0 and < 2**31, got {2**70}"),
    (["run", "--device", "cuda"], "sim.device: 'cuda' needs a CUDA GPU and this machine has none"),
    (["run", "--device", "cuda:0"], "sim.device: 'cuda:0' needs a CUDA GPU and this machine has none"),
    (["run", "--device", "gpu"], "sim.device: expected cpu | cuda | cuda:N, got 'gpu'"),
    (["run", "--set", "controller.contact_normals=normal"], "controller.contact_normals: expected one of 'tactile', 'nominal'"),
    (["run", "--set", "scenario.push_shape=square"], "scenario.push_shape: expected one of 'raised_cosine', 'min_jerk'"),
    (["run", "--set", "scene.palm_yaw=0.1"], "scene.palm_yaw is set by the case study from scenario.initial_object_yaw; set that instead"),
    (["run", "--set", "controller.grasp.desired_normal_forces=[4,4,8]"],
     "controller.grasp.desired_normal_forces is set by the case study from scenario.desired_normal_forces; set that instead"),
    (["run", "--set", "controller.hand_model.compensation=static"],
     "controller.hand_model.compensation is set by the controller from controller.h_comp_mode; set that instead"),
    (["run", "--config", "{derived_toml}"], "scene.table_height is set by the case study from scenario.table_height"),
    (["sweep", "--param", "friction=[0.5]", "--set", "scene.object_mass=1e30"], "scene.object_mass: expected a finite number > 0"),
    (["sweep", "--param", "friction=[0.5]", "--set", "scene.table_tilt=[0.1,0]"], "scene.table_tilt is set by the case study from scenario.table_tilt"),
    (["sweep", "--param", "friction=[0.5]", "--set", "sim.device=cuda"], "sim.device: 'cuda' needs a CUDA GPU"),
]  # fmt: skip


@pytest.mark.parametrize("args, line", CONFIG_CASES, ids=[" ".join(a) for a, _ in CONFIG_CASES])
def test_config_refusals_come_before_the_work(tmp_path, monkeypatch, args, line):
    """One line naming the key, the value and what is allowed (or the key to set instead), exit 2, no
    folder made and nothing written, before any build (the GPU count is that of a machine without one)."""
    from wamhand_warp.tasks.case_study import preflight

    monkeypatch.setattr(preflight, "cuda_device_count", lambda: 0)
    (tmp_path / "derived.toml").write_text("[scene]\ntable_height = 0.5\n")
    argv = [a.replace("{derived_toml}", str(tmp_path / "derived.toml")) for a in args] + ["--out", str(tmp_path / "out")]
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, argv)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith("error: ") and line in lines[0], result.output
    assert "building" not in result.output
    assert _snapshot(tmp_path) == before and not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()
