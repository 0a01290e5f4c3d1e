"""wamhand-warp: batched simulation of a Barrett WAM + BH8-280 running the Muscio-Pierri-Trinkle controller.

Importing this package is cheap: Warp and Newton load only when a component that needs them is used.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
