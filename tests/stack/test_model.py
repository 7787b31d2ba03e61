"""The kinodynamic model of Eq. (1): closed-form motion, Jacobians, casadi = numpy, wheel speeds."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cropnav_gym.stack.model import Horizon, KinodynamicModel, SkidSteer, wrap_angle

MODEL = KinodynamicModel()


def integrate(x0: np.ndarray, u: tuple[float, float], mu: float, nu: float, steps: list[float]):
    x = np.asarray(x0, dtype=float)
    for dt in steps:
        x = KinodynamicModel.step(x, u, mu, nu, dt)
    return x


def arc_closed_form(x0, v, omega, mu, nu, duration):
    """Eq. (1) with constant inputs: a circle of radius μv/(νω) about a fixed centre."""
    radius = mu * v / (nu * omega)
    theta = x0[2] + nu * omega * duration
    return np.array(
        [
            x0[0] + radius * (math.sin(theta) - math.sin(x0[2])),
            x0[1] - radius * (math.cos(theta) - math.cos(x0[2])),
            theta,
        ]
    )


def test_straight_line_matches_closed_form() -> None:
    x0 = np.array([1.0, -2.0, 0.7])
    mu, v = 0.8, 0.6
    steps = [0.1, 0.37, 0.05, 1.2]
    x = integrate(x0, (v, 0.0), mu, 0.5, steps)
    distance = mu * v * sum(steps)
    expected = x0 + np.array([distance * math.cos(0.7), distance * math.sin(0.7), 0.0])
    assert x == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(("v", "omega", "mu", "nu"), [(0.6, 0.8, 0.9, 0.7), (-0.4, -1.5, 1.0, 0.3)])
def test_constant_radius_arc_matches_closed_form(v, omega, mu, nu) -> None:
    x0 = np.array([3.0, 1.0, -2.9])
    steps = [0.2] * 13 + [0.013, 0.9]
    x = integrate(x0, (v, omega), mu, nu, steps)
    assert x == pytest.approx(arc_closed_form(x0, v, omega, mu, nu, sum(steps)), abs=1e-12)


def test_tiny_yaw_rate_is_continuous_with_the_straight_line() -> None:
    x0 = np.array([0.0, 0.0, 0.3])
    straight = KinodynamicModel.step(x0, (0.5, 0.0), 1.0, 1.0, 0.2)
    for omega in (1e-9, -1e-6, 2e-3):
        bent = KinodynamicModel.step(x0, (0.5, omega), 1.0, 1.0, 0.2)
        # the arc as 2R·sin(δ/2)·(cos, sin)(θ + δ/2): no cancellation for tiny ω, unlike
        # R·(sin θ⁺ − sin θ)
        half = 0.5 * omega * 0.2
        chord = 2.0 * (0.5 / omega) * math.sin(half)
        exact = [chord * math.cos(0.3 + half), chord * math.sin(0.3 + half), 0.3 + 2 * half]
        assert bent == pytest.approx(exact, abs=1e-15)
        assert bent[:2] == pytest.approx(straight[:2], abs=0.2 * 0.5 * abs(omega) * 0.2 + 1e-15)


def test_continuous_dynamics_is_eq1_and_rk4_converges_to_the_exact_step() -> None:
    x0 = np.array([0.5, 0.2, 1.0])
    u, mu, nu = (0.7, 1.1), 0.85, 0.6
    xdot = np.asarray(MODEL.continuous(x0, u, mu, nu)).ravel()
    expected = [mu * 0.7 * math.cos(1.0), mu * 0.7 * math.sin(1.0), nu * 1.1]
    assert xdot == pytest.approx(expected, abs=1e-15)
    assert KinodynamicModel.derivative(x0, u, mu, nu) == pytest.approx(expected, abs=1e-15)

    def rhs(x):
        return np.asarray(MODEL.continuous(x, u, mu, nu)).ravel()

    x, h = x0.copy(), 0.01
    for _ in range(100):
        k1 = rhs(x)
        k2 = rhs(x + 0.5 * h * k1)
        k3 = rhs(x + 0.5 * h * k2)
        k4 = rhs(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert x == pytest.approx(KinodynamicModel.step(x0, u, mu, nu, 1.0), abs=1e-9)


@pytest.mark.parametrize("omega", [0.9, 0.0, 1e-7])
def test_casadi_step_equals_numpy_step(omega: float) -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=3) * [5.0, 5.0, 3.0]
        u = (rng.normal(), omega)
        mu, nu, dt = rng.uniform(0.1, 1.0), rng.uniform(0.1, 1.0), rng.uniform(0.01, 0.5)
        symbolic = np.asarray(MODEL.discrete(x, u, mu, nu, dt)).ravel()
        assert symbolic == pytest.approx(KinodynamicModel.step(x, u, mu, nu, dt), abs=1e-14)


def finite_difference(fun, point: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    columns = []
    for i in range(point.size):
        step = np.zeros_like(point)
        step[i] = eps
        columns.append((fun(point + step) - fun(point - step)) / (2 * eps))
    return np.column_stack(columns)


@pytest.mark.parametrize("omega", [1.3, -0.4, 0.0, 3e-5])
def test_jacobians_match_finite_differences(omega: float) -> None:
    x = np.array([1.0, 2.0, 2.5])
    u = np.array([0.6, omega])
    mu, nu, dt = 0.9, 0.7, 0.2
    a = KinodynamicModel.jacobian_state(x, u, mu, nu, dt)
    b = KinodynamicModel.jacobian_input(x, u, mu, nu, dt)
    fd_a = finite_difference(lambda xx: KinodynamicModel.step(xx, u, mu, nu, dt), x)
    fd_b = finite_difference(lambda uu: KinodynamicModel.step(x, uu, mu, nu, dt), u)
    assert a == pytest.approx(fd_a, abs=1e-8)
    assert b == pytest.approx(fd_b, abs=1e-8)
    ca_a, ca_b, ca_c = (np.asarray(j) for j in MODEL.discrete_jacobian(x, u, mu, nu, dt))
    assert ca_a == pytest.approx(a, abs=1e-12)
    assert ca_b == pytest.approx(b, abs=1e-12)
    x_next, a_joint, b_joint = KinodynamicModel.linearise(x, u, mu, nu, dt)
    assert x_next == pytest.approx(KinodynamicModel.step(x, u, mu, nu, dt), abs=1e-15)
    assert a_joint == pytest.approx(a, abs=1e-15)
    assert b_joint == pytest.approx(b, abs=1e-15)
    fd_c = finite_difference(
        lambda params: KinodynamicModel.step(x, u, params[0], params[1], dt), np.array([mu, nu])
    )
    assert ca_c == pytest.approx(fd_c, abs=1e-8)


def test_step_expression_works_on_mx_symbols() -> None:
    x = ca.MX.sym("x", 3)
    u = ca.MX.sym("u", 2)
    f = ca.Function("f", [x, u], [KinodynamicModel.step_expr(x, u, 0.9, 0.8, 0.1)])
    point, command = np.array([0.1, 0.2, 0.3]), (0.5, 0.4)
    assert np.asarray(f(point, command)).ravel() == pytest.approx(
        KinodynamicModel.step(point, command, 0.9, 0.8, 0.1), abs=1e-15
    )


def test_wheel_speeds_round_trip() -> None:
    skid = SkidSteer(track_width=0.27)
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, omega, mu = rng.uniform(-1, 1), rng.uniform(-3, 3), rng.uniform(0.2, 1.0)
        left, right = skid.wheel_speeds(v, omega)
        assert skid.command(left, right) == pytest.approx((v, omega), abs=1e-12)
        left, right = skid.wheel_speeds(v, omega, mu)
        v_command, omega_command = skid.command(left, right)
        # the model input the MHE sees: commanded v/μ, so that the body drives μ·(v/μ) = v
        assert (v_command, omega_command) == pytest.approx((v / mu, omega), abs=1e-12)
        assert mu * v_command == pytest.approx(v, abs=1e-12)
    # paper §II.F: v_l,r = v/μ ∓ Lω/2
    assert skid.wheel_speeds(0.5, 2.0, 0.5) == pytest.approx((1.0 - 0.27, 1.0 + 0.27))


def test_wheel_speeds_accept_casadi_symbols() -> None:
    v, omega, mu = ca.SX.sym("v"), ca.SX.sym("omega"), ca.SX.sym("mu")
    left, right = SkidSteer(0.3).wheel_speeds(v, omega, mu)
    f = ca.Function("wheels", [v, omega, mu], [left, right])
    assert [float(r) for r in f(0.6, 1.0, 0.5)] == pytest.approx([1.2 - 0.15, 1.2 + 0.15])


def test_skid_steer_validates_track_width() -> None:
    with pytest.raises(ValueError, match="track_width"):
        SkidSteer(track_width=0.0)


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (math.pi, -math.pi),
        (-math.pi, -math.pi),
        (3 * math.pi + 0.1, -math.pi + 0.1),
        (-1e-17, -1e-17),
    ],
)
def test_wrap_angle(angle: float, expected: float) -> None:
    wrapped = wrap_angle(angle)
    assert wrapped == pytest.approx(expected, abs=1e-12)
    assert -math.pi <= wrapped < math.pi


@pytest.mark.parametrize(("key", "value"), [("horizon", (0, 0.1)), ("dt", (20, 5.0))])
def test_the_horizon_names_a_bad_value(key, value):
    with pytest.raises(ValueError, match=key):
        Horizon(*value)
