"""The examples in examples/ run (short durations) and say what they claim."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_mesh_object_example(tmp_path):
    """Run the mesh example for 3 s: the summary's object is the STL's, with trimesh's mass properties."""
    import trimesh

    s = _load("mesh_object").main(3.0, str(tmp_path))
    ref = trimesh.load(tmp_path / "cyl.stl", force="mesh")
    ref.density = 0.3 / ref.volume
    assert s["object"]["shape"] == "mesh" and s["object"]["mass_kg"] == pytest.approx(0.3)
    np.testing.assert_allclose(s["object"]["inertia_kg_m2"], ref.moment_inertia, rtol=1e-9, atol=1e-15)


@pytest.mark.slow
def test_ablation_example():
    """Run the ablation example for 3 s: three runs, one per switch, each with a summary."""
    out = _load("ablation").main(3.0)
    assert list(out) == ["default", "h_comp off", "force regulation off"]
    assert all("verdict" in s for s in out.values())


@pytest.mark.slow
def test_custom_motion_toml_runs(tmp_path):
    """Run ``wamhand run --config examples/custom_motion.toml`` for 2 s: it loads (three-segment plan,
    table off) and the run's config.toml keeps the segments."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "wamhand_warp", "run", "--config", str(EXAMPLES / "custom_motion.toml"),
                        "--duration", "2", "--out", str(out), "--no-rerun"], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    text = (out / "config.toml").read_text()
    assert text.count("[[scenario.motion.segments]]") == 2 and "enabled = false" in text
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(2.0)


@pytest.mark.slow
def test_python_sweep_example(tmp_path):
    """Run the Python sweep for 2 s: 2 friction values x 2 person seeds = 4 rows, replicate 1's person
    seed the same at both points."""
    rows = _load("python_sweep").main(2.0, str(tmp_path / "sweep"))
    assert len(rows) == 4
    by = {(r["param.friction"], r["replicate"]): r["seed.person"] for r in rows}
    assert by[(0.5, 1)] == by[(0.8, 1)] != by[(0.5, 0)] == by[(0.8, 0)] == 0
