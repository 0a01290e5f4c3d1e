"""``wamhand show DIR``: reprint a run's or a sweep's summary; and the run summary's terminal form.

Owns how a case-study summary looks in a terminal (:func:`print_run_summary`, used by ``wamhand run``
too): a per-world table that fits 80 columns (no value is cut: the columns are sized to their
numbers, headers on two lines) and a verdict line naming the criterion that failed and when
(the summary's ``verdict``; older summaries without it get a verdict from ``held`` and the slip /
rotation metrics).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer
from wamhand_warp.cli.app import _fail, _h, app

#: The criteria of ``held``: the outcome rule's thresholds (tasks/case_study/outcomes.py imports no Warp).
from wamhand_warp.tasks.case_study.outcomes import SLID_OUT_M, TWIST_DEG  # noqa: E402

_HELD_SLIP_MM, _HELD_ROTATION_DEG = 1000.0 * SLID_OUT_M, TWIST_DEG
#: Rows of the per-world table (the rest are counted in the caption).
MAX_ROWS = 20


def _fmt(value, scale: float = 1.0, spec: str = ".2f") -> str:
    return "-" if value is None else format(scale * value, spec)


def _worst(d):  # worst finger; None when the metric's window was not reached
    vals = [v for v in (d or {}).values() if v is not None]
    return max(vals) if vals else None


def _least(d):
    vals = [v for v in (d or {}).values() if v is not None]
    return min(vals) if vals else None


def _world_verdict(w: dict) -> str:
    if w.get("verdict"):
        return str(w["verdict"])
    if w.get("diverged"):
        return "not held: diverged"
    if w.get("held") is None:
        return "undecided: " + str(w.get("held_reason") or "the run ended before the grasp")
    if w.get("held"):
        return "held"
    why = []
    slip = w.get("object_slip_m")
    rot = w.get("object_rotation_deg", w.get("object_twist_deg_max"))
    if slip is None or 1000 * slip >= _HELD_SLIP_MM:
        why.append(f"slip {_fmt(slip, 1000, '.1f')} mm >= {_HELD_SLIP_MM:g} mm")
    if rot is None or rot >= _HELD_ROTATION_DEG:
        why.append(f"rotation {_fmt(rot, 1, '.1f')} deg >= {_HELD_ROTATION_DEG:g} deg")
    return "not held: " + ("; ".join(why) or str(w.get("held_reason") or "see summary.json"))


def verdict_line(s: dict) -> str:
    """One line: the summary's ``verdict`` (top level), else one built from the worlds."""
    if s.get("verdict"):
        return str(s["verdict"])
    worlds = s.get("worlds") or [s]
    if len(worlds) == 1:
        return _world_verdict(worlds[0])
    bad = [(w.get("world", i), _world_verdict(w)) for i, w in enumerate(worlds)]
    bad = [(i, v) for i, v in bad if v != "held"]
    if not bad:
        return f"held in all {len(worlds)} worlds"
    first = f"world {bad[0][0]}: {bad[0][1]}"
    return f"not held in {len(bad)} of {len(worlds)} worlds; first: {first}"


def _held_cell(w: dict) -> str:
    if w.get("diverged"):
        return "DIV"
    held = w.get("held")
    if held is None:
        return "-"
    if held:
        return "yes"
    reason = str(w.get("held_reason") or _world_verdict(w))
    for word, short in (("twist", "twist"), ("rotation", "twist"), ("drop", "drop"), ("slip", "slip")):
        if word in reason:
            return short
    return "no"


#: (header, width of the numbers) of the per-world table; headers break at "\n".
_COLUMNS = (("world", 5), ("held", 5), ("slip\nmm", 5), ("twist\ndeg", 5), ("grasp\nrms N", 5), ("carry\nrms N", 5),
            ("min\nFn N", 5), ("tact.\nrms N", 5), ("y err\nmm", 5), ("table\ns", 5), ("steady\ndeg", 6))  # fmt: skip


def _title(s: dict, name: str) -> str:
    rtf = s.get("real_time_factor")
    return (f"{name}: {s['world_count']} world(s), {s['duration_s']:.1f} s simulated, wall "
            f"{s['wall_time_s']:.1f} s (RTF {_fmt(rtf)}){'  INTERRUPTED' if s.get('interrupted') else ''}")


def metrics_table(s: dict, desc):
    """The per-world rich Table of a task's summary: a column per metric the task gives a ``column``
    header (:class:`~wamhand_warp.tasks.descriptor.Metric`), a world's value or ``-`` (None), and
    DIV for a diverged world; at most :data:`MAX_ROWS` rows."""
    from rich import box
    from rich.table import Table

    cols = [(k, m) for k, m in desc.metrics.items() if m.column]
    table = Table(title=_title(s, desc.name.replace("_", " ")), box=box.SIMPLE_HEAD, padding=(0, 1),
                  collapse_padding=True, show_edge=False, title_justify="left", caption_justify="left")  # fmt: skip
    table.add_column("world", justify="right", no_wrap=True, min_width=5)
    for _, m in cols:
        table.add_column(m.column, justify="right", no_wrap=True, min_width=5)
    for w in s["worlds"][:MAX_ROWS]:
        cells = ["DIV" if w.get("diverged") else _fmt(w.get(k), 1, m.spec) for k, m in cols]
        table.add_row(str(w["world"]), *cells)
    notes = [desc.table_note] if desc.table_note else []
    if len(s["worlds"]) > MAX_ROWS:
        notes.append(f"first {MAX_ROWS} of {len(s['worlds'])} worlds (summary.json has them all)")
    table.caption = "\n".join(notes) or None
    return table


def summary_table(s: dict, desc=None):
    """The per-world rich Table of a run's summary: the task's (:func:`metrics_table`) where ``desc``
    gives its metrics columns, else the case study's (at most :data:`MAX_ROWS` rows)."""
    if desc is not None and any(m.column for m in desc.metrics.values()):
        return metrics_table(s, desc)
    from rich import box
    from rich.table import Table

    table = Table(title=_title(s, "case study"), box=box.SIMPLE_HEAD, padding=(0, 1), collapse_padding=True, show_edge=False,
                  title_justify="left", caption_justify="left")  # fmt: skip
    for head, width in _COLUMNS:
        table.add_column(head, justify="right", no_wrap=True, min_width=width)
    for w in s["worlds"][:MAX_ROWS]:
        table.add_row(
            str(w["world"]), _held_cell(w), _fmt(w.get("object_slip_m"), 1000, ".1f"), _fmt(w.get("object_twist_deg_max"), 1, ".1f"),
            _fmt(_worst(w.get("grasp_force_rms_error_n"))), _fmt(_worst(w.get("carry_force_rms_error_n"))),
            _fmt(_least(w.get("min_normal_force_motion_n"))), _fmt(_worst(w.get("tactile_estimate_rms_error_n"))),
            _fmt(w.get("y_error_max_m"), 1000, ".1f"), _fmt(w.get("table_contact_time_s"), 1, ".1f"),
            _fmt(w.get("steady_orientation_error_deg"), 1, ".1f"),
        )  # fmt: skip
    notes = ["forces: worst finger (min Fn: least); held: yes, twist, drop, slip, DIV(erged), - (not decided)"]
    if len(s["worlds"]) > MAX_ROWS:
        frac = (s.get("aggregate") or {}).get("held_fraction")
        notes.append(f"first {MAX_ROWS} of {len(s['worlds'])} worlds; held in {_fmt(frac, 100, '.0f')} %")
    if s.get("null_reasons"):
        notes.append("-: " + "; ".join(sorted(set(s["null_reasons"].values()))))
    table.caption = "\n".join(notes)
    return table


def print_run_summary(s: dict, console=None, desc=None) -> None:
    """The per-world table (the task ``desc``'s, see :func:`summary_table`) and the verdict line
    (stdout unless ``console`` is given)."""
    from rich.console import Console

    console = console or Console()
    console.print(summary_table(s, desc))
    console.print(f"verdict: {verdict_line(s)}", markup=False, highlight=False, soft_wrap=True)


def _show_sweep(folder: Path) -> None:
    from wamhand_warp import sweep as sw

    path = sw.results_path(folder)
    if not path.is_file():
        meta = sw.read_meta(folder)
        done = len(sw.chunk_files_done(folder, int(meta.get("chunk_count", 0))))
        typer.echo(f"sweep {folder}: unfinished, {done}/{meta.get('chunk_count')} chunks on disk; "
                   f"finish it with: wamhand sweep --resume {folder}")  # fmt: skip
        return
    from wamhand_warp.io import readers

    if path.suffix == ".parquet":
        rows = readers.read_parquet_rows(path, f"rebuild it from the chunks: rm {path} && wamhand sweep --resume {folder}")
    else:
        rows = sw.load_results(path)
    man = folder / "manifest.json"
    if man.is_file():
        m = readers.read_json_object(man, f"the results are whole ({path}); the manifest is only the sweep's record: "
                                          f"remove it to show the table without it")  # fmt: skip
        extra = m.get("extra") if isinstance(m.get("extra"), dict) else {}
        stopped = extra.get("interrupted") or m.get("status") == "interrupted"
        typer.echo(f"sweep {folder}: {len(rows)} variants, {extra.get('solver') or '?'} on {extra.get('executor') or '?'}, "
                   f"wall {_fmt(m.get('wall_time_s'), 1, '.0f')} s{'  INTERRUPTED' if stopped else ''}")  # fmt: skip
    typer.echo(sw.failure_table(rows, sort_by="object_slip_m"))
    typer.echo(f"results in {path}  (Python: wamhand_warp.load_sweep({str(folder)!r}))")


@app.command()
def show(
    folder: str = typer.Argument(..., help=_h("A run folder (summary.json) or a sweep folder (sweep.json).")),
    json_: bool = typer.Option(False, "--json", help=_h("Print summary.json itself (runs only). Default: off.")),
) -> None:
    """Reprint the summary of a finished run (table and verdict) or sweep (failure table)."""
    path = Path(folder)
    if not path.is_dir():
        _fail(f"folder: {folder!r} is not a folder; expected a run or sweep folder")
    if (path / "sweep.json").is_file():
        if json_:
            _fail(f"--json: {folder!r} is a sweep folder; its table is results.parquet (wamhand_warp.load_sweep)")
        try:
            _show_sweep(path)
        except ValueError as exc:
            _fail(str(exc))
        return
    summary = path / "summary.json"
    if not summary.is_file():
        _fail(f"folder: {folder!r} has no summary.json or sweep.json; expected a run or sweep folder")
    from wamhand_warp.io.readers import DamagedFile, read_json_object

    fix = f"run it again: wamhand run --config {path / 'config.toml'} --out NEW_FOLDER"
    try:
        s = read_json_object(summary, fix, None if json_ else SUMMARY_KEYS)
        if not json_:
            bad = [i for i, w in enumerate(s["worlds"]) if not (isinstance(w, dict) and isinstance(w.get("world"), int))]
            if bad:
                raise DamagedFile(f"{summary}: worlds[{bad[0]}]: expected an object with an integer 'world'; {fix}")
    except ValueError as exc:
        _fail(str(exc))
    if json_:
        typer.echo(json.dumps(s, indent=2))
        return
    try:
        desc = _task_of_run(path, s)
    except ValueError as exc:
        _fail(str(exc))
    from io import StringIO

    from rich.console import Console

    buf = StringIO()  # drawn whole first: a value of the wrong type is one line, not half a table and a traceback
    try:
        print_run_summary(s, Console(file=buf, width=Console().width, force_terminal=Console().is_terminal), desc)
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        _fail(f"{summary}: a value of the wrong type ({type(exc).__name__}: {' '.join(str(exc).split())[:100]}); {fix}")
    typer.echo(buf.getvalue(), nl=False)
    typer.echo(f"outputs in {path}")


def _task_of_run(folder: Path, s: dict):
    """The descriptor of the task that made the run: the summary's ``task``, else the manifest's
    (``extra.task``), else the default task (runs written before either named it)."""
    from wamhand_warp.tasks.registry import get_task

    name = s.get("task")
    man = folder / "manifest.json"
    if name is None and man.is_file():
        try:
            extra = json.loads(man.read_text()).get("extra")
        except (OSError, ValueError, AttributeError):
            extra = None  # the manifest is only the run's record: the table does without it
        name = extra.get("task") if isinstance(extra, dict) else None
    if name is not None and not isinstance(name, str):
        raise ValueError(f"{folder / 'summary.json'}: task: expected a task's name, got {name!r}")
    return get_task(name)


#: The keys (and types) of summary.json that the table needs.
SUMMARY_KEYS = {"worlds": list, "world_count": int, "duration_s": (int, float), "wall_time_s": (int, float)}
