"""Parameter sweeps: spec, variants, storage, the resumable runner and where its chunks run.

The public namespace of the layer (``from wamhand_warp import sweep``); the modules own their parts:
:mod:`~wamhand_warp.sweep.spec` (registry, values, variants), :mod:`~wamhand_warp.sweep.storage`
(rows, schema, chunk files, sweep.json), :mod:`~wamhand_warp.sweep.runner` (prepare, run, load),
:mod:`~wamhand_warp.sweep.analysis` (failures, rates, worst cases), :mod:`~wamhand_warp.sweep.executors`.
"""

import sys as _sys
import types as _types

from wamhand_warp.sweep import keys, refine, stats
from wamhand_warp.sweep.analysis import failed_mask, failure_table, judged_mask, rate_table, success_rate_by_param, wilson_interval
from wamhand_warp.sweep.runner import chunk_files_done, load_sweep, prepare_sweep, run_sweep, table_metadata
from wamhand_warp.sweep.spec import (
    KINDS,
    MODES,
    REGISTRY,
    ParamValues,
    SweepParam,
    SweepSpec,
    apply_variant,
    parse_values,
    registry_param,
    variant_seed,
    variants,
)
from wamhand_warp.sweep.storage import (
    ID_COLUMNS,
    SWEEP_META,
    chunk_name,
    column_unit,
    flatten_metrics,
    load_results,
    read_meta,
    read_rows,
    result_row,
    results_path,
    table_schema,
    remove_partial_writes,
    write_rows,
)

__all__ = [
    "keys", "refine", "stats", "ID_COLUMNS", "KINDS", "MODES", "REGISTRY", "SWEEP_META", "ParamValues", "SweepParam", "SweepSpec",
    "apply_variant", "rate_table", "wilson_interval", "chunk_files_done", "chunk_name", "column_unit", "failed_mask", "failure_table", "judged_mask",
    "flatten_metrics", "load_results", "load_sweep", "parse_values", "prepare_sweep", "read_meta", "read_rows",
    "registry_param", "result_row", "results_path", "run_sweep", "success_rate_by_param", "table_metadata",
    "table_schema", "variant_seed", "variants", "write_rows", "remove_partial_writes",
]


class _CallableSweep(_types.ModuleType):
    """``wamhand_warp.sweep(spec, out, ...)`` runs a sweep (:func:`wamhand_warp.api.sweep`, the public
    API's function): the package is callable, and stays the namespace of the layer. The function is the
    one the top-level package exposes (``wamhand_warp._sweep_api``), looked up on call: this layer
    imports nothing above it."""

    def __call__(self, spec, out, **kwargs):
        return _sys.modules["wamhand_warp"]._sweep_api(spec, out, **kwargs)


_sys.modules[__name__].__class__ = _CallableSweep
