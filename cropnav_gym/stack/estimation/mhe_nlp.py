"""Eq. (2) as an NLP: its vectors, the kernels that fill and check them, its casadi form.

The problem is built once in SX, in the window-local frame (positions minus the window start,
for conditioning), with the cost scaled by ``gnss_std_min²/2`` so that the tolerances read in
metres and radians (the same minimiser). Its parameter vector ``p`` holds, in this order
(:func:`parameter_slices`): the readings z_x, z_y, z_θ and their weights w_gnss, w_compass
(N + 1 each), the inputs v, ω and the intervals dt (N each), the arrival targets x̃_k, m̃ and
their weights w_x, w_m (3 each). :func:`fill_problem` writes it and the warm start for a
window; :func:`feasible` checks a solution against the bounds and the dynamics, whichever
solver gave it. The MHE's own solver (:mod:`~cropnav_gym.stack.estimation.mhe_newton`) reads
the same vectors as the single-shooting problem.

Two transcriptions (:func:`build_nlp`):

- ``"single"``: the decision variables are ``x_k`` and ``m = (μ, ν, Δθ)``, and
  ``x_{k+1..k+N}`` are the dynamics ``x_{i+1} = f(x_i, u_i)`` substituted (single shooting):
  a 6-variable box QP per SQP iteration.
- ``"multiple"``: every ``x_i`` is a variable and the dynamics are equalities ``g = 0``
  (36 variables and 30 equalities at N = 10): the same minimiser.

Its solvers: casadi's ``sqpmethod`` over ``qrqp`` with the exact Hessian (:func:`sqp_solver`)
and IPOPT, silent and capped in iterations and wall time (:func:`ipopt_solver`).
"""

from __future__ import annotations

import math

import casadi as ca
import numba
import numpy as np

from cropnav_gym.stack.model import KinodynamicModel

__all__ = [
    "BOUND_TOL",
    "DYNAMICS_TOL",
    "build_nlp",
    "feasible",
    "fill_problem",
    "ipopt_solver",
    "parameter_slices",
    "sqp_solver",
]

BOUND_TOL = 1.0e-6  # [-, rad] a solution outside its bounds by more than this has failed
DYNAMICS_TOL = 1.0e-5  # [m, rad] largest accepted violation of x_{i+1} = f(x_i, u_i)


def parameter_slices(horizon: int) -> dict[str, slice]:
    """Where each part of the parameter vector ``p`` lies, by name, for horizon N.

    Args:
        horizon: N, the intervals of the window.

    Returns:
        The slices of z_x, z_y, z_θ, w_gnss, w_compass, v, ω, dt, x̃_k, m̃, w_x and w_m; the
        last one's stop is the length of ``p``.
    """
    n = horizon
    slices: dict[str, slice] = {}
    offset = 0
    for name, size in (
        ("zx", n + 1),
        ("zy", n + 1),
        ("zth", n + 1),
        ("w_gnss", n + 1),
        ("w_compass", n + 1),
        ("v", n),
        ("omega", n),
        ("dt", n),
        ("x_arrival", 3),
        ("m_arrival", 3),
        ("w_x", 3),
        ("w_m", 3),
    ):
        slices[name] = slice(offset, offset + size)
        offset += size
    return slices


def build_nlp(
    model: KinodynamicModel, horizon: int, transcription: str, gnss_std_min: float
) -> tuple[dict[str, ca.SX], ca.Function]:
    """Eq. (2) as a casadi NLP in the window-local frame (positions minus the window start).

    With ``transcription="single"`` the decision variables are ``x_k`` and ``m`` and the
    later states are the dynamics constraint ``x_{i+1} = f(x_i, u_i)`` substituted; with
    ``"multiple"`` every ``x_i`` is a variable and the constraint is an equality ``g = 0``.

    Args:
        model: The kinodynamic model of Eq. (1).
        horizon: N, the intervals of the window.
        transcription: ``"single"`` or ``"multiple"``.
        gnss_std_min: [m] the GNSS std floor, which scales the cost.

    Returns:
        The ``{"x", "p", "f", "g"}`` problem, and the function ``(w, p) -> states`` that
        gives the (3, N + 1) window states of a decision vector.
    """
    n = horizon
    s = parameter_slices(n)
    m = ca.SX.sym("m", 3)
    p = ca.SX.sym("p", s["w_m"].stop)
    v, omega, dt = p[s["v"]], p[s["omega"]], p[s["dt"]]

    def step(x: ca.SX, i: int) -> ca.SX:
        return model.discrete(x, ca.vertcat(v[i], omega[i]), m[0], m[1], dt[i])

    if transcription == "multiple":
        states = ca.SX.sym("X", 3, n + 1)
        w = ca.vertcat(ca.vec(states), m)
        g = ca.vertcat(*[states[:, i + 1] - step(states[:, i], i) for i in range(n)])
    else:
        first = ca.SX.sym("x_k", 3)
        columns = [first]
        for i in range(n):
            columns.append(step(columns[-1], i))
        states = ca.horzcat(*columns)
        w = ca.vertcat(first, m)
        g = ca.SX(0, 1)
    window = ca.Function("mhe_window", [w, p], [states], ["w", "p"], ["states"])
    cost = _cost(states, m, p, s, gnss_std_min)
    return {"x": w, "p": p, "f": cost, "g": g}, window


def _cost(states: ca.SX, m: ca.SX, p: ca.SX, s: dict[str, slice], gnss_std_min: float) -> ca.SX:
    """The objective of Eq. (2): arrival costs on ``x_k`` and ``m`` plus weighted residuals.

    Args:
        states: (3, N + 1) window states, window-local positions.
        m: ``(μ, ν, Δθ)``.
        p: The parameter vector.
        s: Its layout (:func:`parameter_slices`).
        gnss_std_min: [m] the GNSS std floor.

    Returns:
        The scalar cost, times ``gnss_std_min²/2`` (the same minimiser; the SQP's
        tolerances then read in metres and radians).
    """
    zx, zy, zth = p[s["zx"]], p[s["zy"]], p[s["zth"]]
    w_gnss, w_compass = p[s["w_gnss"]], p[s["w_compass"]]
    x_arrival, m_arrival = p[s["x_arrival"]], p[s["m_arrival"]]
    w_x, w_m = p[s["w_x"]], p[s["w_m"]]
    cost = ca.dot(w_x, (states[:, 0] - x_arrival) ** 2) + ca.dot(w_m, (m - m_arrival) ** 2)
    # y − h = (p_x − z_x, p_y − z_y, θ − (z_θ + Δθ)), the paper's measurement model
    residual_x = states[0, :].T - zx
    residual_y = states[1, :].T - zy
    residual_th = states[2, :].T - (zth + m[2])
    cost += ca.dot(w_gnss, residual_x**2 + residual_y**2) + ca.dot(w_compass, residual_th**2)
    return 0.5 * gnss_std_min**2 * cost


def sqp_solver(
    nlp: dict[str, ca.SX], *, max_iter: int, tol: float, qp_max_iter: int
) -> ca.Function:
    """The SQP: casadi's ``sqpmethod`` over ``qrqp`` with the exact Hessian, silent.

    Args:
        nlp: The problem of :func:`build_nlp`.
        max_iter: SQP iterations per solve.
        tol: [m, rad] primal and dual stopping tolerance on the scaled cost.
        qp_max_iter: Active-set iterations of one step's QP.

    Returns:
        The solver, to be called through a buffer
        (:class:`~cropnav_gym.stack.solvers.casadi_call.BufferedCall`).
    """
    options: dict = {
        "qpsol": "qrqp",
        "qpsol_options": {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
            "max_iter": qp_max_iter,
        },
        "hessian_approximation": "exact",
        "max_iter": max_iter,
        "tol_pr": tol,
        "tol_du": tol,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "show_eval_warnings": False,
        "error_on_fail": False,
    }
    return ca.nlpsol("mhe_sqp", "sqpmethod", nlp, options)


def ipopt_solver(
    nlp: dict[str, ca.SX], *, max_iter: int, max_time: float, tol: float
) -> ca.Function:
    """IPOPT, silent, capped in iterations and wall time.

    Args:
        nlp: The problem of :func:`build_nlp`.
        max_iter: IPOPT iterations per solve.
        max_time: [s] wall time per solve.
        tol: IPOPT's stopping tolerance.

    Returns:
        The solver, to be called through a buffer
        (:class:`~cropnav_gym.stack.solvers.casadi_call.BufferedCall`).
    """
    options: dict = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iter,
        "ipopt.max_wall_time": max_time,
        "ipopt.tol": tol,
        "print_time": False,
        "show_eval_warnings": False,
        "error_on_fail": False,
    }
    return ca.nlpsol("mhe_ipopt", "ipopt", nlp, options)


@numba.njit(cache=True, nogil=True)
def fill_problem(
    z: np.ndarray,
    w_gnss: np.ndarray,
    w_compass: np.ndarray,
    u: np.ndarray,
    dt: np.ndarray,
    guess: np.ndarray,
    m_guess: np.ndarray,
    arrival: np.ndarray,
    w_x: np.ndarray,
    w_m: np.ndarray,
    p: np.ndarray,
    x0: np.ndarray,
) -> None:
    """The parameter vector ``p`` of Eq. (2) in the window-local frame (positions minus the
    guess's first one) and the warm start ``x0``, moving ``guess`` into that frame.

    ``p`` is laid out as :func:`parameter_slices` says: z_x, z_y, z_θ, w_gnss, w_compass
    (N + 1 each), v, ω, dt (N each), x̃_k, m̃, w_x, w_m (3 each). Each compass reading is
    unwrapped to within π of the warm start's ``θ_i − Δθ``. ``x0`` is ``(x_k, m)`` (single
    shooting) or every state and ``m`` (multiple). Compiled: these few dozen numbers would
    each be a numpy call.
    """
    e = z.shape[0]
    n = e - 1
    origin_x, origin_y = guess[0, 0], guess[0, 1]
    two_pi = 2.0 * math.pi
    for i in range(e):
        p[i] = z[i, 0] - origin_x
        p[e + i] = z[i, 1] - origin_y
        raw = z[i, 2]
        p[2 * e + i] = raw + two_pi * np.round((guess[i, 2] - m_guess[2] - raw) / two_pi)
        p[3 * e + i] = w_gnss[i]
        p[4 * e + i] = w_compass[i]
        guess[i, 0] -= origin_x
        guess[i, 1] -= origin_y
    at = 5 * e
    for i in range(n):
        p[at + i] = u[i, 0]
        p[at + n + i] = u[i, 1]
        p[at + 2 * n + i] = dt[i]
    at += 3 * n
    p[at], p[at + 1], p[at + 2] = arrival[0] - origin_x, arrival[1] - origin_y, arrival[2]
    for a in range(3):
        p[at + 3 + a] = arrival[3 + a]
        p[at + 6 + a] = w_x[a]
        p[at + 9 + a] = w_m[a]
    states = x0.shape[0] - 3
    for k in range(states):
        x0[k] = guess[k // 3, k % 3]
    for a in range(3):
        x0[states + a] = m_guess[a]


@numba.njit(cache=True, nogil=True)
def feasible(w: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, g: np.ndarray) -> bool:
    """Whether ``w`` keeps its bounds (to ``BOUND_TOL``) and every dynamics gap ``g`` is
    finite and below ``DYNAMICS_TOL``."""
    for i in range(w.shape[0]):
        if w[i] < lbx[i] - BOUND_TOL or w[i] > ubx[i] + BOUND_TOL:
            return False
    for value in g:  # noqa: SIM110 (a plain loop compiles to a tight one)
        if not abs(value) <= DYNAMICS_TOL:  # False for NaN too
            return False
    return True
