"""wamhand_warp.open_run: a run folder's summary, config and time series (xarray), from a real run."""

import json
import subprocess
import sys

import numpy as np
import pytest

import wamhand_warp


def test_open_run_refuses_what_is_not_a_run_folder(tmp_path):
    """A missing folder, a sweep folder and a folder without summary.json are one ValueError each."""
    with pytest.raises(ValueError, match="not a folder"):
        wamhand_warp.open_run(tmp_path / "missing")
    (tmp_path / "sweep.json").write_text("{}")
    with pytest.raises(ValueError, match="load_sweep"):
        wamhand_warp.open_run(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="summary.json"):
        wamhand_warp.open_run(empty)


def test_a_run_opens_in_xarray_with_open_run(tmp_path):
    """`wamhand run --duration 0.3`: open_run gives its summary and config, and its time series open in
    xarray (engine h5netcdf) with no phony_dim, a time coordinate equal to the recorded times, labelled
    pads and components, units; the same numbers as the NumPy reader. Importing the package stays cheap."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    out = tmp_path / "run"
    subprocess.run([sys.executable, "-m", "wamhand_warp", "run", "--duration", "0.3", "--no-rerun", "--out", str(out)],
                   check=True, capture_output=True, text=True)  # fmt: skip
    code = "import sys, wamhand_warp; r = wamhand_warp.open_run(sys.argv[1]); r.summary; print('warp' in sys.modules)"
    cheap = subprocess.run([sys.executable, "-c", code, str(out)], check=True, capture_output=True, text=True)
    assert cheap.stdout.strip() == "False"
    run = wamhand_warp.open_run(out)
    assert run.summary == json.loads((out / "summary.json").read_text())
    assert run.config.run_duration == pytest.approx(0.3) and run.manifest["seed"] == 0
    assert repr(run) == (f"<Run {out}: not judged: run ended at 0.3 s, before the grasp is established at 11 s; "
                         f"1 world(s), 0.3 s simulated, {run.summary['solver']}; completed>")  # fmt: skip
    arrays = run.arrays()
    with run.timeseries as ds:
        assert isinstance(ds, xr.Dataset)
        assert not [d for d in ds.sizes if "phony" in d]
        np.testing.assert_array_equal(ds["time"].values, arrays["time"])
        assert ds.sizes["time"] == 150 and ds.sizes["world"] == 1  # 0.3 s at 500 Hz
        assert list(ds["pad"].values) == ["finger1", "finger2", "thumb", "palm"]
        assert ds["ft_wrench"].dims == ("time", "world", "component") and ds["env_force"].dims == ("time", "world")
        assert ds["true_force"].attrs["units"] == "N" and ds["time"].attrs["units"] == "s"
        np.testing.assert_array_equal(ds["tactile_force"].sel(pad="thumb", world=0).values, arrays["tactile_force"][:, 0, 2])
        assert "body_q" in ds and "body_names" in ds.coords
        assert ds.attrs["datasets_not_recorded"] == ""  # one world: the scene datasets are kept
