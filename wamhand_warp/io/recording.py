"""Rerun (.rrd) recording of one world of a task's run.

:func:`write_recording` writes, for one world of a record (see :mod:`wamhand_warp.io.figures` for the
time-series keys), a Rerun 0.41 recording with

* ``world/bodies/<body>``: each MJCF body's pose over time (``Transform3D`` on the ``sim_time``
  timeline, from ``body_q`` (T, W, B, 7) = position + quaternion x, y, z, w, subsampled to
  ``max_rate_hz``) and, static under it, the body's geoms (``Boxes3D``, ``Capsules3D``,
  ``Cylinders3D``, ``Ellipsoids3D``, ``Mesh3D``; planes as a large thin box). Bodies welded to the
  world (no joint between them and the world) that are not in ``body_names`` get their static
  pose from the MJCF; other bodies without a pose are left out.
* ``world/contacts/points`` / ``world/contacts/forces``: contact points and the hand's force on
  the object (``contact_point``, ``contact_force`` (T, W, C, 3), ``contact_count`` (T, W)), arrows
  scaled by ``force_scale`` [m/N] (1 cm per N).
* ``world/bodies/<pad body>/tactile``: the 24 cells of each pad as coloured points, and
  ``tactile/<pad>`` the same pressures as a heat-map image, one pixel per cell (``tactile_pressure``
  (T, W, 4, 24) [N/cm^2]; fingertip pads 8 rows x 3 columns, palm 4 x 7).
* ``plots/...``: ``Scalars`` series the task's ``RECORDING_PLOTS`` name (``plots``: group ->
  (title, panels); the case study's: contact forces, wrist wrench, CLIK and object-pose errors, push;
  at the record's full rate), ``events`` a ``TextLog`` of the phase times.
* a default blueprint: the 3D scene and the tactile heat maps on the left, the plots (one tab per
  paper figure) on the right.

Every key is optional except ``time``. Open the file with ``rerun <path>`` (:func:`view_command`).
:class:`RecordingWriter` writes it block by block (as a run makes its rows); the scene's geometry and
poses come from :mod:`wamhand_warp.io.rerun_scene`.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from wamhand_warp.model.names import PAD_NAMES

from wamhand_warp.io.figures import record_get, world_series
from wamhand_warp.io.rerun_scene import TIMELINE, entity_part, log_scene_rows, model_from_mjcf_cached, scene_plan

#: Bodies carrying the tactile pads, in pad order (finger 1, finger 2, thumb, palm).
PAD_BODIES = ("bh_f1_outer", "bh_f2_outer", "bh_f3_outer", "bh_palm")


# --------------------------------------------------------------------------------------------- helpers


def subsample_indices(t: np.ndarray, max_rate_hz: float) -> np.ndarray:
    """Indices of ``t`` keeping at most one sample per ``1 / max_rate_hz`` bucket (the first one)."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    if t.size == 0:
        return np.zeros(0, dtype=np.int64)
    if not max_rate_hz or max_rate_hz <= 0:
        return np.arange(t.size)
    bucket = np.floor((t - t[0]) * float(max_rate_hz) + 1e-6).astype(np.int64)
    _, idx = np.unique(bucket, return_index=True)
    idx = np.sort(idx)
    if idx[-1] != t.size - 1 and t.size > 1:  # keep the final sample, so the end state is shown
        idx = np.append(idx, t.size - 1)
    return idx


def _heat_colors(values: np.ndarray, vmax: float) -> np.ndarray:
    """RGBA uint8 colours of ``values`` on [0, vmax] (matplotlib's inferno; a ramp without it)."""
    x = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64) / max(vmax, 1e-12)), 0.0, 1.0)
    try:
        import matplotlib

        cmap = matplotlib.colormaps["inferno"]
        return (np.asarray(cmap(x)) * 255.0).round().astype(np.uint8)
    except Exception:  # noqa: BLE001 - matplotlib missing or old
        out = np.empty(x.shape + (4,), dtype=np.uint8)
        out[..., 0] = (255 * np.sqrt(x)).astype(np.uint8)
        out[..., 1] = (255 * x**2).astype(np.uint8)
        out[..., 2] = (255 * (1 - x) * x * 2).astype(np.uint8)
        out[..., 3] = 255
        return out


def _log_contacts(rec, record, world: int, idx: np.ndarray, times: np.ndarray, force_scale: float,
                  static: set[str]) -> bool:  # fmt: skip
    """Contact points and force arrows at rows ``idx`` (their static styles once: ``static``)."""
    import rerun as rr

    pts = record_get(record, "contact_point")
    if pts is None:
        return False
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 4 or not (0 <= world < pts.shape[1]):
        return False
    pts = pts[idx, world]  # (N, C, 3)
    n, c = pts.shape[0], pts.shape[1]
    cnt = record_get(record, "contact_count")
    if cnt is not None:
        cnt = np.clip(np.asarray(cnt)[idx, world].astype(np.int64), 0, c)
    else:
        cnt = np.full(n, c, dtype=np.int64)
    mask = np.arange(c)[None, :] < cnt[:, None]
    tindex = [rr.TimeColumn(TIMELINE, duration=times)]
    if "world/contacts/points" not in static:
        static.add("world/contacts/points")
        rec.log("world/contacts/points", rr.Points3D(np.zeros((0, 3)), radii=0.004, colors=[255, 40, 200]), static=True)
    if n:
        rec.send_columns("world/contacts/points", indexes=tindex, columns=rr.Points3D.columns(positions=pts[mask]).partition(cnt))
    frc = record_get(record, "contact_force")
    if frc is not None:
        frc = np.asarray(frc, dtype=np.float64)
        if frc.ndim == 4 and frc.shape[:3] == np.shape(record_get(record, "contact_point"))[:3]:
            frc = frc[idx, world]
            if "world/contacts/forces" not in static:
                static.add("world/contacts/forces")
                rec.log("world/contacts/forces", rr.Arrows3D(vectors=np.zeros((0, 3)), radii=0.002, colors=[255, 200, 0]), static=True)
            if n:
                rec.send_columns(
                    "world/contacts/forces",
                    indexes=tindex,
                    columns=rr.Arrows3D.columns(vectors=force_scale * frc[mask], origins=pts[mask]).partition(cnt),
                )
    return True


def _pad_grid(pad: int) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
    """Image shape and (row, col) of each of the 24 cells of a pad (fingertip 8 x 3, palm 4 x 7)."""
    from wamhand_warp.model import tactile

    pos = np.asarray(tactile.CELL_POS[pad])
    n = pos.shape[0]
    if pad < 3:
        rows, cols = np.arange(n) // 3, np.arange(n) % 3
        rows = rows.max() - rows  # tip at the top of the image
        return (int(rows.max()) + 1, 3), rows, cols
    x_mm, y_mm = pos[:, 0] * 1e3, pos[:, 1] * 1e3
    ys = np.unique(np.round(y_mm, 1))[::-1]
    rows = np.array([int(np.argmin(np.abs(ys - y))) for y in y_mm])
    pitch = np.min(np.diff(np.unique(np.round(x_mm, 1)))) if np.unique(np.round(x_mm, 1)).size > 1 else 1.0
    cols = np.round((x_mm.max() - x_mm) / pitch).astype(np.int64)
    return (len(ys), int(cols.max()) + 1), rows, cols


def _log_tactile(rec, p: np.ndarray, times: np.ndarray, placed: set[str]) -> list[str]:
    """Heat-map images ``tactile/<pad>`` and coloured cells on the pad bodies of the pressures ``p``
    (N, pads, cells) at ``times``, on one colour scale (their 99.5th percentile); returns the image
    entities."""
    import rerun as rr

    n = p.shape[0]
    finite = p[np.isfinite(p)]
    vmax = float(np.percentile(finite, 99.5)) if finite.size else 1.0
    vmax = vmax if vmax > 0 else 1.0
    tindex = [rr.TimeColumn(TIMELINE, duration=times)]
    try:
        from wamhand_warp.model import tactile

        cell_pos = np.asarray(tactile.CELL_POS)
    except Exception:  # noqa: BLE001 - warp unavailable: no 3D cells, images on a plain grid
        cell_pos = None
    images = []
    for pad in range(min(p.shape[1], len(PAD_NAMES))):
        vals = p[:, pad, :]
        colors = _heat_colors(vals, vmax)  # (N, 24, 4)
        body = PAD_BODIES[pad]
        if cell_pos is not None and body in placed and vals.shape[1] == cell_pos.shape[1]:
            ent = f"world/bodies/{entity_part(body)}/tactile"
            rec.log(ent, rr.Points3D(cell_pos[pad], radii=0.0018), static=True)
            rec.send_columns(
                ent, indexes=tindex, columns=rr.Points3D.columns(colors=colors.reshape(-1, 4)).partition(np.full(n, vals.shape[1]))
            )
        if cell_pos is not None and vals.shape[1] == cell_pos.shape[1]:
            (h, w), rows, cols = _pad_grid(pad)
        else:
            h, w = vals.shape[1], 1
            rows, cols = np.arange(h), np.zeros(h, dtype=np.int64)
        img = np.full((n, h, w, 3), 60, dtype=np.uint8)
        img[:, rows, cols, :] = colors[..., :3]
        # one pixel per cell: the viewer magnifies 2D images with nearest filtering (blocky cells), so an
        # upsampled copy would only make the file larger (64x the pixels at 8x8)
        ent = f"tactile/{PAD_NAMES[pad]}"
        fmt = rr.components.ImageFormat(
            width=img.shape[2], height=img.shape[1], color_model="RGB", channel_datatype=rr.ChannelDatatype.U8
        )
        rec.log(ent, rr.Image.from_fields(format=fmt), static=True)
        rec.send_columns(ent, indexes=tindex, columns=rr.Image.columns(buffer=img.reshape(n, -1)))
        images.append(ent)
    rec.log("tactile/scale", rr.TextDocument(f"Tactile heat maps: inferno colour map, 0 ... {vmax:.3g} N/cm^2"), static=True)
    return images


_SERIES_COLORS = ([220, 50, 50], [50, 160, 50], [50, 90, 220])


def _log_plots(rec, record, world: int, t_full: np.ndarray, static: set[str], plots: dict) -> dict[str, list[str]]:
    """Scalars series of the rows of ``record`` (their styles once: ``static``) as ``plots`` (the task's
    ``RECORDING_PLOTS``) groups them; returns {group: [panel entity, ...]} of what was logged."""
    import rerun as rr

    tindex = [rr.TimeColumn(TIMELINE, duration=t_full)]
    cache: dict[str, np.ndarray | None] = {}
    logged: dict[str, list[str]] = {}
    for group, (_title, panels) in plots.items():
        for panel, series, unit in panels:
            panel_ent = f"plots/{group}/{panel}"
            any_logged = False
            for i, (key, col, label) in enumerate(series):
                if key not in cache:
                    cache[key] = world_series(record, key, world)
                a = cache[key]
                if a is None or a.shape[0] != t_full.size:
                    continue
                if col >= a.shape[1]:
                    continue
                ent = f"{panel_ent}/{label}"
                color = [0, 0, 0] if label == "desired" else _SERIES_COLORS[i % 3]
                if ent not in static:
                    static.add(ent)
                    rec.log(ent, rr.SeriesLines(names=f"{label} [{unit}]", colors=color, widths=1.5), static=True)
                rec.send_columns(ent, indexes=tindex, columns=rr.Scalars.columns(scalars=a[:, col]))
                any_logged = True
            if any_logged:
                logged.setdefault(group, []).append(panel_ent)
    return logged


def _blueprint(has_scene: bool, images: list[str], plots: dict[str, list[str]], has_events: bool, titles=None):
    import rerun.blueprint as rrb

    left = []
    if has_scene:
        left.append(rrb.Spatial3DView(origin="world", name="Scene"))
    if images:
        left.append(rrb.Horizontal(*[rrb.Spatial2DView(origin=e, name=e.split("/")[-1]) for e in images], name="Tactile"))
    tabs = []
    for group, panels in plots.items():
        title = (titles or {}).get(group, group)
        views = [rrb.TimeSeriesView(origin=p, name=f"{title}: {p.split('/')[-1]}") for p in panels]
        tabs.append(rrb.Vertical(*views, name=title))
    if has_events:
        tabs.append(rrb.TextLogView(origin="events", name="Phases"))
    tabs.append(rrb.TextDocumentView(origin="info", name="Info"))
    parts = []
    if left:
        parts.append(rrb.Vertical(*left, row_shares=[3, 1][: len(left)]))
    if tabs:
        parts.append(rrb.Tabs(*tabs))
    if not parts:
        return None
    root = parts[0] if len(parts) == 1 else rrb.Horizontal(*parts, column_shares=[3, 2])
    return rrb.Blueprint(root, rrb.TimePanel(state="expanded"), collapse_panels=False)


# --------------------------------------------------------------------------------------------- public


def concat_blocks(blocks: list) -> dict:
    """Consecutive blocks of a record as one: the time series (first axis = the block's rows)
    concatenated, the rest (``body_names``, ``mjcf``) from the first block."""
    first = blocks[0]
    out = {}
    for key in first:
        v = first[key]
        n = np.shape(first["time"])[0]
        if key != "body_names" and isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n:
            out[key] = np.concatenate([np.asarray(b[key]) for b in blocks], axis=0)
        else:
            out[key] = v
    return out


class RecordingWriter:
    """A recording written block by block, as a run makes its time series (an output worker writes the
    scene, the contacts and the plots while the run simulates); :func:`write_recording` is one block.

    ``RecordingWriter(path, mjcf_text, world, ...)``, then :meth:`append` each block of the record
    (dicts of the same keys as a record, consecutive in time), then :meth:`finish`. The recording holds
    the same data whatever the blocks: 3D data are subsampled to ``max_rate_hz`` on the times of the
    whole stream (the first sample of each ``1 / max_rate_hz`` bucket, and the last sample); the
    tactile heat maps, whose colour scale is the 99.5th percentile of every pressure recorded, are
    logged at :meth:`finish`. ``body_names`` (default: the first block's) name the bodies of
    ``body_q``; ``events``: whether the blueprint has a phase log (phases are logged at finish).
    Blocks are logged ``batch_rows`` rows at a time (fewer, larger chunks: a smaller file).
    """

    def __init__(self, path: str | Path, mjcf_text: str | None = None, world: int = 0, max_rate_hz: float = 50, *,
                 force_scale: float = 0.01, application_id: str = "wamhand_warp", body_names=None,
                 events: bool = True, batch_rows: int = 2048, plots: dict | None = None):  # fmt: skip
        self.path = Path(path)
        self.plots = dict(plots or {})
        self.mjcf_text, self.world, self.max_rate_hz = mjcf_text, int(world), float(max_rate_hz or 0)
        self.force_scale, self.application_id = float(force_scale), application_id
        self.body_names = body_names
        self.events = bool(events)
        self.rows = 0
        self.notes: list[str] = []
        self._rec = None
        self._t0 = None
        self._bucket = None  # the subsampling bucket of the last row seen
        self._last: dict | None = None  # the last row seen (kept for the final 3D sample)
        self._last_kept = False
        self._tactile: list[np.ndarray] = []
        self._tactile_t: list[np.ndarray] = []
        self._scene = None  # (animated bodies, placed bodies), from the first block
        self.batch_rows = max(1, int(batch_rows))
        self._pending: list = []
        self._pending_rows = 0

    def _begin(self, block) -> None:
        import rerun as rr

        self.path.parent.mkdir(parents=True, exist_ok=True)
        mjcf_text = self.mjcf_text if self.mjcf_text is not None else record_get(block, "mjcf")
        self.model = self.data = None
        if mjcf_text:
            try:
                self.model, self.data = model_from_mjcf_cached(str(mjcf_text))
            except Exception as exc:  # noqa: BLE001 - a bad MJCF must not lose the rest of the recording
                self.notes.append(f"MJCF not loaded ({exc}); no geometry")
        if self.body_names is None:
            self.body_names = record_get(block, "body_names")
        rec = rr.RecordingStream(self.application_id, make_default=False, make_thread_default=False)
        # The blueprint depends on what is in the record: decide it before streaming to the file.
        self.has_scene = self.model is not None or record_get(block, "body_q") is not None
        world = self.world
        bp_images = [f"tactile/{n}" for n in PAD_NAMES] if record_get(block, "tactile_pressure") is not None else []
        bp_plots: dict[str, list[str]] = {}
        for group, (_title, panels) in self.plots.items():
            for panel, series, _unit in panels:
                if any(world_series(block, key, world) is not None for key, _c, _l in series):
                    bp_plots.setdefault(group, []).append(f"plots/{group}/{panel}")
        titles = {group: title for group, (title, _panels) in self.plots.items()}
        rec.save(str(self.path), default_blueprint=_blueprint(self.has_scene, bp_images, bp_plots, self.events, titles))
        self._rec = rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._static_logged: set[str] = set()

    def _keep_rows(self, t: np.ndarray) -> np.ndarray:
        """Indices of the rows of this block that the 3D data keep (see :func:`subsample_indices`)."""
        if t.size == 0:
            return np.zeros(0, dtype=np.int64)
        if self.max_rate_hz <= 0:
            return np.arange(t.size)
        if self._t0 is None:
            self._t0 = float(t[0])
        bucket = np.floor((t - self._t0) * self.max_rate_hz + 1e-6).astype(np.int64)
        prev = np.concatenate([[self._bucket if self._bucket is not None else bucket[0] - 1], bucket[:-1]])
        self._bucket = int(bucket[-1])
        return np.flatnonzero(bucket != prev)

    def append(self, block) -> None:
        """Add the next block of the record (rows after the previous block's); logged once
        ``batch_rows`` rows are pending (and at :meth:`finish`)."""
        t = record_get(block, "time")
        if t is None:
            raise ValueError("record: missing 'time'")
        self._pending.append(block)
        self._pending_rows += int(np.shape(t)[0]) if np.ndim(t) else 1
        if self._pending_rows >= self.batch_rows:
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        blocks, self._pending, self._pending_rows = self._pending, [], 0
        self._log_block(blocks[0] if len(blocks) == 1 else concat_blocks(blocks))

    def _log_block(self, block) -> None:
        t_block = np.asarray(record_get(block, "time"), dtype=np.float64).reshape(-1)
        if self._rec is None:
            self._begin(block)
        idx = self._keep_rows(t_block)
        self._log_rows(block, idx, t_block[idx])
        _log_plots(self._rec, block, self.world, t_block, self._static_logged, self.plots)
        if t_block.size:
            self._last = {"block": block, "row": t_block.size - 1, "time": t_block[-1:]}
            self._last_kept = bool(idx.size) and int(idx[-1]) == t_block.size - 1
        self.rows += t_block.size

    def _log_rows(self, block, idx: np.ndarray, times: np.ndarray) -> None:
        rec, world = self._rec, self.world
        if self.has_scene:
            if self._scene is None:
                self._scene = scene_plan(rec, block, self.model, self.data, world, self.body_names, self.notes)
            log_scene_rows(rec, block, self._scene[0], world, idx, times)
        _log_contacts(rec, block, world, idx, times, self.force_scale, self._static_logged)
        p = record_get(block, "tactile_pressure")
        if p is not None:
            p = np.asarray(p, dtype=np.float64)
            if p.ndim == 4 and 0 <= world < p.shape[1] and p.shape[2] >= 1:
                self._tactile.append(p[idx, world])
                self._tactile_t.append(times)

    def finish(self, phases: dict[str, float] | None = None) -> Path:
        """Log the last 3D sample (if the subsampling left it out), the tactile heat maps, the
        ``phases`` ({name: time [s]}) and the info text; close the file. Returns the path."""
        import rerun as rr

        self._flush()
        if self._rec is None:
            raise ValueError("record: missing 'time'")
        rec = self._rec
        try:
            if self._last is not None and not self._last_kept:  # the end state is shown
                self._log_rows(self._last["block"], np.array([self._last["row"]]), self._last["time"])
            if self._tactile:
                placed = self._scene[1] if self._scene is not None else set()
                _log_tactile(rec, np.concatenate(self._tactile, axis=0), np.concatenate(self._tactile_t), placed)
            if phases:
                for name, tp in dict(phases).items():
                    rec.set_time(TIMELINE, duration=float(tp))
                    rec.log("events", rr.TextLog(f"{name} at {float(tp):.3f} s", level="INFO"))
                rec.reset_time()
            info = [f"world {self.world}, {self.rows} samples, 3D at <= {self.max_rate_hz:g} Hz, "
                    f"contact arrows {self.force_scale * 100:g} cm/N"]  # fmt: skip
            rec.log("info", rr.TextDocument("\n".join(info + self.notes)), static=True)
        finally:
            self.close()
        return self.path

    def close(self) -> None:
        """Flush and close the file (also of an abandoned recording: rows still pending are dropped)."""
        self._pending, self._pending_rows = [], 0
        if self._rec is not None:
            rec, self._rec = self._rec, None
            rec.flush()
            rec.disconnect()


def write_recording(
    record: Any,
    path: str | Path,
    mjcf_text: str | None = None,
    world: int = 0,
    max_rate_hz: float = 50,
    *,
    phases: dict[str, float] | None = None,
    force_scale: float = 0.01,
    application_id: str = "wamhand_warp",
    plots: dict | None = None,
) -> Path:
    """Write one world of ``record`` to the Rerun file ``path``; return the path.

    ``mjcf_text`` (default ``record["mjcf"]``) gives the geometry; without it only the body frames
    are drawn. 3D data are subsampled to ``max_rate_hz``; plots keep every sample. ``phases``
    ({name: time [s]}, default ``record["phases"]``) are logged as ``events``. The record as one
    block of a :class:`RecordingWriter`.
    """
    if record_get(record, "time") is None:
        raise ValueError("record: missing 'time'")
    if phases is None:
        phases = record_get(record, "phases")
    writer = RecordingWriter(path, mjcf_text, world, max_rate_hz, force_scale=force_scale, application_id=application_id,
                             events=bool(phases), plots=plots)  # fmt: skip
    try:
        writer.append(record)
    except BaseException:
        writer.close()
        raise
    return writer.finish(phases)


def view_command(path: str | Path) -> str:
    """The shell command that opens ``path`` in the Rerun viewer."""
    return f"rerun {Path(path)}"


def _has_display() -> bool:
    if os.name == "nt" or os.uname().sysname == "Darwin":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(path: str | Path) -> str:
    """Spawn the Rerun viewer on ``path``; with no display (or no viewer), say how to open it instead."""
    cmd = view_command(path)
    if not Path(path).exists():
        return f"recording {path} does not exist"
    if not _has_display():
        return f"no display (DISPLAY / WAYLAND_DISPLAY unset): open the recording with `{cmd}` on a machine with a display"
    exe = shutil.which("rerun")
    if exe is None:
        return f"the `rerun` viewer executable is not on PATH: install rerun-sdk and run `{cmd}`"
    try:
        subprocess.Popen(
            [exe, str(path)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    except OSError as exc:
        return f"could not start the viewer ({exc}): run `{cmd}`"
    return f"viewer started: {cmd}"
