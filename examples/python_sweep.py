"""A sweep from Python: pad friction x 2 values, 2 person seeds each (replicates varying the person
only), batched worlds, results as a table.

    python examples/python_sweep.py [--duration 40] [--out DIR]

The same from the shell: ``wamhand sweep --param 'friction=[0.5,0.8]' --replicates 2 --vary person``.
"""

import argparse
import tempfile


def main(duration: float = 40.0, out: str | None = None):
    from wamhand_warp import sweep as sw
    from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks, base_config

    spec = sw.SweepSpec(params=(sw.parse_values("friction", [0.5, 0.8]),), replicates=2, vary=("person",),
                        overrides=(f"duration={duration}",))  # fmt: skip
    out = out or tempfile.mkdtemp(prefix="python_sweep-")
    base = base_config(spec)
    sw.run_sweep(spec, out, CaseStudyChunks(base, 4, spec.names), chunk_size=4)
    table = sw.load_sweep(out, as_pandas=False)
    cols = ["id", "param.friction", "replicate", "seed.person", "success", "object_twist_deg_max"]
    rows = table.select([c for c in cols if c in table.column_names]).to_pylist()
    for row in rows:
        print(row)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    main(a.duration, a.out)
