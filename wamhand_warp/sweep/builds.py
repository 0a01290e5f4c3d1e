"""How many builds a sweep makes (one per distinct build key per chunk), counted before it runs.

A variant's build key (the task's: the config paths that cannot vary per world, with their values)
depends only on its values of the per-build parameters (those a batch cannot vary per world: seeds
and per-world parameters never reach a build key). So the count needs one key per distinct
combination of per-build values, not one per variant: :func:`count_per_chunk` codes each point by
that combination (grid: its indices on the per-build axes; drawn points: the distinct values of each
per-build column), computes the task's key once per code, and counts the distinct (chunk, key) pairs
with NumPy, in blocks of whole chunks (memory bounded; no variant dict made beyond one per code).

Where the codes exceed :data:`EXACT_CODES` (e.g. 10^5 drawn values of a continuous per-build
parameter), a code is taken as its own key without computing it: an upper bound, equal to the count
unless two combinations share a key (a key the build ignores).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

#: The most distinct per-build combinations whose keys are computed (each costs one config build).
EXACT_CODES = 2048
#: Variants coded at once (rounded to whole chunks): bounds the counter's memory to a few 10 MB.
BLOCK = 1 << 20


def per_build_names(spec) -> list[str]:
    """The spec's parameters a batch cannot vary per world (the active task's catalogue decides)."""
    from wamhand_warp.sweep import keys
    from wamhand_warp.sweep.spec import registry_param

    return [n for n in spec.names if not keys.active().per_world(registry_param(n))]


def _codes(variants, cols: list[int]) -> tuple[np.ndarray | None, int, Callable[[int], int]]:
    """``(code of each point or None, code count, a point of a code)``; grid codes are computed per block."""
    if variants.axes is not None:
        shape = tuple(variants.shape[j] for j in cols)

        def point_of(code: int) -> int:
            idx = [0] * len(variants.shape)
            for j, i in zip(cols, np.unravel_index(code, shape)):
                idx[j] = int(i)
            return int(np.ravel_multi_index(idx, variants.shape))

        return None, int(np.prod(shape, dtype=np.int64)), point_of
    code = np.zeros(variants.point_count, dtype=np.int64)
    for j in cols:
        uniq, inv = np.unique(variants.table[:, j], return_inverse=True)
        code = code * len(uniq) + inv.reshape(-1)
    uniq, code = np.unique(code, return_inverse=True)
    code = code.reshape(-1)
    first = np.full(len(uniq), variants.point_count, dtype=np.int64)
    np.minimum.at(first, code, np.arange(variants.point_count, dtype=np.int64))
    return code, len(uniq), lambda c: int(first[c])


def count_per_chunk(chunks: Iterable[Sequence[dict[str, Any]]], key_of: Callable[[dict[str, Any]], Any]) -> int:
    """Sum over ``chunks`` of the distinct ``key_of(variant)`` in each. A
    :class:`~wamhand_warp.sweep.runner.Chunks` of a spec's :class:`~wamhand_warp.sweep.spec.Variants`
    is counted by code (module docstring); any other sequence of chunks variant by variant."""
    from wamhand_warp.sweep.runner import Chunks
    from wamhand_warp.sweep.spec import Variants

    if not (isinstance(chunks, Chunks) and isinstance(chunks.all, Variants)):
        return sum(len({key_of(v) for v in chunk}) for chunk in chunks)
    variants, size = chunks.all, chunks.size
    names = per_build_names(variants.spec)
    if not names:
        return len(chunks)
    cols = [variants.spec.names.index(n) for n in names]
    point_code, n_codes, point_of = _codes(variants, cols)
    if n_codes <= EXACT_CODES:
        ids: dict[Any, int] = {}
        key_id = np.array([ids.setdefault(key_of(variants[point_of(c) * variants.k]), len(ids)) for c in range(n_codes)],
                          dtype=np.int64)  # fmt: skip
    else:
        key_id = None
    n, total = len(variants), 0
    step = size * max(1, BLOCK // size)
    for a in range(0, n, step):
        i = np.arange(a, min(n, a + step), dtype=np.int64)
        point = i // variants.k
        if point_code is None:
            sub = np.unravel_index(point, variants.shape)
            code = np.ravel_multi_index([sub[j] for j in cols], [variants.shape[j] for j in cols])
        else:
            code = point_code[point]
        key = code if key_id is None else key_id[code]
        total += int(np.unique((i // size) * n_codes + key).size)
    return total


__all__ = ["EXACT_CODES", "count_per_chunk", "per_build_names"]
