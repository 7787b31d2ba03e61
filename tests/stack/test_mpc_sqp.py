"""The MPC's SQP of Eq. (3): its derivatives in closed form against finite differences, its
solutions against IPOPT on the multiple-shooting problem, its box, its caps and bad input.

The derivative tests are the unit tests of the compiled kernels, white-box: they call the
module's private ``_rollout``, ``_gradient``, ``_gauss_newton_hessian`` and ``_add_curvature``
directly, as no public call shows a gradient or a Hessian.
"""

import casadi as ca
import numpy as np
import pytest

from cropnav_gym.stack.control import mpc_sqp
from cropnav_gym.stack.control.mpc import MpcConfig
from cropnav_gym.stack.control.mpc_sqp import MpcSqpCall
from cropnav_gym.stack.model import KinodynamicModel, SkidSteer

N, DT, L, V_MAX = 20, 0.1, 0.5, 1.0
CFG = MpcConfig()
WEIGHTS = np.zeros((3, 3))
WEIGHTS[0], WEIGHTS[1], WEIGHTS[2, :2] = CFG.q, CFG.q_terminal, CFG.r
N_X = 3 * (N + 1)


def call(max_iter: int = 20, tol: float = 1e-8, qp_max_iter: int = 200) -> MpcSqpCall:
    return MpcSqpCall(N, DT, CFG.q, CFG.q_terminal, CFG.r, L, V_MAX, tol, max_iter, qp_max_iter)


def problem(rng: np.random.Generator, offset: float = 0.3):
    """A reference along an arc from the origin, a start off it, and the traction estimates."""
    state = rng.normal(size=3) * offset
    speed, curvature = rng.uniform(0.2, 1.4), rng.normal() * 0.5
    heading = curvature * speed * DT * np.arange(N + 1)
    steps = speed * DT * np.c_[np.cos(heading[:-1]), np.sin(heading[:-1])]
    x_ref = np.c_[np.r_[[[0.0, 0.0]], np.cumsum(steps, axis=0)], heading]
    u_ref = np.c_[np.full(N, speed), np.full(N, curvature * speed)]
    mu, nu = rng.uniform(0.5, 1.0), rng.uniform(0.3, 1.0)
    return state, x_ref, u_ref, mu, nu


def ipopt_reference() -> ca.Function:
    """Eq. (3) in multiple shooting, solved by IPOPT to 1e-12 with its bounds exact."""
    xs, us = ca.SX.sym("x", 3, N + 1), ca.SX.sym("u", 2, N)
    x0, x_ref, u_ref = ca.SX.sym("x0", 3), ca.SX.sym("xr", 3, N + 1), ca.SX.sym("ur", 2, N)
    mu, nu = ca.SX.sym("mu"), ca.SX.sym("nu")
    q, q_n, r = (ca.diag(ca.DM(w)) for w in (CFG.q, CFG.q_terminal, CFG.r))
    cost, gaps, wheels = 0, [xs[:, 0] - x0], []
    skid = SkidSteer(L)
    for i in range(N):
        dx, du = xs[:, i] - x_ref[:, i], us[:, i] - u_ref[:, i]
        cost += ca.mtimes([dx.T, q, dx]) + ca.mtimes([du.T, r, du])
        gaps.append(xs[:, i + 1] - KinodynamicModel.step_expr(xs[:, i], us[:, i], 1.0, nu, DT))
        wheels += list(skid.wheel_speeds(us[0, i], us[1, i], mu))
    dx = xs[:, N] - x_ref[:, N]
    cost += ca.mtimes([dx.T, q_n, dx])
    nlp = {
        "x": ca.vertcat(ca.vec(xs), ca.vec(us)),
        "p": ca.vertcat(x0, ca.vec(x_ref), ca.vec(u_ref), mu, nu),
        "f": cost,
        "g": ca.vertcat(*gaps, *wheels),
    }
    options = {"print_level": 0, "sb": "yes", "tol": 1e-12, "bound_relax_factor": 0.0}
    return ca.nlpsol("reference", "ipopt", nlp, {"print_time": False, "ipopt": options})


def solve(solver: MpcSqpCall, state, x_ref, u_ref, mu, nu, guess=None) -> dict:
    solver.args["p"][:] = np.r_[state, x_ref.ravel(), u_ref.ravel(), mu, nu]
    solver.args["x0"][N_X:] = (u_ref if guess is None else guess).ravel()
    solver()
    return solver.stats()


def wheels_of(inputs: np.ndarray, mu: float) -> np.ndarray:
    half = 0.5 * L * inputs[:, 1]
    return np.c_[inputs[:, 0] / mu - half, inputs[:, 0] / mu + half]


def test_gradient_and_hessians_match_finite_differences():
    rng = np.random.default_rng(1)
    state, x_ref, u_ref, mu, nu = problem(rng)
    w = rng.uniform(-0.8, 0.8, size=(N, 2))
    xs = np.zeros((N + 1, 3))
    psi, big_s, small_s = np.zeros((N, 3, 2)), np.zeros((N + 2, 3, 3)), np.zeros((N + 2, 3))

    def cost(w):
        return mpc_sqp._rollout(state, w, x_ref, u_ref, WEIGHTS, mu, nu, DT, L, np.zeros_like(xs))

    def gradient(w):
        rolled = np.zeros_like(xs)
        mpc_sqp._rollout(state, w, x_ref, u_ref, WEIGHTS, mu, nu, DT, L, rolled)
        grad = np.zeros(2 * N)
        mpc_sqp._gradient(
            w, rolled, x_ref, u_ref, WEIGHTS, mu, nu, DT, L, psi, big_s, small_s, grad
        )
        return grad

    def rollout(w):
        rolled = np.zeros_like(xs)
        mpc_sqp._rollout(state, w, x_ref, u_ref, WEIGHTS, mu, nu, DT, L, rolled)
        return rolled.ravel()

    def central(f, w, eps=1e-6):
        columns = []
        for i in range(2 * N):
            up, down = w.copy(), w.copy()
            up.flat[i] += eps
            down.flat[i] -= eps
            columns.append((f(up) - f(down)) / (2 * eps))
        return np.array(columns).T

    grad = gradient(w)
    np.testing.assert_allclose(grad, central(cost, w), atol=1e-7)
    # Gauss-Newton: Jᵀ D J + Tᵀ R T with J = ∂x/∂w by differences
    gauss_newton = np.zeros((2 * N, 2 * N))
    mpc_sqp._gauss_newton_hessian(psi, big_s, WEIGHTS, mu, L, np.zeros((N, 3, 2)), gauss_newton)
    jacobian = central(rollout, w)
    d = np.r_[np.zeros(3), np.tile(CFG.q, N - 1), CFG.q_terminal]
    t = np.kron(np.eye(N), [[mu / 2, mu / 2], [-1 / L, 1 / L]])
    r = np.kron(np.eye(N), np.diag(CFG.r))
    np.testing.assert_allclose(
        gauss_newton, jacobian.T @ (d[:, None] * jacobian) + t.T @ r @ t, atol=1e-8
    )
    # the exact Hessian: the gradient's differences
    exact = gauss_newton.copy()
    rolled = np.zeros_like(xs)
    mpc_sqp._rollout(state, w, x_ref, u_ref, WEIGHTS, mu, nu, DT, L, rolled)
    mpc_sqp._add_curvature(w, rolled, x_ref, WEIGHTS, mu, nu, DT, L, exact, np.zeros(N + 1))
    np.testing.assert_allclose(exact, central(gradient, w), atol=1e-7)
    assert np.abs(exact - gauss_newton).max() > 1e-3  # the curvature term is not nothing


def test_solutions_are_ipopts_to_tolerance_with_and_without_active_wheel_limits():
    rng = np.random.default_rng(0)
    reference, solver = ipopt_reference(), call()
    at_limit = 0
    for _ in range(40):
        state, x_ref, u_ref, mu, nu = problem(rng)
        stats = solve(solver, state, x_ref, u_ref, mu, nu)
        assert stats["success"], stats
        params = np.r_[state, x_ref.ravel(), u_ref.ravel(), mu, nu]
        guess = np.r_[np.vstack([state, x_ref[1:]]).ravel(), u_ref.ravel()]
        wheel_bounds = np.full(2 * N, V_MAX)
        out = reference(
            x0=guess,
            p=params,
            lbg=np.r_[np.zeros(N_X), -wheel_bounds],
            ubg=np.r_[np.zeros(N_X), wheel_bounds],
        )
        assert reference.stats()["success"]
        expected = np.asarray(out["x"]).ravel()
        # never a worse cost than IPOPT's (an interior point stops a hair inside the active
        # bounds: ours was lower by up to 4e-12 here), the same plan to 1e-5
        assert stats["cost"] <= float(out["f"]) * (1 + 1e-12) + 1e-12
        assert stats["cost"] == pytest.approx(float(out["f"]), rel=1e-9)
        np.testing.assert_allclose(solver.res["x"][N_X:], expected[N_X:], atol=1e-5)
        np.testing.assert_allclose(solver.res["x"][:N_X], expected[:N_X], atol=1e-5)
        wheels = wheels_of(solver.res["x"][N_X:].reshape(N, 2), mu)
        assert np.abs(wheels).max() <= V_MAX + 1e-12
        at_limit += np.abs(wheels).max() > V_MAX - 1e-9
    assert 5 < at_limit < 35  # both kinds of problem were among them


def test_the_states_are_the_rollout_of_the_inputs():
    rng = np.random.default_rng(3)
    state, x_ref, u_ref, mu, nu = problem(rng)
    solver = call()
    solve(solver, state, x_ref, u_ref, mu, nu)
    inputs = solver.res["x"][N_X:].reshape(N, 2)
    x = state.copy()
    for i in range(N):  # μ̂ is folded into the command: the body drives at v
        x = KinodynamicModel.step(x, inputs[i], 1.0, nu, DT)
        np.testing.assert_allclose(solver.res["x"][3 * (i + 1) : 3 * (i + 2)], x, atol=1e-12)


def test_a_guess_outside_the_box_is_projected_and_the_answer_is_the_same():
    rng = np.random.default_rng(4)
    state, x_ref, u_ref, mu, nu = problem(rng)
    solver = call()
    solve(solver, state, x_ref, u_ref, mu, nu)
    expected = solver.res["x"].copy()
    wild = np.c_[np.full(N, 50.0), np.full(N, -30.0)]  # wheels far past ±v_max
    stats = solve(solver, state, x_ref, u_ref, mu, nu, guess=wild)
    assert stats["success"]
    np.testing.assert_allclose(solver.res["x"], expected, atol=1e-6)


def test_the_caps_bound_the_work_and_say_so():
    rng = np.random.default_rng(5)
    state, x_ref, u_ref, mu, nu = problem(rng, offset=1.0)
    stats = solve(call(max_iter=1), state, x_ref, u_ref, mu, nu)
    assert (stats["success"], stats["return_status"], stats["iter_count"]) == (False, "max_iter", 1)
    stats = solve(call(qp_max_iter=1), state, x_ref, u_ref, mu, nu)
    assert not stats["success"] and stats["return_status"] in {"qp_max_iter", "converged"}
    assert stats["return_status"] == "qp_max_iter" or stats["qp_iter_count"] <= 1
    # even capped, what it returns is inside the box and finite
    solver = call(max_iter=1)
    solve(solver, state, x_ref, u_ref, mu, nu)
    assert np.isfinite(solver.res["x"]).all()
    assert np.abs(wheels_of(solver.res["x"][N_X:].reshape(N, 2), mu)).max() <= V_MAX + 1e-12


@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e200])
def test_non_finite_problems_are_reported_not_solved(bad):
    rng = np.random.default_rng(6)
    state, x_ref, u_ref, mu, nu = problem(rng)
    x_ref[5, 0] = bad
    stats = solve(call(), state, x_ref, u_ref, mu, nu)
    assert not stats["success"] and stats["return_status"] == "not_finite"


def test_before_a_call_the_stats_say_not_run():
    assert call().stats() == {"success": False, "return_status": "not run"}
