"""wamhand-warp: batched simulation of a Barrett WAM + BH8-280 running the Muscio-Pierri-Trinkle controller.

Importing this package is cheap: Warp and Newton load only when a component that needs them is used.
"""

__version__ = "0.1.0"


def load_sweep(out_dir, *, as_pandas: bool | None = None):
    """The results table of a sweep folder (pandas if installed, else pyarrow); see
    :func:`wamhand_warp.sweep.load_sweep`."""
    from wamhand_warp.sweep import load_sweep as _load

    return _load(out_dir, as_pandas=as_pandas)


__all__ = ["__version__", "load_sweep"]
