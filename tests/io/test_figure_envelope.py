"""The figures' min/max-envelope decimation: every run's extremes (so every spike) survive, every point
is a sample of the input, and a figure drawn from a long record shows its one-sample spike."""


import numpy as np
import pytest

from wamhand_warp.tasks.case_study import figures
from wamhand_warp.io.figures import PLOT_BUCKETS, envelope  # noqa: F401


def test_a_one_sample_spike_survives_and_every_point_is_a_sample():
    rng = np.random.default_rng(3)
    n = 20_011  # not a multiple of the run length: a short last run
    t = 0.002 * np.arange(n)
    y = 0.01 * rng.standard_normal(n)
    up, down = int(rng.integers(1, n - 1)), int(rng.integers(1, n - 1))
    y[up], y[down] = 25.0, -13.0
    te, ye = envelope(t, y)
    assert len(te) <= 2 * PLOT_BUCKETS + 2 and len(te) < n / 5
    assert ye.max() == 25.0 and te[np.argmax(ye)] == t[up]  # at its own time, not moved
    assert ye.min() == -13.0 and te[np.argmin(ye)] == t[down]
    idx = np.searchsorted(t, te)
    np.testing.assert_array_equal(t[idx], te)  # every point is a sample, in time order
    np.testing.assert_array_equal(y[idx], ye)
    assert np.all(np.diff(te) > 0)
    assert te[0] == t[0] and te[-1] == t[-1]  # the same x extent as the full curve


def test_each_run_keeps_its_own_extremes():
    """Per run of k samples the envelope has that run's min and max (a sine plus noise, 7 runs checked)."""
    n, buckets = 10_000, 50
    t = np.linspace(0.0, 1.0, n)
    y = np.sin(40 * t) + 0.3 * np.random.default_rng(0).standard_normal(n)
    te, ye = envelope(t, y, buckets)
    k = -(-n // buckets)
    for b in (0, 1, 17, 25, 33, 48, 49):
        lo, hi = b * k, min(n, (b + 1) * k)
        inside = (te >= t[lo]) & (te <= t[hi - 1])
        assert ye[inside].max() == y[lo:hi].max() and ye[inside].min() == y[lo:hi].min()


def test_short_series_unchanged_and_nan_gap_kept():
    t = np.arange(100.0)
    y = np.sin(t)
    te, ye = envelope(t, y)
    assert te is t and ye is y
    n = 50_000
    t = np.arange(n, dtype=float)
    y = np.cos(t / 500)
    y[20_000:20_100] = np.nan  # a diverged stretch: the curve must still break there
    te, ye = envelope(t, y)
    assert np.isnan(ye).any()
    assert np.nanmax(ye) == np.nanmax(y) and np.nanmin(ye) == np.nanmin(y)


def test_a_drawn_figure_shows_the_spike_of_a_long_record(monkeypatch, tmp_path):
    """Fig. 3 from a 40 s record at 500 Hz with a one-sample 20 N spike on the thumb: the drawn curve
    reaches 20 N (a stride of 5 would miss it 4 times in 5), with far fewer points than samples."""
    n = 20_000
    t = 0.002 * np.arange(1, n + 1)
    force = np.full((n, 1, 4), 5.0)
    force[12_347, 0, 2] = 20.0
    rec = {"time": t, "true_force": force, "desired_force": np.full((n, 1, 3), 5.0)}
    drawn = {}

    def capture(fig, path):
        drawn["lines"] = [(ax.get_ylabel(), line) for ax in fig.axes for line in ax.get_lines()]
        import matplotlib.pyplot as plt

        plt.close(fig)
        return path

    monkeypatch.setattr(figures, "_save", capture)
    assert figures.draw_figure(rec, "fig3_contact_forces.png", tmp_path / "f.png", phases={}) is not None
    thumb = [line for label, line in drawn["lines"] if label.startswith("thumb") and line.get_label() == "true (engine)"]
    assert len(thumb) == 1
    x, y = thumb[0].get_xdata(), thumb[0].get_ydata()
    assert y.max() == 20.0 and x[np.argmax(y)] == pytest.approx(t[12_347])
    assert len(y) <= 2 * PLOT_BUCKETS + 2


def test_every_text_of_every_figure_lies_inside_it(tmp_path, monkeypatch):
    """The fixed layout (no tight_layout) leaves no label, tick label, title or phase name cut off, with
    values of the sizes a run gives (mm errors, 1e-5 rad, N, N m)."""
    n = 5000
    t = np.linspace(0.0, 40.0, n)
    s = np.sin(t)[:, None, None]
    rec = {"time": t, "true_force": 5 + 10 * np.abs(s) * np.ones((1, 1, 4)), "tactile_force": 5 + 9 * np.abs(s) * np.ones((1, 1, 4)),
           "desired_force": np.full((n, 1, 3), 5.0), "interaction_wrench": np.concatenate([-12.5 * s * np.ones((1, 1, 3)), 0.75 * s * np.ones((1, 1, 3))], 2),
           "clik_error": np.concatenate([3e-5 * s * np.ones((1, 1, 3)), 2e-5 * s * np.ones((1, 1, 3)), -8e-4 * s * np.ones((1, 1, 3))], 2),
           "object_pose_error": 0.0125 * s * np.ones((1, 1, 6)), "push_wrench": np.concatenate([-3.5 * s * np.ones((1, 1, 3)), 0.3 * s * np.ones((1, 1, 3))], 2),
           "hand_target_offset": 0.02 * s * np.ones((1, 1, 3)), "grasp_margin": 0.5 + 0.5 * s[..., 0],
           "grasp_load": np.abs(s) * np.ones((1, 1, 6)), "grasp_capacity": np.full((n, 1, 6), 2.0)}  # fmt: skip
    phases = {"person lets go": 10.0, "tare": 11.0, "motion start": 24.0, "table contact": 32.0, "motion end": 40.0}
    checked = []

    def check(fig, path):
        import matplotlib.pyplot as plt

        fig.canvas.draw()
        tight = fig.get_tightbbox(fig.canvas.get_renderer())  # [in]: every drawn artist, the tick labels shown
        w, h = fig.get_size_inches()
        assert tight.x0 >= -0.01 and tight.y0 >= -0.01 and tight.x1 <= w + 0.01 and tight.y1 <= h + 0.01, (path.name, tight, (w, h))
        for ax in fig.axes:  # and the axes themselves do not overlap (stacked, with a gap)
            for other in fig.axes:
                if other is not ax:
                    a, b = ax.get_position(), other.get_position()
                    assert a.y1 <= b.y0 or b.y1 <= a.y0, path.name
        checked.append(path.name)
        plt.close(fig)
        return path

    monkeypatch.setattr(figures, "_save", check)
    figures.write_figures(rec, tmp_path, world=0, phases=phases)
    assert sorted(checked) == sorted(figures.FIGURE_FILES)
