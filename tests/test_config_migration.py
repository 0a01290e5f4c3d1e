"""config.toml's schema version: an older file loads with its renamed keys migrated (one warning that
lists them all), a key with no equivalent is refused with every such key named at once, and a
config.toml written before the version existed (tests/data/config_v0_0897350.toml) still loads to the
config a default run uses."""

import warnings
from pathlib import Path

import pytest

from wamhand_warp import config, config_migration
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

V0_FILE = Path(__file__).parent / "data" / "config_v0_0897350.toml"

#: Eight real keys of today's config, given old names that a fake version step 0 -> 1 renamed.
EIGHT = {"scene.object_mass": 0.5, "scene.friction": 0.6, "sim.seed": 7, "sim.iterations": 30,
         "scene.handle_length": 0.07, "sim.impratio": 5.0, "scene.grasp_squeeze": 0.02, "duration": 3.0}  # fmt: skip


def _old(key: str) -> str:
    head, _, leaf = key.rpartition(".")
    return f"old_{head.replace('.', '_')}.{leaf}_was" if head else f"{leaf}_was"


def _bump(monkeypatch, renamed=None, removed=None, version=1):
    monkeypatch.setattr(config_migration, "SCHEMA_VERSION", version)
    monkeypatch.setattr(config_migration, "RENAMED_KEYS", renamed or {})
    monkeypatch.setattr(config_migration, "REMOVED_KEYS", removed or {})


def test_the_config_toml_of_main_0897350_loads_to_the_default_config():
    """Load the config.toml a default run of main 0897350 wrote: it gives today's default ExperimentCfg,
    with at most one migration warning, which names every key it moved."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg = config.load_toml(ExperimentCfg, V0_FILE)
    assert cfg == ExperimentCfg()
    migrated = [w for w in caught if issubclass(w.category, config_migration.ConfigMigrationWarning)]
    moved = sum(len(t) for v, t in config_migration.RENAMED_KEYS.items() if v >= 0)
    assert len(migrated) == (1 if moved else 0)


def test_a_written_config_carries_the_schema_version_and_reads_back_equal():
    """Write a config file: its first line is ``schema_version = <this version>``, and it reads back equal."""
    cfg = config.apply_overrides(ExperimentCfg(), ["scene.object_mass=0.45", "sim.seed=4"])
    text = config.dumps_config_file(cfg)
    assert text.splitlines()[0] == f"schema_version = {config_migration.SCHEMA_VERSION}"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the current version migrates nothing
        assert config.loads_toml(ExperimentCfg, text) == cfg


def test_eight_renamed_keys_migrate_with_one_warning_listing_all(monkeypatch, tmp_path):
    """A version-0 file with 8 keys under their old names loads in one try: each value lands at its new
    key, and one warning lists all 8 (``old -> new``)."""
    _bump(monkeypatch, {0: {_old(k): k for k in EIGHT}})
    lines = [f"{_old(k).rpartition('.')[2]} = {v!r}" for k, v in EIGHT.items() if "." not in k]
    tables: dict[str, list[str]] = {}
    for k, v in EIGHT.items():
        if "." in k:
            t, _, leaf = _old(k).rpartition(".")
            tables.setdefault(t, []).append(f"{leaf} = {v!r}")
    text = "\n".join(lines) + "\n" + "".join(f"[{t}]\n" + "\n".join(b) + "\n" for t, b in tables.items())
    path = tmp_path / "old.toml"
    path.write_text(text)
    said: list[str] = []
    cfg = config.load_toml(ExperimentCfg, path, warn=said.append)
    assert len(said) == 1, said
    for k, v in EIGHT.items():
        assert config.get_path(cfg, k) == v, k
        assert f"{_old(k)} -> {k}" in said[0]
    assert "8 key(s)" in said[0] and str(path) in said[0]


def test_renames_of_every_version_step_chain_into_one_warning(monkeypatch):
    """Versions 0 -> 1 -> 2: a key renamed in both steps ends at its last name, and the one warning says
    ``first -> last``."""
    _bump(monkeypatch, {0: {"scene.mass_a": "scene.mass_b", "seed_a": "sim.seed"},
                        1: {"scene.mass_b": "scene.object_mass"}}, version=2)  # fmt: skip
    said: list[str] = []
    cfg = config.loads_toml(ExperimentCfg, "seed_a = 3\n[scene]\nmass_a = 0.7\n", warn=said.append)
    assert (cfg.scene.object_mass, cfg.sim.seed) == (0.7, 3)
    assert len(said) == 1 and "scene.mass_a -> scene.object_mass" in said[0] and "seed_a -> sim.seed" in said[0]
    assert "mass_b" not in said[0]


def test_a_whole_renamed_table_moves(monkeypatch):
    """A table renamed in a step moves with every key in it."""
    _bump(monkeypatch, {0: {"physics": "sim"}})
    said: list[str] = []
    cfg = config.loads_toml(ExperimentCfg, "[physics]\nseed = 5\niterations = 11\n", warn=said.append)
    assert (cfg.sim.seed, cfg.sim.iterations) == (5, 11)
    assert "physics -> sim" in said[0]


def test_removed_keys_are_refused_all_named_at_once(monkeypatch):
    """Two keys removed in a step: one error naming both, with the reason of each."""
    _bump(monkeypatch, removed={0: {"scene.wobble": "the wobble model was dropped", "sim.legacy": "no longer used"}})
    with pytest.raises(ValueError) as err:
        config.loads_toml(ExperimentCfg, "[scene]\nwobble = 1.0\n[sim]\nlegacy = true\n")
    msg = str(err.value)
    assert "'scene.wobble' (the wobble model was dropped)" in msg and "'sim.legacy' (no longer used)" in msg


def test_an_old_and_a_new_name_given_together_are_refused(monkeypatch):
    """A file giving a key under its old name and its new one is refused naming both."""
    _bump(monkeypatch, {0: {"scene.mass_a": "scene.object_mass"}})
    with pytest.raises(ValueError, match="'scene.mass_a' and 'scene.object_mass' both given"):
        config.loads_toml(ExperimentCfg, "[scene]\nmass_a = 0.7\nobject_mass = 0.4\n")


def test_several_unknown_keys_are_named_at_once():
    """Three misspelled keys: one error names all three (not one per try)."""
    with pytest.raises(ValueError) as err:
        config.loads_toml(ExperimentCfg, "durration = 1.0\n[scene]\nobject_mas = 0.4\n[sim]\nsed = 2\n")
    msg = str(err.value)
    assert "3 unknown config keys" in msg
    for key in ("durration", "scene.object_mas", "sim.sed"):
        assert key in msg


@pytest.mark.parametrize("version", [99, -1, "1", 1.0, True])
def test_a_version_this_package_cannot_read_is_refused(version):
    """schema_version newer than this package's (or not a non-negative integer) is refused naming it."""
    text = f"schema_version = {config.dumps_dict({'v': version}).split(' = ', 1)[1].strip()}\n"
    with pytest.raises(ValueError, match="schema_version = .*reads versions 0 to"):
        config.loads_toml(ExperimentCfg, text)


def test_the_cli_config_builder_warns_once_for_an_old_file(monkeypatch, tmp_path, capsys):
    """`wamhand run --config old.toml` builds its config with the migrated keys and says so in one
    ``warning:`` line on stderr."""
    from wamhand_warp.cli.app import _build_cfg

    _bump(monkeypatch, {0: {"scene.mass_a": "scene.object_mass", "seed_a": "sim.seed"}})
    path = tmp_path / "old.toml"
    path.write_text("seed_a = 9\n[scene]\nmass_a = 0.55\n")
    cfg = _build_cfg(path, [])
    assert (cfg.scene.object_mass, cfg.sim.seed) == (0.55, 9)
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(err) == 1 and "migrated 2 key(s)" in err[0]


@pytest.mark.slow
def test_the_config_of_main_0897350_gives_the_same_run(tmp_path):
    """`wamhand run --config <main 0897350's config.toml>` and a default run give the same time series,
    bit for bit (0.05 s, one world; two builds, ~1 min of CPU)."""
    import os
    import subprocess
    import sys

    import numpy as np

    from wamhand_warp import open_run

    outs = []
    for name, extra in (("old", ["--config", str(V0_FILE)]), ("new", [])):
        out = tmp_path / name
        res = subprocess.run([sys.executable, "-m", "wamhand_warp", "run", *extra, "--duration", "0.05", "--no-rerun",
                              "--out", str(out)], env=dict(os.environ), text=True, capture_output=True, timeout=900)
        assert res.returncode == 0, res.stderr
        outs.append(open_run(out).arrays())
    a, b = outs
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
