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
    # files that are not UTF-8 TOML / not a rerun recording: the message names the file
    (["run", "--config", "{tmp}/latin1.toml"], "latin1.toml"),
    (["run", "--config", "{tmp}/binary.toml"], "binary.toml"),
    (["sweep", "{tmp}/latin1.toml"], "latin1.toml"),
    (["view", "{tmp}/garbage.rrd"], "garbage.rrd"),
    (["view", "{tmp}/config.toml"], "config.toml"),
    # a path the file system cannot hold
    (["run", "--out", "{tmp}/" + "a" * 300], "out"),
    (["sweep", "--param", "friction=[0.5]", "--out", "{tmp}/" + "b" * 300], "out"),
    # options that do not apply to the command
    (["sweep", "--param", "friction=[0.5]", "--alone"], "--alone"),
    (["sweep", "--param", "friction=[0.5]", "--no-rerun"], "--no-rerun"),
    (["sweep", "--param", "friction=[0.5,0.6]", "--samples", "5"], "samples"),
    (["sweep", "replay", "{sweep}", "0", "--param", "friction=[0.5]"], "--param"),
    (["sweep", "replay", "{sweep}", "0", "--jobs", "2"], "--jobs"),
    (["sweep", "replay", "{sweep}", "0", "--duration", "2"], "--duration"),
    (["sweep", "--bogus-flag"], "--bogus-flag"),
    # sweep folders: the message names the file / field and the command that fixes it
    (["sweep", "replay", "{sweep}", "-1"], "variant"),
    (["sweep", "replay", "{sweep}", "9"], "variant"),
    (["sweep", "--resume", "{sweep_corrupt}"], "rm {sweep_corrupt}/chunks/chunk_00001.parquet && wamhand sweep --resume"),
    (["sweep", "--resume", "{sweep_foreign}"], "chunk_00001.parquet belongs to another sweep"),
    (["sweep", "--resume", "{sweep_shifted}"], "chunk_00001.parquet holds variants"),
    (["sweep", "--resume", "{sweep_edited}"], "sweep.toml was edited"),
    (["sweep", "--resume", "{sweep_bad_chunk_size}"], "chunk_size: expected an integer >= 1, got 0"),
    (["sweep", "--resume", "{sweep_bad_json}"], "sweep.json is unreadable"),
    (["sweep", "replay", "{sweep_bad_chunk_size}", "0"], "chunk_size"),
]


def _make_sweep(folder, kind="ok"):
    """A sweep folder of friction=[0.4,0.5,0.6] in chunks of 1 (no physics: fake rows); chunk 0 is
    on disk, and ``kind`` damages it the way a person or a crash could."""
    from wamhand_warp import sweep as sw

    spec = sw.SweepSpec.from_cli(["friction=[0.4,0.5,0.6]"])
    _, chunk_dir, chunks, _ = sw.prepare_sweep(spec, folder, 1)
    meta = sw.runner.table_metadata(spec)
    sw.write_rows([sw.result_row(v, {"held": True}) for v in chunks[0]], chunk_dir / sw.chunk_name(0), meta)
    if kind == "corrupt":
        (chunk_dir / sw.chunk_name(1)).write_bytes(b"PAR1 this is not a parquet file")
    elif kind == "foreign":
        other = sw.SweepSpec.from_cli(["friction=[0.1,0.2,0.3]"])
        sw.write_rows([sw.result_row(v, {"held": True}) for v in sw.variants(other)[1:2]], chunk_dir / sw.chunk_name(1),
                      sw.runner.table_metadata(other))  # fmt: skip
    elif kind == "shifted":
        sw.write_rows([sw.result_row(v, {"held": True}) for v in chunks[2]], chunk_dir / sw.chunk_name(1), meta)
    elif kind == "edited":
        toml = folder / "sweep.toml"
        toml.write_text(toml.read_text().replace("0.6", "0.7"))
    elif kind == "bad_chunk_size":
        import json

        m = json.loads((folder / "sweep.json").read_text())
        (folder / "sweep.json").write_text(json.dumps(dict(m, chunk_size=0)))
    elif kind == "bad_json":
        (folder / "sweep.json").write_text("{ not json")
    return folder


#: The classes of bad input and fault (faults outside run, and the size / value / path classes), each
#: recognised by what its rows pass on the command line: the tables must keep a row of every class.
INPUT_CLASSES = {
    "a size the machine cannot hold": lambda a: HUGE in a or "100000" in a,
    "a missing or unwritable path": lambda a: any("missing" in x or x.startswith("/proc") for x in a),
    "a file that is not UTF-8 TOML": lambda a: any("latin1" in x or "binary" in x for x in a),
    "a file that is not a rerun recording": lambda a: a[0] == "view" and any(x.endswith((".rrd", ".toml")) for x in a),
    "a name over the file-name limit": lambda a: any(len(x) > 255 for x in a),
    "an option that does not apply": lambda a: any(x in ("--alone", "--no-rerun", "--samples") for x in a)
    or (a[:2] == ["sweep", "replay"] and any(x.startswith("--") for x in a)),
    "a corrupt or foreign chunk": lambda a: any(x in ("{sweep_corrupt}", "{sweep_foreign}", "{sweep_shifted}") for x in a),
    "an edited or broken sweep.toml / sweep.json": lambda a: any(x in ("{sweep_edited}", "{sweep_bad_json}", "{sweep_bad_chunk_size}") for x in a),
    "a replay id out of range": lambda a: a[:2] == ["sweep", "replay"] and a[-1] in ("-1", "9"),
}
#: ... and of the checks before the build (the config table).
CONFIG_CLASSES = {
    "an impossible mass": lambda a: any("object_mass=1e30" in x for x in a),
    "a microscopic object": lambda a: any("object_size=[1e-6" in x for x in a),
    "a palm out of reach": lambda a: any("palm_position" in x for x in a),
    "a run shorter than a step": lambda a: "1e-9" in a,
    "a seed over its type": lambda a: str(2**70) in a,
    "cuda without a GPU": lambda a: any(x.startswith(("cuda", "sim.device=cuda")) for x in a),
    "a value outside a closed set": lambda a: any("contact_normals=" in x or "push.shape=" in x for x in a),
    "a derived key": lambda a: any("palm_yaw=" in x or "desired_normal_forces=" in x or "table_tilt=" in x for x in a),
}


@pytest.mark.parametrize("table, classes", [("CASES", INPUT_CLASSES), ("CONFIG_CASES", CONFIG_CLASSES)])
def test_every_class_of_bad_input_has_a_row(table, classes):
    """Find at least one row of every class in its table (a class whose rows are dropped fails here)."""
    rows = [args for args, _ in globals()[table]]
    missing = [name for name, is_of_class in classes.items() if not any(is_of_class(a) for a in rows)]
    assert missing == []


@pytest.mark.parametrize("args, field", CASES, ids=[" ".join(a) or "empty" for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, monkeypatch, args, field):
    """Reject the input with exit 2 and one line naming the field; leave every folder as it was."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad.toml").write_text("this is = = not toml")
    (tmp_path / "latin1.toml").write_bytes('[scene]\n# masse de l\'objet (kg) \xe9t\xe9\nobject_mass = 0.5\n'.encode("latin-1"))
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)))
    (tmp_path / "garbage.rrd").write_bytes(b"\x00garbage, not a recording")
    (tmp_path / "config.toml").write_text("[scene]\nobject_mass = 0.5\n")
    subs = {"{tmp}": str(tmp_path), "{file}": str(tmp_path / "afile"), "{full}": str(tmp_path / "full"),
            "{empty}": str(tmp_path / "empty"), "{bad_toml}": str(tmp_path / "bad.toml")}  # fmt: skip
    for kind in ("ok", "corrupt", "foreign", "shifted", "edited", "bad_chunk_size", "bad_json"):
        key = "{sweep}" if kind == "ok" else "{sweep_" + kind + "}"
        if any(key in a for a in args):
            subs[key] = str(_make_sweep(tmp_path / f"sweep_{kind}", kind))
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
    for k, v in subs.items():
        field = field.replace(k, v)
    assert lines[0].startswith("error: ") and field in lines[0], lines[0]
    assert "Traceback" not in result.output
    assert _snapshot(tmp_path) == before
    assert not os.path.exists("/proc/x")


# Checks before the work and one owner per config key: refused while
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
    (["run", "--set", "scenario.push.shape=square"], "scenario.push.shape: expected one of 'raised_cosine', 'min_jerk'"),
    (["run", "--set", "scene.palm_yaw=0.1"], "scene.palm_yaw is set by the case study from scenario.motion.initial_yaw; set that instead"),
    (["run", "--set", "controller.grasp.desired_normal_forces=[4,4,8]"],
     "controller.grasp.desired_normal_forces is set by the case study from scenario.grasp.desired_normal_forces; set that instead"),
    (["run", "--set", "controller.hand_model.compensation=static"],
     "controller.hand_model.compensation is set by the controller from controller.h_comp_mode; set that instead"),
    (["run", "--config", "{derived_toml}"], "scene.table_height is set by the case study from scenario.table.height"),
    (["sweep", "--param", "friction=[0.5]", "--set", "scene.object_mass=1e30"], "scene.object_mass: expected a finite number > 0"),
    (["sweep", "--param", "friction=[0.5]", "--set", "scene.table_tilt=[0.1,0]"], "scene.table_tilt is set by the case study from scenario.table.tilt"),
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
