"""numpy arrays in the shapes the extension takes, with errors that name trajectory and field."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._optinf import DataError


def rows(x: Any, trajectory: int, field: str, width: int) -> np.ndarray:
    """``x`` as a contiguous float64 ``(T, width)`` array (a ``(T,)`` array is one column when
    ``width`` is 1). Non-contiguous arrays are copied; a wrong dtype or shape raises
    ``DataError`` naming the trajectory and the field."""
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        raise DataError(
            f"trajectory {trajectory}: {field} has dtype {a.dtype}; expected numbers (bool, int or float)"
        )
    if a.ndim == 1 and width == 1:
        a = a.reshape(-1, 1)
    elif a.ndim == 1 or a.ndim != 2:
        raise DataError(
            f"trajectory {trajectory}: {field} has shape {a.shape}; expected (T, {width}), one row per step"
        )
    return np.ascontiguousarray(a, dtype=np.float64)


def vector(x: Any, trajectory: int, field: str) -> np.ndarray:
    """``x`` as a contiguous float64 ``(T,)`` array."""
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        raise DataError(f"trajectory {trajectory}: {field} has dtype {a.dtype}; expected numbers")
    if a.ndim != 1:
        raise DataError(f"trajectory {trajectory}: {field} has shape {a.shape}; expected (T,), one per step")
    return np.ascontiguousarray(a, dtype=np.float64)


def observation(x: Any) -> list:
    """An observation (array, list, number) as a flat list of floats."""
    return [float(v) for v in np.asarray(x, dtype=np.float64).reshape(-1)]
