"""One Newton step on a box, and the constants of the line search that follows it.

Both compiled solvers iterate the same way: a step from :func:`newton_step` (the box QP on the
exact Hessian, on the Gauss–Newton one where the exact one is indefinite), then Armijo
backtracking on the true cost (:data:`ARMIJO`, at most :data:`BACKTRACKS` halvings), and they
stop when the step's predicted decrease is below the cost's rounding (:data:`RESOLUTION`).
"""

from __future__ import annotations

import numba
import numpy as np

from cropnav_gym.stack.solvers.qp import box_qp

__all__ = ["ARMIJO", "BACKTRACKS", "RESOLUTION", "newton_step"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

ARMIJO = 1.0e-4  # [-] sufficient-decrease fraction of the line search
BACKTRACKS = 30  # [-] halvings of the step before the line search gives up
# [-] a predicted decrease below this fraction of the cost cannot be told from rounding (the
# cost is a sum of ≈ 100 terms, each good to ≈ 1e-16 of itself)
RESOLUTION = 1.0e-13


@_jit
def newton_step(
    exact: np.ndarray,
    gauss_newton: np.ndarray,
    grad: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    qp_max_iter: int,
    step: np.ndarray,
    side: np.ndarray,
    chol: np.ndarray,
    rhs: np.ndarray,
    free: np.ndarray,
) -> tuple[int, bool, float]:
    """One SQP iteration's step: :func:`box_qp` on the exact Hessian, or on the Gauss–Newton
    one where the exact one is indefinite. Returns the active-set steps used (< 0: the QP
    failed), whether it fell back to Gauss–Newton, and the slope ``gᵀ·step``."""
    used = box_qp(exact, grad, lower, upper, qp_max_iter, step, side, chol, rhs, free)
    fell_back = used == -2
    if fell_back:
        used = box_qp(gauss_newton, grad, lower, upper, qp_max_iter, step, side, chol, rhs, free)
    slope = 0.0
    for i in range(grad.shape[0]):
        slope += grad[i] * step[i]
    return used, fell_back, slope
