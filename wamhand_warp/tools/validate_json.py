"""The results of ``wamhand validate`` as a JSON file (``wamhand validate --json FILE``).

Owns the file format that ``benchmarks/readme_numbers.py`` turns into the README's validation table
and check count: ``{"quick": bool, "count": int, "passed": int, "checks": [{name, description, error,
tolerance, unit, passed, bound}, ...]}``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path


def results_dict(results, *, quick: bool) -> dict:
    rows = []
    for r in results:
        row = dataclasses.asdict(r)
        for k in ("error", "tolerance"):
            if isinstance(row[k], float) and not math.isfinite(row[k]):
                row[k] = None
        rows.append(row)
    return {"quick": bool(quick), "count": len(rows), "passed": sum(bool(r["passed"]) for r in rows), "checks": rows}


def write_results(results, path: str | os.PathLike, *, quick: bool) -> Path:
    """Write the results atomically (a temp file beside ``path``, removed on any failure, then
    ``os.replace``): a reader sees the old file or the new one, and no ``*.tmp`` is left."""
    from wamhand_warp.config import write_text_atomic

    return write_text_atomic(Path(path), json.dumps(results_dict(results, quick=quick), indent=2) + "\n")


__all__ = ["results_dict", "write_results"]
