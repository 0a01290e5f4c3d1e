"""The breakaway task: the turn that ends the ramp, the reported torque against the margin's capacity."""

import math

import numpy as np
import pytest

from wamhand_warp.tasks.breakaway import BreakawayCfg, run_breakaway
from wamhand_warp.tasks.breakaway.ramp import breakaway_torque, summary, turn_angle_deg


def test_breakaway_torque_interpolates_the_first_turn_past_the_threshold():
    """Angle 0, 0.5, 1.5 deg at torques 0, 1, 2 N m: 1 deg is crossed half way, at 1.5 N m; a world that
    never turns reports NaN."""
    t = np.array([0.0, 1.0, 2.0])
    angle = np.array([[0.0, 0.0], [0.5, 0.1], [1.5, 0.2]])
    torque = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    tau, when = breakaway_torque(t, angle, torque, 1.0)
    assert tau[0] == pytest.approx(1.5) and when[0] == pytest.approx(1.5)
    assert math.isnan(tau[1]) and math.isnan(when[1])


def test_turn_angle_is_the_rotation_in_the_palm_since_the_start():
    """The object turns 2 deg about world z while the palm turns 30 deg about x with it too: the turn in
    the palm is the 2 deg alone."""
    def quat(axis, deg):
        h = math.radians(deg) / 2
        return np.r_[np.sin(h) * np.asarray(axis, float), np.cos(h)]

    from wamhand_warp.spatial import quat_multiply

    palm = np.stack([np.r_[0, 0, 1.0, quat([0, 0, 1], 0)], np.r_[0, 0, 1.0, quat([1, 0, 0], 30)]])[:, None]
    obj = np.stack([np.r_[0.1, 0, 1.0, quat([0, 0, 1], 0)],
                    np.r_[0.1, 0, 1.0, quat_multiply(quat([1, 0, 0], 30), quat([0, 0, 1], 2))]])[:, None]  # fmt: skip
    ang = turn_angle_deg(palm, obj, 0)
    assert ang[0, 0] == pytest.approx(0.0, abs=1e-9) and ang[1, 0] == pytest.approx(2.0, rel=1e-9)


@pytest.mark.parametrize("kwargs, match", [({"axis": "diagonal"}, "axis"), ({"object_axis": (0.0, 0.0, 0.0)}, "object_axis"),
                                           ({"turn_deg": 0.0}, "turn_deg")])  # fmt: skip
def test_config_rejects_bad_values(kwargs, match):
    """Name the field, the value and what is allowed."""
    with pytest.raises(ValueError, match=match):
        BreakawayCfg(**kwargs)


def test_grasp_axis_breakaway_is_within_10_percent_of_the_capacity():
    """A torque ramp about the sensed grasp axis at the default friction: the object turns 1 deg at a
    torque within 10 % of the capacity the margin computes at the sensed contacts (the weight carried
    included), and within 10 % of the engine contacts' (ground truth); the pure capacity (no load) is
    larger than both (the weight takes some of the friction)."""
    cfg = BreakawayCfg(axis="grasp")
    r = run_breakaway(cfg)
    s = summary(cfg, r)
    assert 0.9 < s["ratio"] < 1.1, s
    assert 0.9 < s["true_ratio"] < 1.1, s
    assert s["pure_capacity"] > s["capacity"] and s["true_pure_capacity"] > s["true_capacity"]
    assert 0.1 < s["breakaway_torque"] < 0.4  # N m: mu_t and mu f_n x the finger spacing, not a wild number


def test_object_axis_along_the_grasp_gives_the_grasp_axis_breakaway():
    """The object's y axis is the grasp axis of the set-up: a ramp about it turns about the sensed grasp
    axis (or its reverse) and reports that axis's capacity (within 1 %) and a breakaway within 10 % of it."""
    cfg = BreakawayCfg(axis="object", object_axis=(0.0, 1.0, 0.0))
    r = run_breakaway(cfg)
    short = BreakawayCfg(axis="grasp", max_ramp_s=0.2)
    g = run_breakaway(short)
    dot = float(r["axis"][0] @ g["axis"][0])
    assert abs(abs(dot) - 1.0) < 1e-3
    if dot < 0:
        g = run_breakaway(BreakawayCfg(axis="grasp", max_ramp_s=0.2, reverse=True))
    assert r["capacity"][0] == pytest.approx(g["capacity"][0], rel=0.01)
    assert 0.9 < r["ratio"][0] < 1.1


def test_wamhand_run_task_breakaway_writes_a_run_folder(tmp_path):
    """``wamhand run --task breakaway --set axis=grasp``: exit 0, summary.json with the breakaway torque
    within 10 % of the capacity, timeseries.h5 with the turn [deg] and the torque [N m], the figure;
    ``wamhand tasks`` lists it."""
    import json

    import h5py
    from typer.testing import CliRunner

    from wamhand_warp.cli import app

    runner = CliRunner()
    listed = runner.invoke(app, ["tasks"])
    assert listed.exit_code == 0 and "breakaway" in listed.output
    out = tmp_path / "bk"
    res = runner.invoke(app, ["run", "--task", "breakaway", "--set", "axis=grasp", "--out", str(out)])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert 0.9 < s["ratio"] < 1.1 and s["axis"] == "grasp"
    assert "breakaway" in s["verdict"]
    with h5py.File(out / "timeseries.h5") as f:
        assert f["turn_deg"].attrs["units"] == "deg" and f["applied_torque"].attrs["units"] == "N m"
        assert f["turn_deg"][-1, 0] > 1.0
    assert (out / "figures" / "breakaway_turn.png").is_file()


def test_sweep_of_the_breakaway_task_over_friction(tmp_path):
    """``wamhand sweep --task breakaway --param scene.friction=[0.5,1.2]``: one batch, a row per friction
    with the breakaway torque within 10 % of the capacity, larger at the larger friction; not judged.
    ``wamhand sweep replay`` of a row (its batch, or the variant alone) gives the row's metrics bit for
    bit and a run folder of that world; a row changed by one ulp is reported as differing."""
    import pandas as pd
    from typer.testing import CliRunner

    from wamhand_warp.cli import app

    out = tmp_path / "sw"
    res = CliRunner().invoke(app, ["sweep", "--task", "breakaway", "--param", "scene.friction=[0.5,1.2]", "--out", str(out)])
    assert res.exit_code == 0, res.output
    d = pd.read_parquet(out / "results.parquet").sort_values("param.scene.friction")
    assert d["ratio"].between(0.9, 1.1).all(), d[["ratio"]]
    assert d["breakaway_torque"].iloc[1] > 2.0 * d["breakaway_torque"].iloc[0]
    assert d["success"].isna().all()
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    runner = CliRunner()
    for args, dest in ((["1"], out / "replay-1"), (["0", "--alone", "--out", str(tmp_path / "alone")], tmp_path / "alone")):
        res = runner.invoke(app, ["sweep", "replay", str(out), *args])
        assert res.exit_code == 0 and "metrics equal the row bit for bit" in res.output, res.output
        s = json.loads((dest / "summary.json").read_text())
        row = d[d["id"] == int(args[0])].iloc[0]
        assert s["world_count"] == 1 and s["replay"]["metrics_equal_row"] and s["replay"]["place_in_batch"] == (0 if len(args) > 1 else 1)
        for key in ("breakaway_torque", "capacity", "ratio", "true_capacity"):
            assert s[key] == row[key] and s["worlds"][0][key] == row[key], key
        assert f"{row['breakaway_torque']:.3f} N m" in s["verdict"]
    chunk = out / "chunks" / "chunk_00000.parquet"
    table = pq.read_table(chunk)
    ratio = table.column("ratio").to_pylist()
    ratio[1] = float(__import__("numpy").nextafter(ratio[1], 2.0))
    pq.write_table(table.set_column(table.schema.get_field_index("ratio"), table.schema.field("ratio"),
                                    pa.array(ratio, type=table.schema.field("ratio").type)), chunk)  # fmt: skip
    res = runner.invoke(app, ["sweep", "replay", str(out), "1", "--out", str(tmp_path / "again")])
    assert res.exit_code == 0 and "metrics differ from the row in 1 column(s), first: ratio" in res.output, res.output


def test_wamhand_show_of_a_breakaway_run_prints_its_own_metrics(tmp_path):
    """``wamhand run --task breakaway`` and ``wamhand show`` of its folder print the task's table: a row
    per world whose cells are summary.json's breakaway torque, capacity, ratio and the engine contacts'
    capacity (as the table formats them), no case-study column; the task is read from the summary, else
    from the manifest; a summary naming no registered task is one line, exit 2."""
    import json

    from typer.testing import CliRunner

    from wamhand_warp.cli import app
    from wamhand_warp.tasks.breakaway.series import METRICS

    runner = CliRunner()
    out = tmp_path / "bk"
    res = runner.invoke(app, ["run", "--task", "breakaway", "--world-count", "2", "--set", "max_ramp_s=2.5",
                              "--no-rerun", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert json.loads((out / "manifest.json").read_text())["extra"]["task"] == "breakaway"
    cols = [k for k, m in METRICS.items() if m.column]
    assert {"breakaway_torque", "capacity", "ratio", "true_capacity"} <= set(cols)
    want = [[str(w["world"])] + ["-" if w[k] is None else format(w[k], METRICS[k].spec) for k in cols]
            for w in s["worlds"]]  # fmt: skip
    assert any(w["breakaway_torque"] is not None for w in s["worlds"]), s  # the rows hold numbers, not only dashes

    def rows(text: str):
        return [line.split() for line in text.splitlines() if line.split()[:1] in (["0"], ["1"])]

    assert rows(res.output) == want, res.output  # wamhand run prints the same table
    shown = runner.invoke(app, ["show", str(out)])
    assert shown.exit_code == 0, shown.output
    assert rows(shown.output) == want, shown.output
    assert "slip" not in shown.output and "breakaway: 2 world(s)" in shown.output
    assert s["verdict"] in " ".join(shown.output.split())
    del s["task"]  # the manifest names the task
    (out / "summary.json").write_text(json.dumps(s))
    again = runner.invoke(app, ["show", str(out)])
    assert again.exit_code == 0 and rows(again.output) == want, again.output
    (out / "summary.json").write_text(json.dumps(dict(s, task="no_such_task")))
    bad = runner.invoke(app, ["show", str(out)])
    assert bad.exit_code == 2 and "task: expected one of case_study, breakaway, got 'no_such_task'" in bad.output
    assert "Traceback" not in bad.output
