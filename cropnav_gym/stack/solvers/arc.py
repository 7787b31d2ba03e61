"""The sinc terms of Eq. (1)'s arc step and their derivatives, as compiled code inlines them.

The arc step moves the position by the chord ``v·dt·sinc(h)·e^{j·(θ + h)}`` (``h`` half the
heading change, ``sinc(a) = sin(a)/a``). Both compiled solvers differentiate it twice in closed
form: :func:`sinc_pair` and :func:`sinc_second` give sinc's value and derivatives, with the
series near 0 that :mod:`cropnav_gym.stack.model` uses, and :func:`project` the real part of a
complex product that their second-order terms are made of.
"""

from __future__ import annotations

import math

import numba

__all__ = ["SINC_SERIES", "project", "sinc_pair", "sinc_second"]

_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

SINC_SERIES = 1.0e-4  # [-] the model's threshold for sinc's series (stack/model.py)


@_inline
def sinc_pair(a: float) -> tuple[float, float]:
    """``sin(a)/a`` and its derivative, with their series near 0 (as in stack/model.py)."""
    if abs(a) < SINC_SERIES:
        return 1.0 - a * a / 6.0, -a / 3.0
    s, c = math.sin(a), math.cos(a)
    return s / a, (a * c - s) / (a * a)


@_inline
def sinc_second(a: float) -> float:
    """``d²/da² sin(a)/a``, with its series near 0."""
    if abs(a) < SINC_SERIES:
        return -1.0 / 3.0 + a * a / 10.0
    s, c = math.sin(a), math.cos(a)
    return (2.0 * s - 2.0 * a * c - a * a * s) / (a * a * a)


@_inline
def project(lam_x: float, lam_y: float, cm: float, sm: float, p: float, q: float) -> float:
    """``Re(conj(Λ)·(p + jq)·e^{j·mid})`` with ``e^{j·mid} = cm + j·sm``."""
    return lam_x * (p * cm - q * sm) + lam_y * (p * sm + q * cm)
