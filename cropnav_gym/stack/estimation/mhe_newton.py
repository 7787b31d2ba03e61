"""The MHE's own solver: Eq. (2) by a projected Newton method over six numbers.

With the dynamics substituted (single shooting, the MHE's default transcription) the MHE's
decision variables are the window's first state ``x_k`` and the parameters ``m = (μ, ν, Δθ)``:
six numbers, with μ and ν in ``[0, 1]`` and Δθ within π of its prior — a box. The cost is a sum
of weighted squares, ``c·Σ_j w_j r_j(x_k, m)²`` (arrival terms on ``x_k`` and ``m``, the GNSS
and compass residuals of every epoch), so each iteration is::

    roll out x_{k+1..k+N} from x_k under m, with S_i = ∂x_i/∂(x_k, μ, ν) by forward sensitivity
                                        (S_{i+1} = A_i S_i + ∂f/∂(μ, ν), A_i the step's Jacobian)
    g = 2c Σ_j w_j r_j ∇r_j,   H_GN = 2c Σ_j w_j ∇r_j ∇r_jᵀ
    H = H_GN + 2c Σ_j w_j r_j ∇²r_j             (exact; closed form, see _add_curvature)
    d = argmin ½ dᵀ H d + gᵀ d  s.t. the box    (the shared primal active set; H_GN's where
                                                 H is not positive definite)
    z ← z + α d                                 (Armijo backtracking on the true cost)

``H_GN`` is positive definite (the arrival cost weighs every variable), so every step descends.
The exact Hessian matters while the window fills: with two or three epochs, weak priors and a
compass off by half a turn the residuals are large, Gauss–Newton alone needs more than 50
iterations there, and Newton's steps converge in a few. The fixed
point is the KKT point of Eq. (2) that casadi's exact-Hessian SQP converges to
(``tests/stack/test_mhe.py`` checks the two against each other). The solve ends when the
projected gradient of the scaled cost is below ``tol``, or when a step's predicted decrease is
below the cost's rounding. The kernel is numba-compiled (cached on disk), allocation-free per
call and bounded: ``max_iter`` iterations, each of at most two QPs of at most ``qp_max_iter``
active-set steps, and 30 backtracking steps. The box QP, the Newton step, the line search's
constants, the sinc terms and the statistics are the MPC's too (:mod:`cropnav_gym.stack.solvers`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from cropnav_gym.stack.solvers.arc import project, sinc_pair, sinc_second
from cropnav_gym.stack.solvers.newton import ARMIJO, BACKTRACKS, RESOLUTION, newton_step
from cropnav_gym.stack.solvers.qp import ACTIVE_TOL
from cropnav_gym.stack.solvers.stats import solve_stats

__all__ = ["MheNewtonCall"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

_N_Z = 6  # [-] decision variables: x_k (3), μ, ν, Δθ
_N_S = 5  # [-] the variables the states depend on: x_k (3), μ, ν


@_jit
def _rollout(z: np.ndarray, p: np.ndarray, n: int, xs: np.ndarray, sens: np.ndarray) -> None:
    """The window's states ``xs`` (N + 1, 3) under ``z``, and, when ``sens`` has rows, their
    sensitivities ``sens`` (N + 1, 3, 5) to ``(x_k, μ, ν)``."""
    v_at, omega_at, dt_at = 5 * (n + 1), 5 * (n + 1) + n, 5 * (n + 1) + 2 * n
    mu, nu = z[3], z[4]
    derivatives = sens.shape[0] > 0
    for a in range(3):
        xs[0, a] = z[a]
    if derivatives:
        sens[0, :, :] = 0.0
        for a in range(3):
            sens[0, a, a] = 1.0
    for i in range(n):
        v, omega, dt = p[v_at + i], p[omega_at + i], p[dt_at + i]
        half = 0.5 * nu * omega * dt
        sinc, d_sinc = sinc_pair(half)
        base = v * dt
        chord = mu * base * sinc
        mid = xs[i, 2] + half
        c, s = math.cos(mid), math.sin(mid)
        xs[i + 1, 0] = xs[i, 0] + chord * c
        xs[i + 1, 1] = xs[i, 1] + chord * s
        xs[i + 1, 2] = xs[i, 2] + 2.0 * half
        if not derivatives:
            continue
        for col in range(_N_S):  # A_i S_i: the heading row moves both positions
            heading = sens[i, 2, col]
            sens[i + 1, 0, col] = sens[i, 0, col] - chord * s * heading
            sens[i + 1, 1, col] = sens[i, 1, col] + chord * c * heading
            sens[i + 1, 2, col] = heading
        sens[i + 1, 0, 3] += base * sinc * c  # ∂f/∂μ
        sens[i + 1, 1, 3] += base * sinc * s
        d_half = 0.5 * omega * dt  # ∂f/∂ν
        d_chord = mu * base * d_sinc * d_half
        sens[i + 1, 0, 4] += d_chord * c - chord * s * d_half
        sens[i + 1, 1, 4] += d_chord * s + chord * c * d_half
        sens[i + 1, 2, 4] += 2.0 * d_half


@_jit
def _cost(
    z: np.ndarray,
    p: np.ndarray,
    n: int,
    scale: float,
    xs: np.ndarray,
    sens: np.ndarray,
    grad: np.ndarray,
    hess: np.ndarray,
) -> float:
    """The scaled cost of Eq. (2) at ``z`` (rolling out into ``xs``); with ``sens`` rows, its
    gradient ``grad`` and Gauss–Newton Hessian ``hess`` too."""
    _rollout(z, p, n, xs, sens)
    e = n + 1
    zx, zy, zth, w_gnss, w_compass = 0, e, 2 * e, 3 * e, 4 * e
    arrival = 5 * e + 3 * n
    x_arrival, m_arrival, w_x, w_m = arrival, arrival + 3, arrival + 6, arrival + 9
    derivatives = sens.shape[0] > 0
    if derivatives:
        grad[:] = 0.0
        hess[:, :] = 0.0
    total = 0.0
    for a in range(3):  # arrival costs: each on one variable
        for at, target, weight in ((a, x_arrival + a, w_x + a), (3 + a, m_arrival + a, w_m + a)):
            r = z[at] - p[target]
            total += p[weight] * r * r
            if derivatives:
                grad[at] += p[weight] * r
                hess[at, at] += p[weight]
    offset = z[5]
    for i in range(e):
        for axis, target, weight in ((0, zx, w_gnss), (1, zy, w_gnss), (2, zth, w_compass)):
            w = p[weight + i]
            if w == 0.0:
                continue  # a missing reading
            r = xs[i, axis] - p[target + i] - (offset if axis == 2 else 0.0)
            total += w * r * r
            if not derivatives:
                continue
            for j in range(_N_S):
                jw = w * sens[i, axis, j]
                grad[j] += jw * r
                for k in range(j + 1):
                    hess[j, k] += jw * sens[i, axis, k]
            if axis == 2:  # ∂r/∂Δθ = −1
                grad[5] -= w * r
                hess[5, 5] += w
                for k in range(_N_S):
                    hess[5, k] -= w * sens[i, 2, k]
    if derivatives:
        for j in range(_N_Z):
            grad[j] *= 2.0 * scale
            for k in range(j + 1):
                hess[j, k] *= 2.0 * scale
                hess[k, j] = hess[j, k]
    return scale * total


@_jit
def _add_curvature(
    z: np.ndarray, p: np.ndarray, n: int, scale: float, xs: np.ndarray, hess: np.ndarray
) -> None:
    """Add the residuals' curvature to a Gauss–Newton Hessian: the exact Hessian.

    The headings are linear in ``(θ_k, ν)``, so only the positions curve. Step i adds the chord
    ``Z_i = μ·g(ν)·e^{j·mid_i}`` (complex; ``g = v_i·dt_i·sinc(ν·a_i)``, ``a_i = ω_i·dt_i/2``,
    ``mid_i = θ_k + ν·b_i``, ``b_i = Σ_{m<i} ω_m·dt_m + a_i``) to every later position, so with
    ``Λ_i = Σ_{k>i} w_k·r_k`` (the GNSS residuals, as a complex number) the term is
    ``2c·Σ_i Re(conj(Λ_i)·∇²Z_i)`` over ``(θ_k, μ, ν)``, each second derivative in closed form.
    """
    e = n + 1
    zx, zy, w_gnss = 0, e, 3 * e
    v_at, omega_at, dt_at = 5 * e, 5 * e + n, 5 * e + 2 * n
    theta, mu, nu = z[2], z[3], z[4]
    lam_x, lam_y = 0.0, 0.0
    for i in range(n):  # Λ_0 = every later residual
        w = p[w_gnss + i + 1]
        lam_x += w * (xs[i + 1, 0] - p[zx + i + 1])
        lam_y += w * (xs[i + 1, 1] - p[zy + i + 1])
    turned = 0.0  # Σ_{m<i} ω_m·dt_m
    tt = tm = tn = mn = nn = 0.0
    for i in range(n):
        v, omega, dt = p[v_at + i], p[omega_at + i], p[dt_at + i]
        a = 0.5 * omega * dt
        b = turned + a
        sinc, d_sinc = sinc_pair(nu * a)
        g, g1, g2 = v * dt * sinc, v * dt * a * d_sinc, v * dt * a * a * sinc_second(nu * a)
        mid = theta + nu * b
        cm, sm = math.cos(mid), math.sin(mid)
        # ∂²Z/∂θ² = −Z, ∂²/∂θ∂μ = j·g·E, ∂²/∂θ∂ν = j·μ·(g′ + j·b·g)·E, ∂²/∂μ² = 0,
        # ∂²/∂μ∂ν = (g′ + j·b·g)·E, ∂²/∂ν² = μ·(g″ + 2j·b·g′ − b²·g)·E  (E = e^{j·mid})
        tt += project(lam_x, lam_y, cm, sm, -mu * g, 0.0)
        tm += project(lam_x, lam_y, cm, sm, 0.0, g)
        tn += project(lam_x, lam_y, cm, sm, -mu * b * g, mu * g1)
        mn += project(lam_x, lam_y, cm, sm, g1, b * g)
        nn += project(lam_x, lam_y, cm, sm, mu * (g2 - b * b * g), 2.0 * mu * b * g1)
        turned += 2.0 * a
        w = p[w_gnss + i + 1]  # Λ_{i+1}: residual i + 1 no longer lies beyond the next step
        lam_x -= w * (xs[i + 1, 0] - p[zx + i + 1])
        lam_y -= w * (xs[i + 1, 1] - p[zy + i + 1])
    k = 2.0 * scale
    hess[2, 2] += k * tt
    hess[4, 4] += k * nn
    hess[2, 3] += k * tm
    hess[3, 2] += k * tm
    hess[2, 4] += k * tn
    hess[4, 2] += k * tn
    hess[3, 4] += k * mn
    hess[4, 3] += k * mn


@_jit
def _solve(
    p: np.ndarray,
    guess: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
    settings: np.ndarray,
    out: np.ndarray,
    states: np.ndarray,
    counts: np.ndarray,
    work: np.ndarray,
    int_work: np.ndarray,
) -> int:
    """Projected Newton on Eq. (2); the return code (an index into
    :data:`~cropnav_gym.stack.solvers.stats.STATUS`).

    ``settings`` is ``(N, scale, tol, max_iter, qp_max_iter)``; ``guess`` is projected onto
    the box ``[lbx, ubx]``; ``out`` receives the last accepted ``z``, ``states`` its window
    (N + 1, 3) and ``counts`` (iterations, active-set steps, the cost, Gauss–Newton steps).
    Each iteration takes the exact Hessian's step where that Hessian is positive definite,
    else the Gauss–Newton one.
    """
    n, scale, tol = int(settings[0]), settings[1], settings[2]
    max_iter, qp_max_iter = int(settings[3]), int(settings[4])
    e = n + 1
    at = 0
    sens = work[at : at + 15 * e].reshape(e, 3, _N_S)
    at += 15 * e
    trial_xs = work[at : at + 3 * e].reshape(e, 3)
    at += 3 * e
    hess = work[at : at + 36].reshape(6, 6)
    at += 36
    chol = work[at : at + 36].reshape(6, 6)
    at += 36
    exact = work[at : at + 36].reshape(6, 6)
    at += 36
    z, trial, grad = work[at : at + 6], work[at + 6 : at + 12], work[at + 12 : at + 18]
    lower, upper = work[at + 18 : at + 24], work[at + 24 : at + 30]
    step, rhs = work[at + 30 : at + 36], work[at + 36 : at + 42]
    side, free = int_work[:6], int_work[6:12]
    no_sens = sens[:0]
    for i in range(_N_Z):
        z[i] = min(max(guess[i], lbx[i]), ubx[i])
    cost = _cost(z, p, n, scale, states, sens, grad, hess)
    counts[0], counts[1], counts[2], counts[3] = 0.0, 0.0, cost, 0.0
    code = 1
    if not math.isfinite(cost):
        code = 4
    for iteration in range(max_iter + 1):
        if code == 4:
            break
        counts[0] = iteration
        worst = 0.0  # the projected gradient: what a move inside the box could still reduce
        for i in range(_N_Z):
            if z[i] <= lbx[i] + ACTIVE_TOL and grad[i] > 0.0:
                continue
            if z[i] >= ubx[i] - ACTIVE_TOL and grad[i] < 0.0:
                continue
            worst = max(worst, abs(grad[i]))
        if not math.isfinite(worst):
            code = 4
            break
        if worst <= tol:
            code = 0
            break
        if iteration == max_iter:
            break
        for i in range(_N_Z):
            lower[i] = lbx[i] - z[i]
            upper[i] = ubx[i] - z[i]
        exact[:, :] = hess
        _add_curvature(z, p, n, scale, states, exact)
        used, fell_back, slope = newton_step(
            exact, hess, grad, lower, upper, qp_max_iter, step, side, chol, rhs, free
        )
        counts[3] += fell_back
        if used < 0:
            code = 3
            break
        counts[1] += used
        if -slope <= RESOLUTION * (1.0 + abs(cost)):
            code = 0
            break
        alpha, accepted, trial_cost = 1.0, False, cost
        for _ in range(BACKTRACKS):
            for i in range(_N_Z):
                trial[i] = min(max(z[i] + alpha * step[i], lbx[i]), ubx[i])
            trial_cost = _cost(trial, p, n, scale, trial_xs, no_sens, grad, hess)
            if math.isfinite(trial_cost) and trial_cost <= cost + ARMIJO * alpha * slope:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            code = 2
            break
        z[:] = trial
        cost = _cost(z, p, n, scale, states, sens, grad, hess)
        counts[2] = cost
    out[:] = z
    return code


class MheNewtonCall:
    """The MHE's Newton method behind the interface of a buffered casadi solver call.

    It reads and writes the same vectors as the single-shooting casadi problem
    (:mod:`~cropnav_gym.stack.estimation.mhe_nlp`: ``x0``, ``p``, ``lbx``, ``ubx``;
    ``res["x"]`` the solution ``(x_k, μ, ν, Δθ)``), so the two are interchangeable attempts of
    one :class:`~cropnav_gym.stack.solvers.fallback.FallbackNlp`; ``res["states"]`` holds the
    solution's window (N + 1, 3, flattened) as well. The multipliers are written as zeros: a
    primal method needs no dual warm start.

    Args:
        horizon: N.
        scale: The cost's factor (``gnss_std_min²/2``).
        tol: Largest projected gradient of the scaled cost accepted as converged.
        max_iter: Newton iterations per solve.
        qp_max_iter: Active-set steps of one box QP.
    """

    def __init__(
        self, horizon: int, scale: float, tol: float, max_iter: int, qp_max_iter: int
    ) -> None:
        n = horizon
        self.settings = np.array([n, scale, tol, max_iter, qp_max_iter], dtype=np.float64)
        n_p = 5 * (n + 1) + 3 * n + 12
        self.args = {name: np.zeros(_N_Z) for name in ("x0", "lbx", "ubx", "lam_x0")}
        self.args.update({name: np.zeros(0) for name in ("lbg", "ubg", "lam_g0")})
        self.args["p"] = np.zeros(n_p)
        self.res = {
            "x": np.zeros(_N_Z),
            "f": np.zeros(1),
            "g": np.zeros(0),
            "lam_x": np.zeros(_N_Z),
            "lam_g": np.zeros(0),
            "states": np.zeros(3 * (n + 1)),
        }
        self._states = self.res["states"].reshape(n + 1, 3)
        self._work = np.zeros(18 * (n + 1) + 108 + 42)
        self._int_work = np.zeros(12, dtype=np.int64)
        self._counts = np.zeros(4)
        self._code = -1
        self._stats: dict | None = None  # the latest solve's, made when first asked for

    def __call__(self) -> None:
        """Solve from ``args`` into ``res``; :meth:`stats` says how it went."""
        args = self.args
        self._code = _solve(
            args["p"], args["x0"], args["lbx"], args["ubx"], self.settings, self.res["x"],
            self._states, self._counts, self._work, self._int_work,
        )  # fmt: skip
        self.res["f"][0] = self._counts[2]
        self._stats = None

    def stats(self) -> dict:
        """The latest solve's statistics: ``success``, ``return_status``, ``iter_count``,
        ``qp_iter_count`` (active-set steps, all QPs together), ``gauss_newton_count``
        (iterations whose exact Hessian was indefinite) and ``cost``."""
        if self._stats is None:
            counts = self._counts
            self._stats = solve_stats(self._code, counts[0], counts[1], counts[3], counts[2])
        return self._stats
