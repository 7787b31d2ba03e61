"""Checks an action as every CropNav env's ``step`` does before it clips or reads it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def real_action(action: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``action`` as a numpy array of finite real numbers, the check every CropNav env's
    ``step`` makes before it clips or reads an action.

    Args:
        action: The action as given to ``step``.
        shape: The shape it must have; None for any.

    Returns:
        ``np.asarray(action)``, of an integer or float dtype.

    Raises:
        ValueError: If it is not numeric, has a complex, bool, string or object dtype, has
            another shape than ``shape``, or holds NaN or inf.
    """
    try:
        value = np.asarray(action)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action: expected an array of real numbers, got {action!r}") from error
    if value.dtype.kind not in "iuf":
        raise ValueError(
            f"action: must be real numbers (an integer or float dtype), got dtype {value.dtype}"
        )
    if shape is not None and value.shape != shape:
        raise ValueError(f"action: expected shape {shape}, got {value.shape}")
    if value.dtype.itemsize > 8:
        # extended precision holds finite values that a Python float cannot
        finite = bool(np.isfinite(value).all())
    else:
        # on one or two values, Python's check is several times cheaper than numpy's
        finite = all(map(math.isfinite, value.ravel().tolist()))
    if not finite:
        raise ValueError(f"action: must be finite, got {value.tolist()}")
    return value
