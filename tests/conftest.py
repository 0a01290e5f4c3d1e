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


def _devices():
    import warp as wp

    out = ["cpu"]
    if wp.is_cuda_available():
        out.append("cuda:0")
    return out


@pytest.fixture(params=_devices())
def device(request):
    return request.param
