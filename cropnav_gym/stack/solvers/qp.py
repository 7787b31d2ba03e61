"""The box-constrained QP both compiled solvers take their steps from.

``min ½ dᵀ H d + gᵀ d  s.t.  lower ≤ d ≤ upper`` by a primal active-set method from ``d = 0``,
with a Cholesky factorisation of the free variables' block each iteration, in place in work
space the caller owns (no allocation per call). It needs ``lower ≤ 0 ≤ upper`` (the step of a
point inside the box) and H positive definite on every free set it meets, and it says when H
is not, so that the caller can switch to another Hessian.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["ACTIVE_TOL", "box_qp"]

ACTIVE_TOL = 1.0e-12  # [the variable's unit] a variable this close to its bound is at it


@numba.njit(cache=True, nogil=True, error_model="numpy", fastmath={"reassoc", "contract"})
def box_qp(
    hess: np.ndarray,
    grad: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iter: int,
    step: np.ndarray,
    side: np.ndarray,
    chol: np.ndarray,
    rhs: np.ndarray,
    free: np.ndarray,
) -> int:
    """``step = argmin ½ dᵀ H d + gᵀ d, lower <= d <= upper`` (with ``lower <= 0 <= upper``) by a
    primal active-set method from d = 0; the number of iterations used, -1 past ``max_iter``,
    -2 if H is not positive definite on a free set it meets.

    ``side`` marks each variable free (0), at its lower (-1) or upper (+1) bound: it is the
    working set the method starts from (variables pinned at a bound where the gradient pushes
    out of the box) and ends with. ``chol``, ``rhs`` and ``free`` are work space.
    """
    size = grad.shape[0]
    for i in range(size):
        step[i] = 0.0
        side[i] = 0
        if upper[i] <= ACTIVE_TOL and grad[i] < 0.0:
            side[i] = 1
        elif lower[i] >= -ACTIVE_TOL and grad[i] > 0.0:
            side[i] = -1
    for iteration in range(max_iter):
        count = 0
        for i in range(size):
            if side[i] == 0:
                free[count] = i
                count += 1
        # the Newton step on the free variables: H_FF p = −(H d + g)_F
        for a in range(count):
            i = free[a]
            value = grad[i]
            for k in range(size):
                value += hess[i, k] * step[k]
            rhs[a] = -value
            for b in range(a + 1):
                chol[a, b] = hess[i, free[b]]
        for a in range(count):  # Cholesky, in place in the lower triangle
            for b in range(a + 1):
                value = chol[a, b]
                for k in range(b):
                    value -= chol[a, k] * chol[b, k]
                if a == b:
                    if value <= 0.0:
                        return -2  # not positive definite on the free variables
                    chol[a, a] = math.sqrt(value)
                else:
                    chol[a, b] = value / chol[b, b]
        for a in range(count):
            value = rhs[a]
            for k in range(a):
                value -= chol[a, k] * rhs[k]
            rhs[a] = value / chol[a, a]
        for a in range(count - 1, -1, -1):
            value = rhs[a]
            for k in range(a + 1, count):
                value -= chol[k, a] * rhs[k]
            rhs[a] = value / chol[a, a]
        # the longest fraction of it that stays in the box, and which bound stops it
        alpha, blocking, blocking_side = 1.0, -1, 0
        for a in range(count):
            i, p = free[a], rhs[a]
            if p < 0.0 and step[i] + alpha * p < lower[i]:
                alpha, blocking, blocking_side = (lower[i] - step[i]) / p, i, -1
            elif p > 0.0 and step[i] + alpha * p > upper[i]:
                alpha, blocking, blocking_side = (upper[i] - step[i]) / p, i, 1
        alpha = max(alpha, 0.0)
        for a in range(count):
            step[free[a]] += alpha * rhs[a]
        if blocking >= 0:
            side[blocking] = blocking_side
            step[blocking] = lower[blocking] if blocking_side < 0 else upper[blocking]
            continue
        # at the minimiser on this working set: release the bound whose multiplier is most
        # negative, or stop (every bound held pushes outwards)
        worst, release = -1.0e-12, -1
        for i in range(size):
            if side[i] == 0:
                continue
            value = grad[i]
            for k in range(size):
                value += hess[i, k] * step[k]
            multiplier = value if side[i] < 0 else -value
            if multiplier < worst:
                worst, release = multiplier, i
        if release < 0:
            return iteration + 1
        side[release] = 0
    return -1
