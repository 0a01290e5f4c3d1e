"""`wamhand run` with a bad mesh object: exit 2, one line naming the file and the reason, no folder."""

import pytest


@pytest.mark.parametrize("kind, reason", [("missing", "no such file"), ("open", "not watertight")])
def test_bad_mesh_exits_2_in_one_line_before_any_build(cli, tmp_path, kind, reason):
    """Run with a missing and with an open mesh: exit 2, one stderr line with the key, the file and
    the reason, and no output folder."""
    import trimesh

    path = tmp_path / f"{kind}.stl"
    if kind == "open":
        box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
        trimesh.Trimesh(box.vertices, box.faces[:-2]).export(path)
    out = tmp_path / "run"
    r = cli.run(["run", "--out", str(out), "--set", "scene.object_shape=mesh", "--set", f"scene.object_mesh={path}",
                 "--duration", "1"])  # fmt: skip
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("Warp CUDA")]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith(f"error: scene.object_mesh: {str(path)!r}: ") and reason in lines[0]
    assert not out.exists()
