"""Executors, replicates, the explicit Parquet schema and load_sweep (with a fake, picklable run_chunk)."""

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import wamhand_warp
from wamhand_warp import sweep
from wamhand_warp.sweep.executors import ChunkFailed, ProcessExecutor, SerialExecutor
from wamhand_warp.sweep import SweepSpec

sys.path.insert(0, str(Path(__file__).parent))
import _fake_chunks  # noqa: E402  (importable by name in spawned workers)


def _spec(**kw):
    return SweepSpec.from_cli(["object_mass=[0.2,0.3,0.5]", "friction=grid(0.3,1.0,4)"], **kw)


def _table(path):
    return pq.read_table(sweep.results_path(path))


def test_replicates_give_each_point_k_rows_with_their_own_seeds():
    """Make K rows per point: ids point*K + r, replicate 0 keeps the seed of a sweep without replicates."""
    one, three = sweep.variants(_spec()), sweep.variants(_spec(replicates=3))
    assert len(three) == 3 * len(one) == _spec(replicates=3).variant_count
    assert [v["id"] for v in three] == list(range(36))
    for v in three:
        assert v["point"] == v["id"] // 3 and v["replicate"] == v["id"] % 3
        assert v["params"] == one[v["point"]]["params"]
    assert [v["seed"] for v in three if v["replicate"] == 0] == [v["seed"] for v in one]
    assert len({v["seed"] for v in three}) == 36
    # matched: replicate r carries the same nuisance seeds at every point, distinct between replicates
    by_rep = {r: {str(v["nuisance"]) for v in three if v["replicate"] == r} for r in range(3)}
    assert all(len(s) == 1 for s in by_rep.values()) and len(set.union(*by_rep.values())) == 3
    assert _spec().hash() != _spec(replicates=3).hash()
    assert SweepSpec.loads(_spec(replicates=3).dumps_toml()) == _spec(replicates=3)
    assert "replicates" not in _spec().to_dict()
    assert _spec(replicates=3).to_dict()["vary"] == ["noise", "person", "handover"]  # written: sweeps of unmatched replicates hash apart


def test_variant_count_is_known_without_making_the_variants():
    """Count a billion-point grid without allocating it (the size limit is checked first)."""
    spec = SweepSpec.from_cli(["friction=grid(0.1,1,1000000000)", "object_mass=[0.2,0.3]"], replicates=2)
    assert spec.point_count == 2_000_000_000 and spec.variant_count == 4_000_000_000


def test_the_noise_seed_keys_the_sensor_noise_and_the_person_seed_the_pushes(monkeypatch):
    """Key each world's noise by its replicate's noise seed (0, a lone run's, at replicate 0), not by
    its id or point; give it its replicate's person seed; write both as the row's seed.* columns."""
    from wamhand_warp.tasks.case_study import variants
    from wamhand_warp.tasks.case_study.sweep_chunks import CaseStudyChunks
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    seen = {}

    class FakeCase:
        def run(self, **kwargs):
            return {"summary": {"worlds": [{"world": i, "held": True, "diverged": False} for i in range(len(seen["keys"]))]}}

    def fake_batch(base, cfgs, keys=None):
        seen["keys"], seen["push"] = keys, [c.scenario.push.seed for c in cfgs]
        return FakeCase()

    monkeypatch.setattr(variants, "batch_of_variants", fake_batch)
    chunk = sweep.variants(_spec(replicates=2))[:4]  # points 0, 1 x replicates 0, 1
    rows = CaseStudyChunks(ExperimentCfg(), len(chunk))(chunk)
    drawn = chunk[1]["nuisance"]
    assert seen["keys"] == [0, drawn["noise"], 0, drawn["noise"]] and drawn["noise"] > 0
    assert seen["push"] == [ExperimentCfg().scenario.push.seed, drawn["person"]] * 2
    assert [r["seed"] for r in rows] == [{"noise": k, "person": p, "handover": h} for k, p, h
                                         in zip(seen["keys"], seen["push"], [0, drawn["handover"]] * 2)]  # fmt: skip
    only_noise = sweep.variants(_spec(replicates=2, vary="noise"))[1]["nuisance"]
    assert only_noise == {"noise": drawn["noise"], "person": None, "handover": None}


def test_schema_is_explicit_and_chunks_concatenate(tmp_path):
    """Type an all-null column float64 in every chunk, keep units and the spec hash in the metadata."""
    spec = _spec()
    sweep.run_sweep(spec, tmp_path, _fake_chunks.metrics, chunk_size=5)
    chunks = [pq.read_table(p) for p in sorted((tmp_path / "chunks").iterdir())]
    assert len({c.schema.remove_metadata() for c in chunks}) == 1
    table = pa.concat_tables(chunks)
    assert table.schema.field("table_contact_time_s").type == pa.float64()
    assert table.schema.field("carry_force_rms_error_n.thumb").type == pa.float64()
    assert table.schema.field("held").type == pa.bool_()
    assert table.schema.field("seed").type == pa.int64()
    assert table.schema.field("object_slip_m").metadata[b"unit"] == b"m"
    assert table.schema.field("param.object_mass").metadata[b"unit"] == b"kg"
    assert table.schema.field("table_contact_time_s").metadata[b"unit"] == b"s"
    res = _table(tmp_path)
    assert res.schema.metadata[b"wamhand.spec_hash"].decode() == spec.hash()
    assert json.loads(res.schema.metadata[b"wamhand.spec"]) == spec.to_dict()


def test_load_sweep_returns_the_table(tmp_path):
    """Load a finished sweep from Python; refuse an unfinished one with the resume command."""
    sweep.run_sweep(_spec(), tmp_path, _fake_chunks.metrics, chunk_size=5)
    t = wamhand_warp.load_sweep(tmp_path, as_pandas=False)
    assert isinstance(t, pa.Table) and t.num_rows == 12
    assert t.column("id").to_pylist() == list(range(12))
    (tmp_path / "results.parquet").unlink()
    with pytest.raises(ValueError, match=r"unfinished \(3/3 chunks\).*wamhand sweep --resume"):
        wamhand_warp.load_sweep(tmp_path)
    with pytest.raises(ValueError, match="holds no sweep results"):
        wamhand_warp.load_sweep(tmp_path / "nothing")


def test_nan_metrics_become_null(tmp_path):
    """Write a metric that is NaN as null: the table holds no NaN."""
    rows = sweep.run_sweep(_spec(), tmp_path, lambda ch: [{"x_error_max_m": float("nan"), "held": True} for _ in ch],
                           chunk_size=12)  # fmt: skip
    assert all(r["x_error_max_m"] is None for r in rows)
    assert _table(tmp_path).column("x_error_max_m").null_count == 12


def test_process_pool_table_equals_the_serial_one(tmp_path):
    """Run the chunks on 2 worker processes: same files, same table as in this process."""
    sweep.run_sweep(_spec(), tmp_path / "serial", _fake_chunks.metrics, chunk_size=5, executor=SerialExecutor())
    sweep.run_sweep(_spec(), tmp_path / "pool", _fake_chunks.metrics, chunk_size=5, executor=ProcessExecutor(2))
    assert _table(tmp_path / "pool").equals(_table(tmp_path / "serial"))
    assert sorted(p.name for p in (tmp_path / "pool" / "chunks").iterdir()) == ["chunk_00000.parquet", "chunk_00001.parquet", "chunk_00002.parquet"]


class _Stop(Exception):
    pass


class _CountingPool(ProcessExecutor):
    """A process pool that counts the chunks it draws from the driver (each one's variants made)."""

    drawn = 0

    def map(self, fn, items):
        def counted():
            for item in items:
                self.drawn += 1
                yield item

        return super().map(fn, counted())


def test_a_pool_sweep_of_a_million_variants_makes_only_the_chunks_in_flight(tmp_path):
    """Draw chunks lazily: after each finished chunk the pool has made at most in_flight(2) = 4 more
    than it finished (not the 10^5 chunks of the spec); the chunks it wrote equal the serial ones."""
    from wamhand_warp.sweep.executors import in_flight

    spec = SweepSpec.from_cli(["friction=grid(0.3,1.0,1000)", "object_mass=grid(0.2,0.5,1000)"])
    assert spec.variant_count == 1_000_000 and in_flight(2) == 4
    pool, seen = _CountingPool(2), []

    def progress(k, n, ran):
        seen.append((len(seen) + 1, pool.drawn))
        if len(seen) == 8:
            raise _Stop

    with pytest.raises(_Stop):
        sweep.run_sweep(spec, tmp_path / "pool", _fake_chunks.metrics, chunk_size=10, executor=pool, progress=progress)
    assert len(seen) == 8 and all(drawn <= done + 4 for done, drawn in seen), seen
    assert pool.drawn <= 12
    written = sorted(p.name for p in (tmp_path / "pool" / "chunks").glob("chunk_*.parquet"))
    assert len(written) == 8 and all(int(name[6:11]) < 12 for name in written)
    serial = []

    def stop_serial(k, n, ran):
        serial.append(k)
        if len(serial) == 12:
            raise _Stop

    with pytest.raises(_Stop):
        sweep.run_sweep(spec, tmp_path / "serial", _fake_chunks.metrics, chunk_size=10, progress=stop_serial)
    for name in written:
        assert pq.read_table(tmp_path / "pool" / "chunks" / name).equals(pq.read_table(tmp_path / "serial" / "chunks" / name))


def test_a_raising_chunk_names_its_variants(tmp_path):
    """Surface a worker's exception with the chunk and the variant ids; keep the finished chunks."""
    with pytest.raises(ChunkFailed, match=r"chunk 1 \(variants 5-9\) failed: RuntimeError: the engine blew up"):
        sweep.run_sweep(_spec(), tmp_path, _fake_chunks.fail_on_variant_7, chunk_size=5, executor=ProcessExecutor(2))
    with pytest.raises(ChunkFailed, match=r"chunk 1 \(variants 5-9\)"):
        sweep.run_sweep(_spec(), tmp_path / "s", _fake_chunks.fail_on_variant_7, chunk_size=5)
    assert (tmp_path / "s" / "chunks" / "chunk_00000.parquet").exists()


def test_a_dead_worker_process_is_retried(tmp_path):
    """Rerun the chunks of a worker process that died (os._exit); the table is complete and right."""
    marker = tmp_path / "died"
    rows = sweep.run_sweep(_spec(), tmp_path / "s", _fake_chunks.DieOnce(marker), chunk_size=4,
                           executor=ProcessExecutor(2))  # fmt: skip
    assert marker.exists()
    sweep.run_sweep(_spec(), tmp_path / "ref", _fake_chunks.metrics, chunk_size=4)
    assert _table(tmp_path / "s").equals(_table(tmp_path / "ref"))
    assert [r["id"] for r in rows] == list(range(12))


def test_ray_local_uses_both_workers_retries_a_killed_one_and_equals_serial(tmp_path):
    """``--ray local`` with two CPUs (a Ray instance on this machine only): the chunks run on both
    workers, the table equals the serial one, a worker SIGKILLed mid-chunk is retried (same table),
    and a chunk that raises names its variants."""
    ray = pytest.importorskip("ray")
    from ray import cloudpickle

    from wamhand_warp.sweep.executors import RayExecutor

    cloudpickle.register_pickle_by_value(_fake_chunks)
    ex = RayExecutor("local", num_cpus=2, max_retries=2)
    try:
        ex.connect()
        assert ray.cluster_resources().get("CPU") == 2
        # a worker (Ray puts the driver's folder first on its path: from the repo root, the source tree)
        # imports the package with kernels/ and cli/ of that same tree, and no bare kernels / cli module
        got = ray.get(ray.remote(_fake_chunks.worker_imports).remote())
        pkg = Path(got["package"]).resolve().parent
        for name in ("kernels", "cli"):
            assert Path(got[name]).resolve().parent.parent in (pkg, pkg.parent), got  # installed / source tree
        assert pkg in (Path(wamhand_warp.__file__).resolve().parent, Path(got["cwd"]).resolve() / "wamhand_warp"), got
        assert got["bare"] == []
        sweep.run_sweep(_spec(), tmp_path / "serial", _fake_chunks.metrics, chunk_size=4)
        pids = tmp_path / "pids"
        sweep.run_sweep(_spec(), tmp_path / "ray", _fake_chunks.BothWorkers(pids), chunk_size=4, executor=ex)
        assert len(list(pids.iterdir())) == 2  # two worker processes ran chunks
        assert _table(tmp_path / "ray").equals(_table(tmp_path / "serial"))
        marker = tmp_path / "killed"
        sweep.run_sweep(_spec(), tmp_path / "ray2", _fake_chunks.KilledOnce(marker), chunk_size=4, executor=ex)
        assert marker.exists()
        assert _table(tmp_path / "ray2").equals(_table(tmp_path / "serial"))
        with pytest.raises(ChunkFailed, match=r"variants 4-7\) failed: RuntimeError: the engine blew up"):
            sweep.run_sweep(_spec(), tmp_path / "ray3", _fake_chunks.fail_on_variant_7, chunk_size=4, executor=ex)
        # chunks drawn lazily: at most in_flight(2 CPUs) = 4 handed out and not finished, of 10^6
        drawn = []

        def lazy():
            for k in range(10**6):
                drawn.append(k)
                yield k, [{"id": k, "seed": k, "params": {"object_mass": 0.2 + k * 1e-3, "friction": 0.5}}]

        results = ex.map(_fake_chunks.metrics, lazy())
        for done in range(1, 7):
            k, metrics = next(results)
            assert metrics == _fake_chunks.metrics([{"id": k, "seed": k, "params": {"object_mass": 0.2 + k * 1e-3, "friction": 0.5}}])
            assert len(drawn) <= done + 4, (done, len(drawn))
        results.close()
    finally:
        cloudpickle.unregister_pickle_by_value(_fake_chunks)
        ex.shutdown()
    np.testing.assert_equal(len(list((tmp_path / "ray" / "chunks").iterdir())), 3)


def test_ray_address_forms_are_checked_before_any_work():
    """A malformed address raises at once; a closed port of this machine fails the TCP probe in
    connect() (without ray.init's long retries); both are one-line ValueErrors naming the address."""
    pytest.importorskip("ray")
    from wamhand_warp.sweep.executors import RayExecutor, _split_host_port

    assert _split_host_port("ray://10.0.0.1:10001") == ("10.0.0.1", 10001)
    assert _split_host_port("head.example:6379") == ("head.example", 6379)
    assert _split_host_port("[::1]:6379") == ("::1", 6379)
    for bad in ("bogus://x", "host-without-port", "h:0", "h:70000", "ray://", "http://h:1"):
        with pytest.raises(ValueError, match="ray: expected local, auto, HOST:PORT") as err:
            RayExecutor(bad)
        assert repr(bad) in str(err.value) and "\n" not in str(err.value)
    import socket

    with socket.socket() as s:  # a port of this machine that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ValueError, match=rf"ray: cannot reach 127\.0\.0\.1:{port}: "):
        RayExecutor(f"127.0.0.1:{port}", connect_timeout_s=2.0).connect()


@pytest.mark.slow
def test_cli_sweep_ray_local_from_the_repo_root_equals_serial(tmp_path):
    """``wamhand sweep ... --ray local --jobs 2`` started in the repo root (where the source tree
    shadows an installed copy, and Ray workers start in the driver's folder): the same results table
    as the serial sweep. (Slow: two sweeps of real physics, 2 variants x 0.02 s, and a Ray start.)"""
    pytest.importorskip("ray")
    import subprocess

    repo = Path(__file__).resolve().parents[2]
    args = ["-m", "wamhand_warp", "sweep", "--param", "object_mass=[0.3,0.4]", "--duration", "0.02", "--chunk-size", "1"]
    for name, extra in (("serial", []), ("ray", ["--ray", "local", "--jobs", "2"])):
        res = subprocess.run([sys.executable, *args, *extra, "--out", str(tmp_path / name)], cwd=repo,
                             capture_output=True, text=True, timeout=900)  # fmt: skip
        assert res.returncode == 0, res.stderr[-3000:]
    assert _table(tmp_path / "ray").equals(_table(tmp_path / "serial"))
    assert _table(tmp_path / "ray").num_rows == 2


@pytest.mark.parametrize("address", ["bogus://x", "auto"])
def test_ray_bad_or_unreachable_address_is_one_line_and_no_folder(tmp_path, address):
    """``wamhand sweep --ray bogus://x`` and ``--ray auto`` with no cluster on this machine: exit 2, one
    line on stderr naming the address problem, no sweep folder."""
    pytest.importorskip("ray")
    if address == "auto":
        from ray._private.services import find_gcs_addresses

        if find_gcs_addresses():
            pytest.skip("a Ray cluster is running on this machine: --ray auto would join it")
    import os
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["RAY_TMPDIR"] = str(tmp_path / "raytmp")  # no ray_current_cluster of another session
    out = tmp_path / "sweep"
    res = subprocess.run([sys.executable, "-m", "wamhand_warp", "sweep", "--param", "object_mass=[0.3]",
                          "--duration", "0.01", "--ray", address, "--out", str(out)],
                         capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ray: "), res.stderr
    assert ("auto" in lines[0]) if address == "auto" else (address in lines[0])
    assert not out.exists()


def test_load_sweep_as_pandas_keeps_units_and_hash(tmp_path):
    """Return a DataFrame when pandas is installed, with the units and spec hash in its attrs."""
    pytest.importorskip("pandas")
    sweep.run_sweep(_spec(), tmp_path, _fake_chunks.metrics, chunk_size=5)
    df = wamhand_warp.load_sweep(tmp_path)
    assert list(df["id"]) == list(range(12))
    assert df.attrs["units"]["object_slip_m"] == "m" and df.attrs["spec_hash"] == _spec().hash()
    assert df["table_contact_time_s"].isna().all()
