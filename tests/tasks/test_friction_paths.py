"""The friction keys set at the build (``--set``) and per world (a sweep's batch) give the same run."""

import dataclasses

import numpy as np

from wamhand_warp.tasks.case_study.cfg import ExperimentCfg
from wamhand_warp.tasks.case_study.study import CaseStudy
from wamhand_warp.tasks.case_study.variants import batch_of_variants


def test_friction_built_or_per_world_gives_the_same_run_bit_for_bit():
    """Run 3 s at pad friction 0.5, link 0.6, table 1.1: built with those values, and as a one-world
    batch of a default build given them per world (noise key 0, a lone run's): every recorded series
    is equal bit for bit; the margin's contact model follows the pads' friction in both."""
    base = ExperimentCfg(duration=3.0)
    cfg = dataclasses.replace(base, scene=dataclasses.replace(base.scene, friction=0.5, link_friction=0.6, table_friction=1.1))
    built = CaseStudy(cfg)
    batch = batch_of_variants(base, [cfg], keys=[0])
    np.testing.assert_array_equal(built.margin.mu.numpy(), batch.margin.mu.numpy())
    np.testing.assert_array_equal(built.margin.mu_t.numpy(), batch.margin.mu_t.numpy())
    a, b = built.run(keep="all")["record"], batch.run(keep="all")["record"]
    assert set(a) == set(b)
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        if x.dtype.kind in "fc":
            np.testing.assert_array_equal(x, y, err_msg=key)
