"""Matched replicates at the sweep layer: seeds per replicate, the hash, an older folder refused on resume."""

import json
import sys
from pathlib import Path

import pytest

from wamhand_warp import sweep
from wamhand_warp.sweep import SweepSpec

sys.path.insert(0, str(Path(__file__).parent))
import _fake_chunks  # noqa: E402


def test_nuisance_seeds_depend_on_the_replicate_and_sweep_seed_only():
    """Key the nuisance seeds by (sweep seed, replicate, source), never by the point."""
    spec = SweepSpec.from_cli(["friction=grid(0.3,1.0,5)"], replicates=3, seed=4)
    vs = sweep.variants(spec)
    assert [v["nuisance"] for v in vs[:3]] == [v["nuisance"] for v in vs[3:6]] == [v["nuisance"] for v in vs[-3:]]
    assert vs[0]["nuisance"] == {"noise": None, "person": None, "handover": None}
    other = sweep.variants(SweepSpec.from_cli(["friction=grid(0.3,1.0,5)"], replicates=3, seed=5))
    assert other[1]["nuisance"]["person"] != vs[1]["nuisance"]["person"]
    assert vs[1]["nuisance"]["noise"] != vs[1]["nuisance"]["person"]
    assert SweepSpec.loads(spec.dumps_toml()) == spec
    assert SweepSpec.from_cli(["friction=[0.5]"], vary="person").hash() != SweepSpec.from_cli(["friction=[0.5]"]).hash()


def test_resume_refuses_a_folder_made_before_replicates_were_matched(tmp_path):
    """Refuse to resume a sweep.toml without `vary` (its rows were drawn another way), naming why."""
    spec = SweepSpec.from_cli(["object_mass=[0.2,0.3]", "friction=[0.3,0.5]"], replicates=2)
    sweep.run_sweep(spec, tmp_path, _fake_chunks.metrics, chunk_size=2)
    text = (tmp_path / "sweep.toml").read_text()
    old = text.replace('vary = ["noise", "person", "handover"]\n', "")
    (tmp_path / "sweep.toml").write_text(old)
    meta = json.loads((tmp_path / "sweep.json").read_text())
    meta["spec_hash"] = "0" * 64
    (tmp_path / "sweep.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="older wamhand whose replicates varied the sensor noise per row"):
        sweep.run_sweep(SweepSpec.loads(old), tmp_path, _fake_chunks.metrics, chunk_size=2, resume=True)
