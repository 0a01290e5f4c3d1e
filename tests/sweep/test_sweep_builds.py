"""The build count printed before a sweep: by code per distinct per-build combination, equal to the
count variant by variant (the task's own build keys), and without a key per variant on big sweeps."""

import dataclasses

import pytest

from wamhand_warp import sweep as sw
from wamhand_warp import config
from wamhand_warp.sweep import builds
from wamhand_warp.sweep.runner import Chunks
from wamhand_warp.tasks.case_study import sweep_chunks as case
from wamhand_warp.tasks.case_study.cfg import ExperimentCfg


def _base(randomize=False):
    base = dataclasses.replace(ExperimentCfg(), sim=dataclasses.replace(ExperimentCfg().sim, solver="mujoco_c"))
    # randomized variants: each draws its own per-world values from its seed (never a build key's)
    return config.apply_overrides(base, ["scenario.randomize.enabled=true"]) if randomize else base


def _key_of(base, calls):
    def key_of(v):
        calls.append(v["id"])
        return case.build_key(base, case.variant_cfgs(base, [v])[0])

    return key_of


@pytest.mark.parametrize("params, kw, size", [
    (["controller.h_comp_mode=[static,full]", "scene.friction=[0.6,0.9,1.2]"], {}, 4),  # per-build outer
    (["scene.friction=[0.6,0.9,1.2]", "controller.h_comp_mode=[static,full]"], {"replicates": 2}, 5),  # inner, replicates
    (["controller.grasp.friction_coefficient=[0.4,0.6,0.8]", "scene.friction=grid(0.3,1.0,4)", "controller.h_comp_mode=[static,full]"], {}, 7),
    (["sim.iterations=[20,40,60]", "scene.friction=[0.6,0.9]"], {}, 3),  # sim.* is not in a build key: 1 per chunk
    (["controller.h_comp_mode=[static,full]", "scene.friction=uniform(0.3,1.0)"], {"mode": "random", "samples": 23}, 4),
    (["controller.grasp.friction_coefficient=uniform(0.3,1.0)", "scene.friction=uniform(0.3,1.0)"], {"mode": "random", "samples": 9}, 2),
])  # fmt: skip
@pytest.mark.parametrize("randomize", [False, True])
def test_the_count_by_code_equals_the_count_variant_by_variant(params, kw, size, randomize):
    """The coded count (lazy Chunks of a spec) equals the count of the task's keys of every variant."""
    base = _base(randomize)
    spec = sw.SweepSpec.from_cli(params, **kw)
    chunks = Chunks(sw.variants(spec), size)
    by_variant = case.count_builds(base, [list(c) for c in chunks])  # plain lists: every variant's key
    expect = sum(len({case.build_key(base, c) for c in case.variant_cfgs(base, list(ch))}) for ch in chunks)
    assert by_variant == expect
    assert case.count_builds(base, chunks) == expect


def test_a_million_variant_grid_computes_one_key_per_per_build_combination():
    """10^6 variants, a 2-valued per-build axis outside a 500 x 1000 per-world grid, chunks of 300:
    2 keys computed (not 10^6); the count is exact (chunks straddling the switch make 2 builds)."""
    base = _base()
    spec = sw.SweepSpec.from_cli(["controller.h_comp_mode=[static,full]", "scene.friction=grid(0.3,1.0,500)",
                                  "scene.object_mass=grid(0.2,0.5,1000)"])  # fmt: skip
    assert spec.variant_count == 1_000_000
    calls = []
    got = builds.count_per_chunk(Chunks(sw.variants(spec), 300), _key_of(base, calls))
    assert len(calls) == 2
    chunks = -(-1_000_000 // 300)  # 3334 chunks; the switch at variant 500000 falls inside chunk 1666
    assert 500_000 % 300 != 0 and got == chunks + 1


def test_many_drawn_per_build_values_count_each_as_a_build_without_keys():
    """Drawn points of a continuous per-build parameter beyond EXACT_CODES: no key computed, each
    distinct value a build of its chunk (every variant its own build here)."""
    spec = sw.SweepSpec.from_cli(["controller.grasp.friction_coefficient=uniform(0.3,1.0)"], mode="random", samples=builds.EXACT_CODES + 1000,
                                 replicates=2)  # fmt: skip
    calls = []
    got = builds.count_per_chunk(Chunks(sw.variants(spec), 64), _key_of(_base(), calls))
    assert calls == [] and got == spec.samples  # the two replicates of a point share its build
