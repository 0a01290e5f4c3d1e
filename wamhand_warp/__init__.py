"""wamhand-warp: batched simulation of a Barrett WAM + BH8-280 running the Muscio-Pierri-Trinkle controller.

Importing this package is cheap: Warp and Newton load only when a component that needs them is used.
"""

from pathlib import Path as _Path

from wamhand_warp.version import __version__

# kernels/, cli/ and assets/ install as wamhand_warp.kernels / .cli / .assets (package-dir mapping). Where
# Python finds this source tree first (the repo root as working folder, Ray workers started there, a
# git worktree), the installed mapping is shadowed: the repo root then joins this package's search path
# so that those three folders resolve to the tree they sit in.
_SOURCE_ROOT = _Path(__file__).resolve().parent.parent
if (_SOURCE_ROOT / "pyproject.toml").is_file() and (_SOURCE_ROOT / "kernels" / "__init__.py").is_file():
    __path__.append(str(_SOURCE_ROOT))  # noqa: F821 (the package's own __path__)


def load_sweep(out_dir, *, as_pandas: bool | None = None):
    """The results table of a sweep folder (pandas if installed, else pyarrow); see
    :func:`wamhand_warp.sweep.runner.load_sweep`."""
    from wamhand_warp.sweep.runner import load_sweep as _load

    return _load(out_dir, as_pandas=as_pandas)


def open_run(path):
    """The summary, config and time series (xarray) of a run folder; see
    :func:`wamhand_warp.io.run_reader.open_run`."""
    from wamhand_warp.io.run_reader import open_run as _open

    return _open(path, load_config=_load_case_study_config)


def _load_case_study_config(path):
    """The case study's config from a ``config.toml`` (its classes import Warp: loaded on use)."""
    from wamhand_warp import config as cfgmod
    from wamhand_warp.tasks.case_study.cfg import ExperimentCfg

    return cfgmod.load_toml(ExperimentCfg, path)


def make_config(task: str = "case_study", overrides=None, *, config_file=None):
    """A task's validated config (defaults, then ``config_file``, then ``overrides`` ``{"dotted.key":
    value}``); see :func:`wamhand_warp.api.make_config`."""
    from wamhand_warp.api import make_config as _make

    return _make(task, overrides, config_file=config_file)


def simulate(cfg, world_params=None, **kwargs):
    """Run a config in memory: ``.timeseries`` (xarray, as timeseries.h5), ``.summary`` (as summary.json);
    see :func:`wamhand_warp.api.simulate`."""
    from wamhand_warp.api import simulate as _simulate

    return _simulate(cfg, world_params, **kwargs)


def run(cfg, out, **kwargs):
    """Run a config into a run folder, as ``wamhand run`` writes it; see :func:`wamhand_warp.api.run`."""
    from wamhand_warp.api import run as _run

    return _run(cfg, out, **kwargs)


def _sweep_api(spec, out, **kwargs):
    """``wamhand_warp.sweep(spec, out, ...)``: run a sweep into a folder, as ``wamhand sweep``; see
    :func:`wamhand_warp.api.sweep` (``wamhand_warp.sweep`` is also the sweep layer's namespace)."""
    from wamhand_warp.api import sweep as _sweep

    return _sweep(spec, out, **kwargs)


def __getattr__(name: str):
    if name == "sweep":  # the callable sweep package (its __call__ is _sweep_api)
        import importlib

        return importlib.import_module("wamhand_warp.sweep")
    raise AttributeError(f"module 'wamhand_warp' has no attribute {name!r}")


__all__ = ["__version__", "load_sweep", "make_config", "open_run", "run", "simulate", "sweep"]
