"""Warp kernels and ``@wp.func`` helpers, one module per block of the paper.

Installed as ``wamhand_warp.kernels``; import it only under that name.
"""
