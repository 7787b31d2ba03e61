"""The MPC's own solver: Eq. (3) as an SQP over the wheel commands, the states condensed out.

The MPC's problem has three states, two inputs and only input constraints (every wheel command
within ±v_max). Eliminating the states by simulating Eq. (1) forward from x̂ (single shooting)
leaves a problem in the 2N inputs alone; written in the wheel commands
``w_i = (v_i/μ̂ − L·ω_i/2, v_i/μ̂ + L·ω_i/2)`` instead of ``(v_i, ω_i)`` (an invertible 2×2 map
per step), its constraints are a box, ``−v_max ≤ w ≤ v_max``. So every iterate in the box is
feasible, every quadratic subproblem is a box-constrained QP that has a solution, and
projecting a guess onto the box makes any warm start feasible.

Each iteration::

    roll out x_1..x_N from x̂ and w;  e_k = x_k − x_k^r
    g = Gᵀ D e + Tᵀ R (u − u^r)                     (G = ∂x/∂w, D = diag(Q…, Q_N), u = T w)
    H = Gᵀ D G + Tᵀ R T + Σ_k (D e)_k · ∂²x_k/∂w²   (exact; Gauss–Newton's without the last
                                                     term where the exact one is indefinite)
    d = argmin ½ dᵀ H d + gᵀ d  s.t. −v_max − w ≤ d ≤ v_max − w      (primal active set)
    w ← w + α d                                      (Armijo backtracking on the true cost)

and the solve ends when the projected gradient is below ``tol``, or when the step's predicted
decrease is below the cost's rounding. Everything has closed form. The step's state Jacobian
is ``A_i = I + E(p_{i+1} − p_i)``, with ``E(δ)`` the lever arm ``(−δ_y, δ_x, 0)`` in the heading
column, so ``∂x_k/∂x_m = Φ_k Φ_m⁻¹`` with ``Φ_k = I + E(p_k − p_0)``; then
``(GᵀDG)_jl = Ψ_jᵀ S_{max(j,l)+1} Ψ_l`` and ``(GᵀDe)_j = Ψ_jᵀ s_{j+1}`` (``Ψ_j = Φ_{j+1}⁻¹ B_j T``;
``S_m``, ``s_m`` suffix sums of ``Φ_kᵀ D_k Φ_k`` and ``Φ_kᵀ D_k e_k``): the Hessian in O(N²)
2×2 blocks, without forming G. The headings are linear in the inputs, so the second-order
term comes from the positions alone (:func:`_add_curvature`), in O(N²) too.

The fixed point is a KKT point of Eq. (3), the one the multiple-shooting casadi problem
converges to (``tests/stack/test_mpc_sqp.py`` checks it against IPOPT: never a higher cost,
the same plan to 1e-5). The kernel is numba-compiled (cached on disk), allocation-free per call,
and bounded: at most ``max_iter`` SQP iterations, each of at most two QPs (exact, then
Gauss–Newton) of at most ``qp_max_iter`` active-set steps, and 30 backtracking steps. The box
QP, the Newton step, the line search's constants, the sinc terms and the statistics are the
ones the MHE's solver uses too (:mod:`cropnav_gym.stack.solvers`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from cropnav_gym.stack.solvers.arc import project, sinc_pair, sinc_second
from cropnav_gym.stack.solvers.newton import ARMIJO, BACKTRACKS, RESOLUTION, newton_step
from cropnav_gym.stack.solvers.qp import ACTIVE_TOL
from cropnav_gym.stack.solvers.stats import solve_stats

__all__ = ["MpcSqpCall", "work_sizes"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_inline
def _body(wl: float, wr: float, mu: float, track: float) -> tuple[float, float]:
    """The model input ``(v, ω)`` of the wheel commands under μ̂."""
    return 0.5 * mu * (wl + wr), (wr - wl) / track


@_jit
def _rollout(
    state: np.ndarray,
    w: np.ndarray,
    x_ref: np.ndarray,
    u_ref: np.ndarray,
    weights: np.ndarray,
    mu: float,
    nu: float,
    dt: float,
    track: float,
    xs: np.ndarray,
) -> float:
    """Simulate Eq. (1) (μ folded into the command) from ``state`` under the wheel commands
    ``w`` (N, 2) into ``xs`` (N + 1, 3); return half the cost of Eq. (3).

    ``weights`` holds Q (row 0), Q_N (row 1) and R (row 2, first two entries) as diagonals.
    """
    n = w.shape[0]
    xs[0, 0], xs[0, 1], xs[0, 2] = state[0], state[1], state[2]
    cost = 0.0
    for i in range(n):
        v, omega = _body(w[i, 0], w[i, 1], mu, track)
        ex, ey, eth = xs[i, 0] - x_ref[i, 0], xs[i, 1] - x_ref[i, 1], xs[i, 2] - x_ref[i, 2]
        ev, eom = v - u_ref[i, 0], omega - u_ref[i, 1]
        cost += weights[0, 0] * ex * ex + weights[0, 1] * ey * ey + weights[0, 2] * eth * eth
        cost += weights[2, 0] * ev * ev + weights[2, 1] * eom * eom
        half = 0.5 * nu * omega * dt
        sinc, _ = sinc_pair(half)
        chord = v * dt * sinc
        mid = xs[i, 2] + half
        xs[i + 1, 0] = xs[i, 0] + chord * math.cos(mid)
        xs[i + 1, 1] = xs[i, 1] + chord * math.sin(mid)
        xs[i + 1, 2] = xs[i, 2] + 2.0 * half
    ex, ey, eth = xs[n, 0] - x_ref[n, 0], xs[n, 1] - x_ref[n, 1], xs[n, 2] - x_ref[n, 2]
    cost += weights[1, 0] * ex * ex + weights[1, 1] * ey * ey + weights[1, 2] * eth * eth
    return 0.5 * cost


@_jit
def _gradient(
    w: np.ndarray,
    xs: np.ndarray,
    x_ref: np.ndarray,
    u_ref: np.ndarray,
    weights: np.ndarray,
    mu: float,
    nu: float,
    dt: float,
    track: float,
    psi: np.ndarray,
    big_s: np.ndarray,
    small_s: np.ndarray,
    grad: np.ndarray,
) -> None:
    """The exact gradient ``grad`` (2N) of half the cost in the wheel commands at the rollout
    ``xs`` of ``w``, and the pieces of its Gauss–Newton Hessian (see the module docstring):
    ``psi`` (N, 3, 2) the Ψ_j, ``big_s`` (N + 2, 3, 3) the S_m; ``small_s`` (N + 2, 3) the s_m.
    """
    n = w.shape[0]
    x0, y0 = xs[0, 0], xs[0, 1]
    # T = ∂(v, ω)/∂(w_l, w_r), the same at every step
    t00, t01, t10, t11 = 0.5 * mu, 0.5 * mu, -1.0 / track, 1.0 / track
    for j in range(n):
        v, omega = _body(w[j, 0], w[j, 1], mu, track)
        half = 0.5 * nu * omega * dt
        sinc, d_sinc = sinc_pair(half)
        mid = xs[j, 2] + half
        c, s = math.cos(mid), math.sin(mid)
        base = v * dt
        d_half = 0.5 * nu * dt
        # B_j = ∂x_{j+1}/∂(v, ω) (stack/model.py's linearise, μ = 1)
        b00, b01 = dt * sinc * c, base * (d_sinc * c - sinc * s) * d_half
        b10, b11 = dt * sinc * s, base * (d_sinc * s + sinc * c) * d_half
        b21 = 2.0 * d_half
        # Φ_{j+1}⁻¹ B_j = (I − E(p_{j+1} − p_0)) B_j, then · T
        dx, dy = xs[j + 1, 0] - x0, xs[j + 1, 1] - y0
        m00, m01 = b00, b01 + dy * b21
        m10, m11 = b10, b11 - dx * b21
        m21 = b21
        psi[j, 0, 0] = m00 * t00 + m01 * t10
        psi[j, 0, 1] = m00 * t01 + m01 * t11
        psi[j, 1, 0] = m10 * t00 + m11 * t10
        psi[j, 1, 1] = m10 * t01 + m11 * t11
        psi[j, 2, 0] = m21 * t10
        psi[j, 2, 1] = m21 * t11
    # suffix sums over k = m..N of Φ_kᵀ D_k Φ_k and Φ_kᵀ D_k e_k (index m; N + 1 is empty)
    for a in range(3):
        small_s[n + 1, a] = 0.0
        for b in range(3):
            big_s[n + 1, a, b] = 0.0
    for k in range(n, 0, -1):
        row = 1 if k == n else 0
        qx, qy, qt = weights[row, 0], weights[row, 1], weights[row, 2]
        lx, ly = -(xs[k, 1] - y0), xs[k, 0] - x0  # Φ_k's heading column (lx, ly, 1)
        ex, ey, eth = xs[k, 0] - x_ref[k, 0], xs[k, 1] - x_ref[k, 1], xs[k, 2] - x_ref[k, 2]
        # Φ_kᵀ D Φ_k = [[qx, 0, qx lx], [0, qy, qy ly], [qx lx, qy ly, qx lx² + qy ly² + qt]]
        big_s[k, 0, 0] = big_s[k + 1, 0, 0] + qx
        big_s[k, 0, 1] = big_s[k + 1, 0, 1]
        big_s[k, 0, 2] = big_s[k + 1, 0, 2] + qx * lx
        big_s[k, 1, 1] = big_s[k + 1, 1, 1] + qy
        big_s[k, 1, 2] = big_s[k + 1, 1, 2] + qy * ly
        big_s[k, 2, 2] = big_s[k + 1, 2, 2] + qx * lx * lx + qy * ly * ly + qt
        big_s[k, 1, 0] = big_s[k, 0, 1]
        big_s[k, 2, 0] = big_s[k, 0, 2]
        big_s[k, 2, 1] = big_s[k, 1, 2]
        small_s[k, 0] = small_s[k + 1, 0] + qx * ex
        small_s[k, 1] = small_s[k + 1, 1] + qy * ey
        small_s[k, 2] = small_s[k + 1, 2] + qx * lx * ex + qy * ly * ey + qt * eth
    r0, r1 = weights[2, 0], weights[2, 1]
    for j in range(n):  # g_j = Ψ_jᵀ s_{j+1} + Tᵀ R (u_j − u_j^r)
        v, omega = _body(w[j, 0], w[j, 1], mu, track)
        rv, rom = r0 * (v - u_ref[j, 0]), r1 * (omega - u_ref[j, 1])
        for a in range(2):
            grad[2 * j + a] = (
                psi[j, 0, a] * small_s[j + 1, 0]
                + psi[j, 1, a] * small_s[j + 1, 1]
                + psi[j, 2, a] * small_s[j + 1, 2]
            )
        grad[2 * j] += t00 * rv + t10 * rom
        grad[2 * j + 1] += t01 * rv + t11 * rom


@_jit
def _gauss_newton_hessian(
    psi: np.ndarray,
    big_s: np.ndarray,
    weights: np.ndarray,
    mu: float,
    track: float,
    s_psi: np.ndarray,
    hess: np.ndarray,
) -> None:
    """The Gauss–Newton Hessian ``hess`` (2N, 2N) of half the cost in the wheel commands, from
    :func:`_gradient`'s Ψ_j and S_m: ``H_jk = Ψ_jᵀ (S_{k+1} Ψ_k)`` for k >= j, mirrored, plus
    ``Tᵀ R T`` on the diagonal blocks. ``s_psi`` (N, 3, 2) is work space."""
    n = psi.shape[0]
    for k in range(n):
        m = k + 1
        for b in range(2):
            for a in range(3):
                s_psi[k, a, b] = (
                    big_s[m, a, 0] * psi[k, 0, b]
                    + big_s[m, a, 1] * psi[k, 1, b]
                    + big_s[m, a, 2] * psi[k, 2, b]
                )
    for j in range(n):
        for k in range(j, n):
            for a in range(2):
                p0, p1, p2 = psi[j, 0, a], psi[j, 1, a], psi[j, 2, a]
                for b in range(2):
                    value = p0 * s_psi[k, 0, b] + p1 * s_psi[k, 1, b] + p2 * s_psi[k, 2, b]
                    hess[2 * j + a, 2 * k + b] = value
                    hess[2 * k + b, 2 * j + a] = value
    t00, t01, t10, t11 = 0.5 * mu, 0.5 * mu, -1.0 / track, 1.0 / track
    r0, r1 = weights[2, 0], weights[2, 1]
    trt00 = t00 * r0 * t00 + t10 * r1 * t10
    trt01 = t00 * r0 * t01 + t10 * r1 * t11
    trt11 = t01 * r0 * t01 + t11 * r1 * t11
    for j in range(n):
        hess[2 * j, 2 * j] += trt00
        hess[2 * j, 2 * j + 1] += trt01
        hess[2 * j + 1, 2 * j] += trt01
        hess[2 * j + 1, 2 * j + 1] += trt11


@_jit
def _add_curvature(
    w: np.ndarray,
    xs: np.ndarray,
    x_ref: np.ndarray,
    weights: np.ndarray,
    mu: float,
    nu: float,
    dt: float,
    track: float,
    hess: np.ndarray,
    suffix: np.ndarray,
) -> None:
    """Add the dynamics' second-order term to a Gauss–Newton Hessian: the exact Hessian.

    The headings are linear in the inputs, so only the positions curve. Each step adds the
    chord ``Z_i = v_i·dt·sinc(h_i)·e^{j·mid_i}`` (complex, ``h_i = ν·ω_i·dt/2``,
    ``mid_i = θ_0 + ν·dt·Σ_{m<i} ω_m + h_i``) to every later position, so with
    ``Λ_i = Σ_{k>i} D_k e_k`` (positions, as a complex number) the term is
    ``Σ_i Re(conj(Λ_i)·∇²Z_i)``: in the inputs ``(v, ω)``, ``ω_m, ω_l`` before step i give
    ``−κ²·c_i`` (``κ = ν·dt``, ``c_i = Re(conj(Λ_i) Z_i)``), an earlier ``ω_m`` with step i's
    own input ``κ·Re(conj(Λ_i)·j·∂Z_i)``, and step i's own inputs their second derivatives.
    Mapped to the wheel commands by T (linear, so ``Tᵀ·(·)·T`` per block). ``suffix`` (N + 1) is
    work space.
    """
    n = w.shape[0]
    kappa = nu * dt
    t00, t01, t10, t11 = 0.5 * mu, 0.5 * mu, -1.0 / track, 1.0 / track
    # Λ_i = Σ_{k>i} D_k e_k, positions only, built backwards; c_i summed into suffix[i]
    lam_x, lam_y = 0.0, 0.0
    suffix[n] = 0.0
    for i in range(n - 1, -1, -1):
        k = i + 1
        row = 1 if k == n else 0
        lam_x += weights[row, 0] * (xs[k, 0] - x_ref[k, 0])
        lam_y += weights[row, 1] * (xs[k, 1] - x_ref[k, 1])
        v, omega = _body(w[i, 0], w[i, 1], mu, track)
        half = 0.5 * kappa * omega
        sinc, d_sinc = sinc_pair(half)
        dd_sinc = sinc_second(half)
        mid = xs[i, 2] + half
        cm, sm = math.cos(mid), math.sin(mid)
        z_re, z_im = v * dt * sinc * cm, v * dt * sinc * sm
        c_i = lam_x * z_re + lam_y * z_im
        suffix[i] = suffix[i + 1] + c_i
        dv_p = dt * sinc  # ∂Z/∂v = dt·sinc·e^{j mid}
        dw_p, dw_q = v * dt * 0.5 * kappa * d_sinc, v * dt * 0.5 * kappa * sinc  # ∂Z/∂ω_i
        vw_p, vw_q = dt * 0.5 * kappa * d_sinc, dt * 0.5 * kappa * sinc  # ∂²Z/∂v∂ω_i
        scale = v * dt * 0.25 * kappa * kappa
        ww_p, ww_q = scale * (dd_sinc - sinc), scale * 2.0 * d_sinc  # ∂²Z/∂ω_i²
        vw = project(lam_x, lam_y, cm, sm, vw_p, vw_q)
        ww = project(lam_x, lam_y, cm, sm, ww_p, ww_q)
        # j·∂Z: j·(p + jq) = −q + jp
        jv = project(lam_x, lam_y, cm, sm, 0.0, dv_p)
        jw = project(lam_x, lam_y, cm, sm, -dw_q, dw_p)
        # own block (v_i, ω_i): [[0, vw], [vw, ww − κ²·C_{i}]] with C_i = Σ_{m>i} c_m
        own = ww - kappa * kappa * suffix[i + 1]
        # Tᵀ [[0, vw], [vw, own]] T
        hess[2 * i, 2 * i] += 2.0 * t00 * vw * t10 + t10 * own * t10
        cross = t00 * vw * t11 + t10 * vw * t01 + t10 * own * t11
        hess[2 * i, 2 * i + 1] += cross
        hess[2 * i + 1, 2 * i] += cross
        hess[2 * i + 1, 2 * i + 1] += 2.0 * t01 * vw * t11 + t11 * own * t11
        # blocks (m, i) for earlier steps m < i: only ω_m's row, (κ·jv, κ·jw − κ²·C_i) in (v_i, ω_i)
        bv, bw = kappa * jv, kappa * jw - kappa * kappa * suffix[i + 1]
        col0 = bv * t00 + bw * t10
        col1 = bv * t01 + bw * t11
        for m in range(i):
            for a in range(2):
                ta = t10 if a == 0 else t11
                hess[2 * m + a, 2 * i] += ta * col0
                hess[2 * m + a, 2 * i + 1] += ta * col1
                hess[2 * i, 2 * m + a] += ta * col0
                hess[2 * i + 1, 2 * m + a] += ta * col1


@_inline
def _projected_gradient(w: np.ndarray, grad: np.ndarray, limit: float) -> float:
    """The largest gradient entry that a move inside the box could still reduce (KKT)."""
    worst = 0.0
    for i in range(2 * w.shape[0]):
        value = w[i // 2, i % 2]
        g = grad[i]
        if value <= -limit + ACTIVE_TOL and g > 0.0:
            continue  # at the lower bound, pushed out of the box
        if value >= limit - ACTIVE_TOL and g < 0.0:
            continue
        worst = max(worst, abs(g))
    return worst


@_jit
def _solve(
    params: np.ndarray,
    guess: np.ndarray,
    settings: np.ndarray,
    weights: np.ndarray,
    out: np.ndarray,
    counts: np.ndarray,
    work: np.ndarray,
    int_work: np.ndarray,
) -> int:
    """SQP on Eq. (3) in the wheel commands; the return code (an index into
    :data:`~cropnav_gym.stack.solvers.stats.STATUS`).

    ``params`` is ``[x̂, vec(X^r), vec(U^r), μ̂, ν̂]``, ``guess`` the inputs ``vec(U)`` to start
    from (projected onto the box), ``settings`` ``(dt, L, v_max, tol, max_iter,
    qp_max_iter)``; ``out`` receives ``[vec(X), vec(U)]`` of the last accepted iterate and
    ``counts`` (iterations, active-set steps, Gauss–Newton steps, the cost). ``work`` and
    ``int_work`` are work space of :func:`work_sizes`. Each iteration takes the exact Hessian's
    step where that Hessian is positive definite, else the Gauss–Newton one.
    """
    n = (params.shape[0] - 8) // 5
    size = 2 * n
    dt, track, limit, tol = settings[0], settings[1], settings[2], settings[3]
    max_iter, qp_max_iter = int(settings[4]), int(settings[5])
    state = params[:3]
    x_ref = params[3 : 3 + 3 * (n + 1)].reshape(n + 1, 3)
    u_ref = params[3 + 3 * (n + 1) : 3 + 3 * (n + 1) + size].reshape(n, 2)
    mu, nu = params[-2], params[-1]
    at = 0
    xs = work[at : at + 3 * (n + 1)].reshape(n + 1, 3)
    at += 3 * (n + 1)
    trial_xs = work[at : at + 3 * (n + 1)].reshape(n + 1, 3)
    at += 3 * (n + 1)
    w = work[at : at + size].reshape(n, 2)
    at += size
    trial_w = work[at : at + size].reshape(n, 2)
    at += size
    psi = work[at : at + 6 * n].reshape(n, 3, 2)
    at += 6 * n
    big_s = work[at : at + 9 * (n + 2)].reshape(n + 2, 3, 3)
    at += 9 * (n + 2)
    small_s = work[at : at + 3 * (n + 2)]
    small_s = small_s.reshape(n + 2, 3)
    at += 3 * (n + 2)
    suffix = work[at : at + n + 1]
    at += n + 1
    s_psi = work[at : at + 6 * n].reshape(n, 3, 2)
    at += 6 * n
    gauss_newton = work[at : at + size * size].reshape(size, size)
    at += size * size
    hess = work[at : at + size * size].reshape(size, size)
    at += size * size
    chol = work[at : at + size * size].reshape(size, size)
    at += size * size
    grad = work[at : at + size]
    at += size
    lower = work[at : at + size]
    at += size
    upper = work[at : at + size]
    at += size
    step = work[at : at + size]
    at += size
    rhs = work[at : at + size]
    side = int_work[:size]
    free = int_work[size : 2 * size]
    for i in range(n):
        v, omega = guess[2 * i], guess[2 * i + 1]
        half = 0.5 * track * omega
        w[i, 0] = min(max(v / mu - half, -limit), limit)
        w[i, 1] = min(max(v / mu + half, -limit), limit)
    cost = _rollout(state, w, x_ref, u_ref, weights, mu, nu, dt, track, xs)
    counts[0], counts[1], counts[2], counts[3] = 0.0, 0.0, 0.0, cost
    code = 1
    if not math.isfinite(cost):
        code = 4
    for iteration in range(max_iter + 1):
        if code == 4:
            break
        _gradient(w, xs, x_ref, u_ref, weights, mu, nu, dt, track, psi, big_s, small_s, grad)
        counts[0] = iteration
        if _projected_gradient(w, grad, limit) <= tol:
            code = 0
            break
        if iteration == max_iter:
            break
        for i in range(n):
            for a in range(2):
                lower[2 * i + a] = -limit - w[i, a]
                upper[2 * i + a] = limit - w[i, a]
        _gauss_newton_hessian(psi, big_s, weights, mu, track, s_psi, gauss_newton)
        hess[:, :] = gauss_newton
        _add_curvature(w, xs, x_ref, weights, mu, nu, dt, track, hess, suffix)
        used, fell_back, slope = newton_step(
            hess, gauss_newton, grad, lower, upper, qp_max_iter, step, side, chol, rhs, free
        )
        counts[2] += fell_back
        if used < 0:
            code = 3
            break
        counts[1] += used
        if -slope <= RESOLUTION * (1.0 + abs(cost)):
            code = 0  # the step's predicted decrease is below the cost's rounding: converged
            break
        alpha, accepted, trial = 1.0, False, cost
        for _ in range(BACKTRACKS):
            for i in range(n):
                for a in range(2):
                    value = w[i, a] + alpha * step[2 * i + a]
                    trial_w[i, a] = min(max(value, -limit), limit)
            trial = _rollout(state, trial_w, x_ref, u_ref, weights, mu, nu, dt, track, trial_xs)
            if math.isfinite(trial) and trial <= cost + ARMIJO * alpha * slope:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            code = 2
            break
        cost = trial
        counts[3] = cost
        w[:, :] = trial_w
        xs[:, :] = trial_xs
    for k in range(n + 1):
        for a in range(3):
            out[3 * k + a] = xs[k, a]
    offset = 3 * (n + 1)
    for i in range(n):
        out[offset + 2 * i] = 0.5 * mu * (w[i, 0] + w[i, 1])
        out[offset + 2 * i + 1] = (w[i, 1] - w[i, 0]) / track
    return code


def work_sizes(horizon: int) -> tuple[int, int]:
    """Lengths of the float and integer work space :func:`_solve` carves up for horizon N."""
    n, size = horizon, 2 * horizon
    floats = 6 * (n + 1) + 2 * size + 12 * n + 12 * (n + 2) + (n + 1) + 3 * size * size + 5 * size
    return floats, 2 * size


class MpcSqpCall:
    """The MPC's SQP behind the interface of a buffered casadi solver call.

    It reads and writes the same vectors as the multiple-shooting casadi problem of
    :class:`~cropnav_gym.stack.control.mpc.Mpc`, so the two are interchangeable attempts of one
    :class:`~cropnav_gym.stack.solvers.fallback.FallbackNlp`: ``args["x0"]`` is the guess
    ``[vec(X), vec(U)]`` (only its inputs are read: the states follow from them),
    ``args["p"]`` the parameters ``[x̂, vec(X^r), vec(U^r), μ̂, ν̂]``, and ``res["x"]`` the
    solution in the guess's layout (the states its rollout). The other casadi arguments are
    accepted and ignored: the wheel limit is the box.

    Args:
        horizon: N.
        dt: [s] step of the horizon.
        q: Diagonal of Q.
        q_terminal: Diagonal of Q_N.
        r: Diagonal of R.
        track_width: [m] L.
        wheel_speed_max: [m/s] v_max.
        tol: Largest projected gradient of half the cost accepted as converged.
        max_iter: SQP iterations per solve.
        qp_max_iter: Active-set steps of one box QP.
    """

    def __init__(
        self,
        horizon: int,
        dt: float,
        q: tuple[float, float, float],
        q_terminal: tuple[float, float, float],
        r: tuple[float, float],
        track_width: float,
        wheel_speed_max: float,
        tol: float,
        max_iter: int,
        qp_max_iter: int,
    ) -> None:
        n = horizon
        self.horizon = n
        self.settings = np.array(
            [dt, track_width, wheel_speed_max, tol, max_iter, qp_max_iter], dtype=np.float64
        )
        self.weights = np.zeros((3, 3))
        self.weights[0], self.weights[1], self.weights[2, :2] = q, q_terminal, r
        n_x, n_u = 3 * (n + 1), 2 * n
        self._n_x = n_x
        size = n_x + n_u
        self.args = {
            name: np.zeros(size) for name in ("x0", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0")
        }
        self.args["p"] = np.zeros(3 + n_x + n_u + 2)
        self.res = {"x": np.zeros(size), "f": np.zeros(1)}
        self._guess = self.args["x0"][n_x:]  # a view: the inputs of the guess
        floats, ints = work_sizes(n)
        self._work = np.zeros(floats)
        self._int_work = np.zeros(ints, dtype=np.int64)
        self._counts = np.zeros(4)
        self._code = -1
        self._stats: dict | None = None  # the latest solve's, made when first asked for

    def __call__(self) -> None:
        """Solve from ``args`` into ``res``; :meth:`stats` says how it went."""
        self._code = _solve(
            self.args["p"], self._guess, self.settings, self.weights, self.res["x"],
            self._counts, self._work, self._int_work,
        )  # fmt: skip
        self._stats = None

    def stats(self) -> dict:
        """The latest solve's statistics: ``success``, ``return_status``, ``iter_count`` (SQP
        iterations), ``qp_iter_count`` (active-set steps, all QPs together),
        ``gauss_newton_count`` (iterations whose exact Hessian was indefinite) and ``cost``."""
        if self._stats is None:
            counts = self._counts
            self._stats = solve_stats(self._code, counts[0], counts[1], counts[2], 2.0 * counts[3])
        return self._stats
