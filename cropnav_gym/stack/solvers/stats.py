"""The compiled solvers' return codes and their statistics in the shape of casadi's.

A compiled solver returns an index into :data:`STATUS`; :func:`solve_stats` turns it and the
solve's counts into the dictionary a casadi solver's ``stats()`` gives, so that the solver
policy (:mod:`~cropnav_gym.stack.solvers.fallback`) reads both alike.
"""

from __future__ import annotations

__all__ = ["STATUS", "solve_stats"]

#: The kernel's return codes, by name (the solver statistics' ``return_status``).
STATUS = ("converged", "max_iter", "line_search", "qp_max_iter", "not_finite")


def solve_stats(
    code: int, iterations: float, qp_iterations: float, gauss_newton: float, cost: float
) -> dict:
    """A compiled solver's statistics in the shape of casadi's: ``success``,
    ``return_status`` (:data:`STATUS`; "not run" before the first solve, ``code < 0``),
    ``iter_count``, ``qp_iter_count``, ``gauss_newton_count`` and ``cost``."""
    if code < 0:
        return {"success": False, "return_status": "not run"}
    return {
        "success": code == 0,
        "return_status": STATUS[code],
        "iter_count": int(iterations),
        "qp_iter_count": int(qp_iterations),
        "gauss_newton_count": int(gauss_newton),
        "cost": float(cost),
    }
