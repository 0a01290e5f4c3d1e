"""Argument checks shared by the runtime classes (raised before any launch)."""

from __future__ import annotations



def check_array(name: str, arr, shape: tuple[int, ...], dtype, device=None) -> None:
    """Raise TypeError for a non-array or a wrong dtype, ValueError for a wrong shape (or, when
    ``device`` is given, another device), naming ``name``."""
    import warp as wp  # here, not at module level: config classes import this module and stay light

    if not isinstance(arr, wp.array):
        raise TypeError(f"{name}: expected a wp.array, got {type(arr).__name__}")
    if arr.dtype != dtype:
        want, got = wp.types.type_repr(dtype), wp.types.type_repr(arr.dtype)
        raise TypeError(f"{name}: expected dtype {want}, got {got}")
    if tuple(arr.shape) != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {tuple(arr.shape)}")
    if device is not None and arr.device != device:
        raise ValueError(f"{name}: expected device {device}, got {arr.device}")
