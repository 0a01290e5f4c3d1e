"""A sweep from Python: pad friction x 2 values, 2 person seeds each (replicates varying the person
only), batched worlds, results as a table.

    python examples/python_sweep.py [--duration 40] [--out DIR]

The same from the shell: ``wamhand sweep --param 'friction=[0.5,0.8]' --replicates 2 --vary person``.
"""

import argparse
import tempfile


def main(duration: float = 40.0, out: str | None = None):
    import wamhand_warp as wh
    from wamhand_warp import sweep as sw

    spec = sw.SweepSpec(params=(sw.parse_values("friction", [0.5, 0.8]),), replicates=2, vary=("person",),
                        overrides=(f"duration={duration}",))  # fmt: skip
    table = wh.sweep(spec, out or tempfile.mkdtemp(prefix="python_sweep-"), chunk_size=4)
    cols = ["id", "param.friction", "replicate", "seed.person", "success", "object_twist_deg_max"]
    rows = table[cols].to_dict("records") if hasattr(table, "to_dict") else table.select(cols).to_pylist()
    for row in rows:
        print(row)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    main(a.duration, a.out)
