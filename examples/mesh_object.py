"""Your own object: a trimesh cylinder (radius 4 cm, height 10 cm) as an STL, grasped and carried.

    python examples/mesh_object.py [--duration 40] [--out DIR]

The same from the shell: ``wamhand run --set scene.object_shape=mesh --set scene.object_mesh=cyl.stl``.
Mass properties come from the mesh (trimesh); summary.json records them under "object".
"""

import argparse
import tempfile
from pathlib import Path


def main(duration: float = 40.0, out: str | None = None) -> dict:
    import trimesh

    import wamhand_warp as wh

    folder = Path(out or tempfile.mkdtemp(prefix="mesh_object-"))
    folder.mkdir(parents=True, exist_ok=True)
    stl = folder / "cyl.stl"
    trimesh.creation.cylinder(radius=0.04, height=0.1).export(stl)
    cfg = wh.make_config("case_study", {"scene.object_shape": "mesh", "scene.object_mesh": str(stl), "duration": duration})
    summary = wh.simulate(cfg).summary  # a bad mesh: one ValueError line naming the file and the reason
    obj = summary["object"]
    print(f"object: {obj['shape']} {stl.name}, {obj['mass_kg']:.3f} kg, inertia diag "
          f"{[round(obj['inertia_kg_m2'][i][i], 8) for i in range(3)]} kg m^2")
    print(f"verdict: {summary['verdict']}, twist {summary.get('object_twist_deg_max')} deg")
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    main(a.duration, a.out)
