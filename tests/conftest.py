"""Shared fixtures. Warp loads quietly; every test runs on the CPU (and on CUDA where there is one)."""

import sys

import pytest


def pytest_configure(config):
    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines


@pytest.fixture(scope="session", autouse=True)
def _no_bare_top_level_modules():
    """Fail the session if the kernels/ or cli/ folders were ever imported as top-level modules."""
    yield
    for name in ("kernels", "cli", "assets"):
        assert name not in sys.modules, f"'{name}' was imported as a top-level module; import wamhand_warp.{name}"


@pytest.fixture(autouse=True)
def _case_study_sweep_names():
    """Sweep names resolve through the case study's keys (the CLI and the API select a task the same way)."""
    from wamhand_warp.tasks.registry import use_task

    use_task("case_study")
    yield


@pytest.fixture(scope="session")
def _mujoco_log_file(tmp_path_factory):
    return tmp_path_factory.mktemp("mujoco_log") / "mujoco_log.txt"


@pytest.fixture(autouse=True)
def _mujoco_log_out_of_the_repo(_mujoco_log_file):
    """MuJoCo's warnings about the worlds tests blow up on purpose go to a session temp file, as a run
    keeps them in its folder (engines/mujoco_log.py), not to MUJOCO_LOG.TXT in the repo root."""
    from wamhand_warp.engines import mujoco_log

    mujoco_log.route(_mujoco_log_file)
    yield


def _devices():
    import warp as wp

    out = ["cpu"]
    if wp.is_cuda_available():
        out.append("cuda:0")
    return out


@pytest.fixture(params=_devices())
def device(request):
    return request.param
