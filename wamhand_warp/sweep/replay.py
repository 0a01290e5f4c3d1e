"""What any task's ``replay`` shares: find a row's chunk and variants, and compare a rerun to the row.

A task's sweep module reruns the batch (it knows the physics); this module knows only the folder:
``sweep.toml``, ``sweep.json``, ``chunks/`` and the rounds ``wamhand sweep refine`` added.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wamhand_warp.sweep import refine
from wamhand_warp.sweep.spec import SweepSpec, variants
from wamhand_warp.sweep.storage import ID_COLUMNS, chunk_name, read_meta, read_rows, result_row


@dataclass(frozen=True)
class RowToReplay:
    """Row ``variant_id`` of a sweep: its stored row, the variants to rerun (its whole chunk, or it
    alone) and its place among them."""

    meta: dict
    spec: SweepSpec
    row: dict
    chunk: list
    place: int


def locate(out_dir: str | Path, variant_id: int, *, alone: bool = False) -> RowToReplay:
    """The row and chunk of ``variant_id`` in the sweep folder ``out_dir``; ``ValueError`` (one line)
    for an id outside the sweep or a chunk not on disk yet."""
    out_dir = Path(out_dir)
    meta = read_meta(out_dir)
    spec = SweepSpec.from_toml(out_dir / "sweep.toml")
    chunk_size = int(meta["chunk_size"])
    n = spec.variant_count
    added = refine.locate(spec, out_dir, chunk_size, variant_id) if variant_id >= n else None
    if not (0 <= variant_id < n) and added is None:
        raise ValueError(f"variant: expected an id in [0, {n - 1}] or one `wamhand sweep refine` added, got {variant_id}")
    if added is not None:  # a variant refine added: its round's chunk
        full, chunk_path = added
        if not chunk_path.is_file():
            raise ValueError(f"variant: {variant_id} is in {chunk_path}, which is not on disk yet; finish the "
                             f"refinement first (run the same wamhand sweep refine again)")  # fmt: skip
        first = int(full[0]["id"])
    else:
        k = variant_id // chunk_size
        chunk_path = out_dir / "chunks" / chunk_name(k)
        if not chunk_path.is_file():
            raise ValueError(f"variant: {variant_id} is in chunk {k}, which is not on disk yet; "
                             f"finish the sweep first: wamhand sweep --resume {out_dir}")  # fmt: skip
        full = variants(spec)[k * chunk_size : (k + 1) * chunk_size]
        first = k * chunk_size
    row = next(r for r in read_rows(chunk_path) if int(r["id"]) == variant_id)
    place = variant_id - first if not alone else 0
    chunk = full if not alone else [full[variant_id - first]]
    return RowToReplay(meta=meta, spec=spec, row=row, chunk=chunk, place=place)


def same(a, b) -> bool:
    """Bit for bit: equal floats by their hex (so 0.1 != 0.1 + 1 ulp), None == None only."""
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is None and b is None
        return float(a).hex() == float(b).hex()
    return a == b


def compare_row(row: dict[str, Any], metrics: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """Metric columns of ``row`` that differ from ``metrics`` (flattened like a row): (name, row, now)."""
    flat = result_row({"id": row["id"], "point": row.get("point", row["id"]), "replicate": row.get("replicate", 0),
                       "seed": row["seed"], "params": {}}, metrics)  # fmt: skip
    diff = []
    for key, value in row.items():
        if key in ID_COLUMNS or key.startswith("param."):
            continue
        if not same(value, flat.get(key)):
            diff.append((key, value, flat.get(key)))
    return diff


__all__ = ["RowToReplay", "compare_row", "locate", "same"]
