"""The plain per-env script of ``wamhand bench --compare`` runs the control law it claims: from the
bench's grasp state it holds the palm and the object still and regulates the pads to 5 / 5 / 10 N."""

import mujoco
import numpy as np
import pytest

pytestmark = pytest.mark.skipif("not __import__('wamhand_warp.engines.mjbatch', fromlist=['x']).native_available()",
                                reason="mujoco_c's native library is not available")  # fmt: skip


def test_plain_script_holds_the_grasp_and_regulates_the_pad_forces():
    """2 s of the plain script: palm and object within 0.2 mm of the start, the pad forces of the
    last second within 12 % of 5 / 5 / 10 N (they start at 0.3-0.4 N), the wrist's load compensated."""
    from wamhand_warp.tools import bench_compare as C
    from wamhand_warp.tools.bench import _grasp_state

    eng, m, d0, tau = _grasp_state()
    c = eng.compiled
    state, warm, lay, gains, fingers = C.plain_setup(m, d0, c)
    env = C.PlainEnv(mujoco, m, state, warm, lay, gains, tau)
    assert np.all(env.pad_forces() < 1.0)
    palm0, obj0 = env.d.xpos[c.palm_body].copy(), env.d.xpos[c.obj_body].copy()
    forces = []
    for k in range(2000):
        env.step(gains, fingers)
        if k >= 1000 and k % 10 == 0:
            forces.append(env.pad_forces())
    eng.close()
    assert np.abs(env.d.xpos[c.palm_body] - palm0).max() < 2e-4
    assert np.abs(env.d.xpos[c.obj_body] - obj0).max() < 2e-4
    np.testing.assert_allclose(np.mean(forces, axis=0), C.F_DESIRED, rtol=0.12)
    np.testing.assert_allclose(env.wrist_wrench() - env.h_comp, 0.0, atol=0.2)
