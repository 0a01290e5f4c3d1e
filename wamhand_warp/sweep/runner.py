"""Parameter sweeps: the spec, the variants, and a resumable chunked runner.

A sweep is a set of registered parameters (:data:`REGISTRY`), each with values given as a list
(``object_mass=[0.2,0.3,0.5]``), a grid (``friction=grid(0.3,1.0,8)``) or a distribution
(``push_amplitude=uniform(0.5,2)``, ``loguniform(a,b)``), combined as a cartesian product
(``mode = "grid"``) or as ``samples`` random draws (``mode = "random"``, seeded).

:func:`run_sweep` runs the variants in chunks (one chunk = one batched run of N worlds, done by the
``run_chunk`` callable it is given), writes every finished chunk atomically to
``out_dir/chunks/chunk_00003.parquet``, can resume a sweep that stopped, and joins the chunks into
``out_dir/results.parquet`` (one row per variant). Without pyarrow the files are CSV.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from wamhand_warp import config
from wamhand_warp.sweep import storage
from wamhand_warp.sweep.spec import SweepSpec, variants
from wamhand_warp.sweep.storage import (
    SWEEP_META,
    RunChunk,
    chunk_name,
    normalize_columns,
    read_meta,
    read_rows,
    result_row,
    results_path,
    remove_partial_writes,
    write_rows,
)

MODES = ("grid", "random")
KINDS = ("list", "grid", "uniform", "loguniform")



def prepare_sweep(spec: SweepSpec, out_dir: str | os.PathLike, chunk_size: int, *, resume: bool = False,
                  extra_meta: Mapping[str, Any] | None = None):  # fmt: skip
    """Check ``out_dir`` against ``spec`` and write ``sweep.toml`` / ``sweep.json``; nothing is run.

    Returns ``(out, chunk_dir, chunks, variants)``. Raises ``ValueError`` (nothing written) when the
    folder holds another sweep, the same sweep with another chunk size, or this sweep without ``resume``.
    ``extra_meta`` (e.g. the solver and base config hash) is stored in ``sweep.json`` too.
    """
    out = Path(out_dir)
    all_variants = variants(spec)
    chunks = Chunks(all_variants, chunk_size)
    meta = {
        "spec_hash": spec.hash(),
        "chunk_size": chunk_size,
        "variant_count": len(all_variants),
        "chunk_count": len(chunks),
        "replicates": spec.replicates,
        "format": "parquet" if storage.HAVE_ARROW else "csv",
    }
    meta.update(extra_meta or {})
    meta_path = out / SWEEP_META
    if resume and meta_path.exists():
        # resuming: every check first (sweep.json fields, an edited sweep.toml, every chunk on disk),
        # and sweep.json / sweep.toml are never rewritten
        old = read_meta(out)
        check_resumable(out, old, spec)
        for key in extra_meta or {}:
            if key in old and old[key] != meta[key]:
                raise ValueError(f"resume: {meta_path} says {key}={old[key]!r}, this run would use {meta[key]!r}; "
                                 f"resume it where it was made, or start a new sweep: wamhand sweep {out / 'sweep.toml'} "
                                 f"--out NEW_FOLDER")  # fmt: skip
        if int(old["chunk_size"]) != chunk_size or old.get("format") != meta["format"]:
            raise ValueError(f"resume: {meta_path} says chunk_size={old['chunk_size']} format={old.get('format')}; "
                             f"got chunk_size={chunk_size} format={meta['format']}: resume with the same chunk size")  # fmt: skip
        chunk_dir = out / "chunks"
        chunk_dir.mkdir(parents=True, exist_ok=True)
        return out, chunk_dir, chunks, all_variants
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"output folder {out} has an unreadable sweep.json: {exc}") from exc
        if old.get("spec_hash") != meta["spec_hash"]:
            raise ValueError(
                f"output folder holds a different sweep (hash {str(old.get('spec_hash'))[:12]} != "
                f"{meta['spec_hash'][:12]}): {out}; choose another folder"
            )
        if old.get("chunk_size") != chunk_size or old.get("format") != meta["format"]:
            raise ValueError(
                f"output folder holds this sweep with chunk_size={old.get('chunk_size')} "
                f"format={old.get('format')}; "
                f"resume with the same chunk size (got {chunk_size}, {meta['format']})"
            )
        for key in extra_meta or {}:
            if key in old and old[key] != meta[key]:
                raise ValueError(f"output folder holds this sweep with {key}={old[key]!r}; got {meta[key]!r}")
        if not resume:
            raise ValueError(
                f"output folder already holds this sweep: {out}; pass resume=True to continue it"
            )
    chunk_dir = out / "chunks"
    chunk_dir.mkdir(parents=True, exist_ok=True)
    config.write_text_atomic(out / "sweep.toml", spec.dumps_toml())
    config.write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")

    return out, chunk_dir, chunks, all_variants


class Chunks:
    """The chunks of a variant sequence, each made (a list of dicts) when indexed."""

    def __init__(self, all_variants, chunk_size: int):
        self.all, self.size = all_variants, chunk_size

    def __len__(self) -> int:
        return -(-len(self.all) // self.size)

    def __getitem__(self, k: int) -> list[dict[str, Any]]:
        if not 0 <= k < len(self):
            raise IndexError(f"chunk {k} of {len(self)}")
        return self.all[k * self.size : (k + 1) * self.size]

    def __iter__(self):
        return (self[k] for k in range(len(self)))


def check_meta(out_dir: str | os.PathLike, meta: Mapping[str, Any]) -> None:
    """Refuse a ``sweep.json`` whose fields are missing or wrong, naming the field (not a later symptom)."""
    path = Path(out_dir) / SWEEP_META
    for key in ("chunk_size", "variant_count", "chunk_count"):
        v = meta.get(key)
        low = 0 if key != "chunk_size" else 1
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"resume: {path}: {key}: expected an integer >= {low}, got {v!r} "
                             f"(sweep.json was edited or damaged; restore it, or start the sweep again in a new folder)")  # fmt: skip
    if meta["chunk_count"] != -(-meta["variant_count"] // meta["chunk_size"]):
        raise ValueError(f"resume: {path}: chunk_count: {meta['chunk_count']} does not match variant_count "
                         f"{meta['variant_count']} / chunk_size {meta['chunk_size']} (sweep.json was edited or damaged)")  # fmt: skip
    if not isinstance(meta.get("spec_hash"), str):
        raise ValueError(f"resume: {path}: spec_hash: expected a string, got {meta.get('spec_hash')!r}")


def check_resumable(out_dir: str | os.PathLike, meta: Mapping[str, Any], spec: SweepSpec) -> None:
    """Everything a resume needs, checked before anything is run or written: ``sweep.json``'s fields,
    ``sweep.toml`` unedited (its hash is ``sweep.json``'s), and every chunk file on disk readable and
    holding exactly its variants of this sweep. Raises ``ValueError`` naming the file and the command
    that fixes it."""
    out = Path(out_dir)
    check_meta(out, meta)
    if spec.hash() != meta["spec_hash"]:
        on_disk = None
        try:
            on_disk = SweepSpec.from_toml(out / "sweep.toml").hash()
        except (OSError, ValueError):
            pass
        try:
            older = "vary" not in tomllib.loads((out / "sweep.toml").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            older = False
        if older:  # made before replicates were matched: its rows were drawn another way
            raise ValueError(f"resume: {out} was made by an older wamhand whose replicates varied the sensor noise "
                             f"per row and never the person; its results stay readable, but new chunks would not "
                             f"match them: run it again in a new folder: wamhand sweep {out / 'sweep.toml'} --out NEW_FOLDER")  # fmt: skip
        if on_disk == meta["spec_hash"]:  # the folder is intact: the caller gave another sweep
            raise ValueError(f"output folder holds a different sweep (hash {str(meta['spec_hash'])[:12]} != "
                             f"{spec.hash()[:12]}): {out}; choose another folder")  # fmt: skip
        raise ValueError(f"resume: {out / 'sweep.toml'} was edited after the sweep started (its hash "
                         f"{spec.hash()[:12]} != {str(meta['spec_hash'])[:12]} in sweep.json): put it back to resume, "
                         f"or run the edited spec as a new sweep: wamhand sweep {out / 'sweep.toml'} --out NEW_FOLDER")  # fmt: skip
    if spec.variant_count != meta["variant_count"]:
        raise ValueError(f"resume: {out / SWEEP_META}: variant_count: {meta['variant_count']} != the spec's "
                         f"{spec.variant_count} (sweep.json was edited or damaged)")  # fmt: skip
    chunk_size = int(meta["chunk_size"])
    all_variants = variants(spec)
    expected_hash = spec.hash()
    for k in range(int(meta["chunk_count"])):
        path = out / "chunks" / chunk_name(k)
        if not path.exists():
            continue
        fix = f"delete it and resume: rm {path} && wamhand sweep --resume {out}"
        try:
            rows = read_rows(path)
            file_hash = storage.file_spec_hash(path)
        except Exception as exc:  # noqa: BLE001 - any reader error: the file is damaged
            raise ValueError(f"resume: chunk file {path} is unreadable ({type(exc).__name__}: "
                             f"{' '.join(str(exc).split())[:120]}); {fix}") from None  # fmt: skip
        want = [int(v["id"]) for v in all_variants[k * chunk_size : (k + 1) * chunk_size]]
        try:
            got = sorted(int(r["id"]) for r in rows)
        except (KeyError, TypeError, ValueError):
            got = None
        if file_hash not in (None, expected_hash) or got != want:
            what = (f"belongs to another sweep (spec hash {str(file_hash)[:12]})" if file_hash not in (None, expected_hash)
                    else f"holds variants {got[:3] if got else got}... instead of {want[0]}-{want[-1]}")  # fmt: skip
            raise ValueError(f"resume: chunk file {path} {what}; {fix}")


def table_metadata(spec: SweepSpec) -> dict[str, str]:
    """Key-value metadata of every sweep Parquet file: the spec and its hash, units per column."""
    from wamhand_warp.version import __version__

    return {"wamhand.spec_hash": spec.hash(), "wamhand.spec": json.dumps(spec.to_dict()),
            "wamhand.version": __version__}  # fmt: skip


def chunk_files_done(out_dir: str | os.PathLike, chunk_count: int) -> list[int]:
    """Indices of the chunks already on disk."""
    chunk_dir = Path(out_dir) / "chunks"
    return [k for k in range(chunk_count) if (chunk_dir / chunk_name(k)).exists()]


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike,
    run_chunk: RunChunk,
    chunk_size: int,
    resume: bool = False,
    progress: Callable[[int, int, bool], None] | None = None,
    executor=None,
    extra_meta: Mapping[str, Any] | None = None,
    started: Callable[[], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every variant of ``spec``, ``chunk_size`` per call of ``run_chunk``; returns the result rows.

    ``run_chunk(variants) -> [metrics dict per variant]`` (nested dicts are flattened to
    ``name.key`` columns; ``diverged: True`` keeps the row, flagged; ``None`` = no metrics, diverged).
    Writes ``out_dir/sweep.toml`` and ``sweep.json`` (hash, chunk size, counts) first, then each
    chunk atomically as it finishes; ``resume=True`` requires the folder's sweep to be this one (else
    ``ValueError``, nothing written) and runs only the missing chunks. ``progress(chunk_index,
    chunk_count, ran)`` is called after each chunk (first for those already on disk).

    ``executor`` (:mod:`wamhand_warp.sweep.executors`; default: this process, in order) decides where the
    chunks run; ``run_chunk`` must then be picklable. A chunk that raises stops the sweep with
    :class:`~wamhand_warp.sweep.executors.ChunkFailed` (naming its variants); finished chunks stay on disk.
    An interrupt (``KeyboardInterrupt``) propagates: the chunk it cut is not written, the others are on
    disk, and a resume runs it again. ``started()`` is called once the folder is prepared (the CLI
    writes its manifest saying "running" then). The folder's lock (:mod:`wamhand_warp.io.folder_lock`)
    is held throughout: a second writer is refused naming this process.
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size: expected an integer >= 1, got {chunk_size!r}")
    from wamhand_warp.io import folder_lock

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    own = not folder_lock.holds(out_dir)
    folder_lock.lock_folder(out_dir, "sweep")  # one writer per folder (the CLI took it already: a no-op)
    try:
        return _run_sweep(spec, out_dir, run_chunk, chunk_size, resume, progress, executor, extra_meta, started)
    finally:
        if own:
            folder_lock.release_folder(out_dir)


def _run_sweep(spec, out_dir, run_chunk, chunk_size, resume, progress, executor, extra_meta, started):
    from wamhand_warp import phases
    from wamhand_warp.sweep.executors import SerialExecutor

    phases.enter("folder")  # sweep.toml, sweep.json and the manifest: the folder's own files
    out, chunk_dir, chunks, all_variants = prepare_sweep(spec, out_dir, chunk_size, resume=resume,
                                                         extra_meta=extra_meta)  # fmt: skip
    meta = table_metadata(spec)
    remove_partial_writes(chunk_dir)  # a cut write of an earlier, interrupted run of this sweep
    if started is not None:
        started()
    missing = []
    for k in range(len(chunks)):
        if resume and (chunk_dir / chunk_name(k)).exists():
            if progress is not None:
                progress(k, len(chunks), False)
        else:
            missing.append(k)
    # each chunk's variants made as it is handed out (a serial sweep holds one chunk's dicts at a time)
    todo = ((k, [dict(v, params=dict(v["params"])) for v in chunks[k]]) for k in missing)
    phases.enter("chunks")
    for k, metrics in (executor or SerialExecutor()).map(run_chunk, todo):
        metrics = list(metrics)
        chunk = chunks[k]
        if len(metrics) != len(chunk):
            raise ValueError(f"run_chunk returned {len(metrics)} metric dicts for a chunk of {len(chunk)} variants")
        phases.enter("chunk write")
        write_rows([result_row(v, m) for v, m in zip(chunk, metrics)], chunk_dir / chunk_name(k), meta)
        phases.enter("chunks")
        if progress is not None:
            progress(k, len(chunks), True)
    phases.enter("results")

    rows: list[dict[str, Any]] = []
    for k in range(len(chunks)):
        rows.extend(read_rows(chunk_dir / chunk_name(k)))
    ids = sorted(int(r["id"]) for r in rows)
    if ids != list(range(len(all_variants))):
        raise ValueError(f"chunks in {chunk_dir} do not hold every variant exactly once")
    rows.sort(key=lambda r: int(r["id"]))
    from wamhand_warp.sweep.refine import refined_rows

    rows.extend(refined_rows(out))  # the points `wamhand sweep refine` added stay in the table
    _, rows = normalize_columns(rows)
    write_rows(rows, results_path(out), meta)
    return rows


def load_sweep(out_dir: str | os.PathLike, *, as_pandas: bool | None = None):
    """The results of a sweep folder as a table: pandas ``DataFrame`` if pandas is installed (or
    ``as_pandas=True``), else a ``pyarrow.Table``; one row per variant. The Parquet schema is explicit:
    each field's unit is ``table.schema.field(name).metadata[b"unit"]``, the spec and its hash are in
    ``table.schema.metadata`` (``wamhand.spec_hash``, ``wamhand.spec``).

    Raises:
        ValueError: the folder holds no finished sweep.
    """
    out = Path(out_dir)
    path = results_path(out)
    if not path.is_file():
        meta = read_meta(out) if (out / SWEEP_META).is_file() else None
        if meta is None:
            raise ValueError(f"load_sweep: {str(out)!r} holds no sweep results ({path.name} missing)")
        done = len(chunk_files_done(out, int(meta.get("chunk_count", 0))))
        raise ValueError(f"load_sweep: {str(out)!r} is unfinished ({done}/{meta.get('chunk_count')} chunks); "
                         f"finish it with: wamhand sweep --resume {out}")  # fmt: skip
    if not storage.HAVE_ARROW:
        rows = read_rows(path)
        import pandas as pd  # noqa: PLC0415  (CSV fallback needs pandas)

        return pd.DataFrame(rows)
    from wamhand_warp.io.readers import read_parquet_table

    table = read_parquet_table(path, f"rebuild it from the chunks: rm {path} && wamhand sweep --resume {out}")
    if as_pandas is None:
        try:
            import pandas  # noqa: F401

            as_pandas = True
        except ImportError:
            as_pandas = False
    if as_pandas:
        df = table.to_pandas()
        df.attrs["units"] = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
        df.attrs["spec_hash"] = (table.schema.metadata or {}).get(b"wamhand.spec_hash", b"").decode()
        return df
    return table


def write_sweep_manifest(out_dir: str | os.PathLike, spec: SweepSpec, base, *, wall_time_s: float, executor: str,
                         interrupted: bool = False, status: str | None = None) -> Path:  # fmt: skip
    """``manifest.json`` of a sweep of any task, like a run's: versions, git, device, seed, spec hash, timing, and
    its ``status`` (running / completed / interrupted / failed; default from ``interrupted``)."""
    from wamhand_warp.io.manifest import write_manifest

    meta = read_meta(out_dir)
    status = status or ("interrupted" if interrupted else "completed")
    return write_manifest(out_dir, cfg_hash=config.config_hash(base), seed=spec.seed, device=base.sim.device,
                          wall_time_s=wall_time_s, status=status,
                          extra={"kind": "sweep", "spec_hash": spec.hash(), "variant_count": spec.variant_count,
                                 "chunk_size": meta.get("chunk_size"), "solver": meta.get("solver"),
                                 "executor": executor, "interrupted": interrupted,
                                 "chunks_done": len(chunk_files_done(out_dir, int(meta.get("chunk_count", 0))))})  # fmt: skip


# ------------------------------------------------------------------------------------------ analysis
