"""The kinodynamic model of the paper's Eq. (1), shared by the MHE, the EKF and the MPC.

State ``x = (p_x, p_y, θ)`` [m, m, rad] in the world frame, input ``u = (v, ω)`` [m/s, rad/s]
the *commanded* forward and yaw rates (not the encoders: a robot stuck against stalks keeps its
wheels spinning), and the traction coefficients ``μ, ν`` [-]::

    ẋ = (μ·v·cos θ, μ·v·sin θ, ν·ω)                                              Eq. (1)

With ``v, ω`` held constant over a step ``dt`` the robot drives a circular arc, and the exact
discrete step is (with ``δ = ν·ω·dt`` the heading change and ``sinc(a) = sin(a)/a``)::

    p⁺ = p + μ·v·dt·sinc(δ/2)·(cos(θ + δ/2), sin(θ + δ/2)),   θ⁺ = θ + δ

which is free of the ``1/ω`` singularity of the textbook arc formula and reduces to a straight
line for ``ω = 0``. :class:`KinodynamicModel` provides it twice: as casadi functions (built once,
for the optimisers) and as numpy functions with their Jacobians (for the EKF and the tests).

:class:`SkidSteer` converts between the model input and the wheel-speed commands (paper §II.F):
``v_l,r = v/μ ∓ L·ω/2`` and back ``v = (v_l + v_r)/2, ω = (v_r − v_l)/L``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.geometry import wrap_angle

__all__ = ["Horizon", "KinodynamicModel", "SkidSteer", "wrap_angle"]

_SINC_SERIES = 1.0e-4  # [-] below this |a| the sinc uses its Taylor series (error < 1e-18)


class KinodynamicModel:
    """Eq. (1) in continuous and exact discrete form, in casadi and in numpy.

    The casadi functions (SX, built once in the constructor) are called with symbols inside the
    optimisers' problem definitions or with numbers:

    - ``continuous(x, u, mu, nu) -> xdot``: Eq. (1).
    - ``discrete(x, u, mu, nu, dt) -> x_next``: the exact arc step for constant ``u``.
    - ``discrete_jacobian(x, u, mu, nu, dt) -> (A, B, C)``: ``∂x⁺/∂x`` (3×3), ``∂x⁺/∂u`` (3×2)
      and ``∂x⁺/∂(μ, ν)`` (3×2).

    The static numpy methods compute the same maths on floats.
    """

    def __init__(self) -> None:
        x = ca.SX.sym("x", 3)
        u = ca.SX.sym("u", 2)
        mu = ca.SX.sym("mu")
        nu = ca.SX.sym("nu")
        dt = ca.SX.sym("dt")
        names = ["x", "u", "mu", "nu"]
        self.continuous = ca.Function(
            "kinodynamic_rhs", [x, u, mu, nu], [self.derivative_expr(x, u, mu, nu)], names, ["xdot"]
        )
        x_next = self.step_expr(x, u, mu, nu, dt)
        self.discrete = ca.Function(
            "kinodynamic_step", [x, u, mu, nu, dt], [x_next], [*names, "dt"], ["x_next"]
        )
        self.discrete_jacobian = ca.Function(
            "kinodynamic_step_jacobian",
            [x, u, mu, nu, dt],
            [
                ca.jacobian(x_next, x),
                ca.jacobian(x_next, u),
                ca.jacobian(x_next, ca.vertcat(mu, nu)),
            ],
            [*names, "dt"],
            ["A", "B", "C"],
        )

    @staticmethod
    def derivative_expr(x: Any, u: Any, mu: Any, nu: Any) -> Any:
        """Eq. (1) as a casadi expression: ``ẋ = (μ v cos θ, μ v sin θ, ν ω)``.

        Args:
            x: State ``(p_x, p_y, θ)`` [m, m, rad], casadi symbol or number.
            u: Commanded input ``(v, ω)`` [m/s, rad/s].
            mu: Linear traction coefficient μ [-].
            nu: Angular traction coefficient ν [-].

        Returns:
            The 3-vector ``ẋ`` [m/s, m/s, rad/s].
        """
        return ca.vertcat(mu * u[0] * ca.cos(x[2]), mu * u[0] * ca.sin(x[2]), nu * u[1])

    @staticmethod
    def step_expr(x: Any, u: Any, mu: Any, nu: Any, dt: Any) -> Any:
        """The exact arc step of Eq. (1) as a casadi expression (see the module docstring).

        Args:
            x: State ``(p_x, p_y, θ)`` [m, m, rad], casadi symbol or number.
            u: Commanded input ``(v, ω)`` [m/s, rad/s], constant over the step.
            mu: Linear traction coefficient μ [-].
            nu: Angular traction coefficient ν [-].
            dt: Step length [s].

        Returns:
            The 3-vector state after ``dt``.
        """
        half = 0.5 * nu * u[1] * dt
        series = ca.fabs(half) < _SINC_SERIES
        # the guarded denominator keeps NaN out of the unused branch and its derivatives
        safe = ca.if_else(series, 1.0, half)
        sinc = ca.if_else(series, 1.0 - half * half / 6.0, ca.sin(safe) / safe)
        chord = mu * u[0] * dt * sinc
        mid = x[2] + half
        return ca.vertcat(x[0] + chord * ca.cos(mid), x[1] + chord * ca.sin(mid), x[2] + 2.0 * half)

    @staticmethod
    def derivative(x: np.ndarray, u: np.ndarray, mu: float, nu: float) -> np.ndarray:
        """Eq. (1) in numpy.

        Args:
            x: State ``(p_x, p_y, θ)`` [m, m, rad].
            u: Commanded input ``(v, ω)`` [m/s, rad/s].
            mu: Linear traction coefficient μ [-].
            nu: Angular traction coefficient ν [-].

        Returns:
            ``ẋ`` (3,) [m/s, m/s, rad/s].
        """
        speed = mu * u[0]
        return np.array([speed * math.cos(x[2]), speed * math.sin(x[2]), nu * u[1]])

    @staticmethod
    def step(
        x: np.ndarray, u: np.ndarray | Sequence[float], mu: float, nu: float, dt: float
    ) -> np.ndarray:
        """The exact arc step of Eq. (1) in numpy; θ is not wrapped.

        Args:
            x: State ``(p_x, p_y, θ)`` [m, m, rad].
            u: Commanded input ``(v, ω)`` [m/s, rad/s], constant over the step.
            mu: Linear traction coefficient μ [-].
            nu: Angular traction coefficient ν [-].
            dt: Step length [s].

        Returns:
            The state after ``dt``, (3,).
        """
        half = 0.5 * nu * u[1] * dt
        chord = mu * u[0] * dt * _sinc(half)
        mid = x[2] + half
        return np.array(
            [x[0] + chord * math.cos(mid), x[1] + chord * math.sin(mid), x[2] + 2.0 * half]
        )

    @staticmethod
    def linearise(
        x: np.ndarray, u: np.ndarray | Sequence[float], mu: float, nu: float, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The exact step and its Jacobians in one pass (the EKF's prediction needs all three).

        Args:
            x: State ``(p_x, p_y, θ)`` [m, m, rad].
            u: Commanded input ``(v, ω)`` [m/s, rad/s].
            mu: Linear traction coefficient μ [-].
            nu: Angular traction coefficient ν [-].
            dt: Step length [s].

        Returns:
            ``(x⁺, A, B)``: the state after ``dt`` (θ not wrapped), ``∂x⁺/∂x`` (3, 3) and
            ``∂x⁺/∂u`` (3, 2), equal to :meth:`step`, :meth:`jacobian_state` and
            :meth:`jacobian_input`.
        """
        half = 0.5 * nu * u[1] * dt
        sinc = _sinc(half)
        base = mu * u[0] * dt
        chord = base * sinc
        mid = x[2] + half
        c, s = math.cos(mid), math.sin(mid)
        d_half = 0.5 * nu * dt
        d_sinc = _sinc_derivative(half)
        x_next = np.array([x[0] + chord * c, x[1] + chord * s, x[2] + 2.0 * half])
        a = np.array([[1.0, 0.0, -chord * s], [0.0, 1.0, chord * c], [0.0, 0.0, 1.0]])
        b = np.array(
            [
                [mu * dt * sinc * c, base * (d_sinc * c - sinc * s) * d_half],
                [mu * dt * sinc * s, base * (d_sinc * s + sinc * c) * d_half],
                [0.0, 2.0 * d_half],
            ]
        )
        return x_next, a, b

    @staticmethod
    def jacobian_state(x: np.ndarray, u: np.ndarray, mu: float, nu: float, dt: float) -> np.ndarray:
        """``A = ∂x⁺/∂x`` of the exact step (the EKF's F); see :meth:`linearise`."""
        return KinodynamicModel.linearise(x, u, mu, nu, dt)[1]

    @staticmethod
    def jacobian_input(x: np.ndarray, u: np.ndarray, mu: float, nu: float, dt: float) -> np.ndarray:
        """``B = ∂x⁺/∂u`` of the exact step (maps input noise into the EKF's Q); see
        :meth:`linearise`."""
        return KinodynamicModel.linearise(x, u, mu, nu, dt)[2]


def _sinc(a: float) -> float:
    """``sin(a)/a``, with its series near 0."""
    return 1.0 - a * a / 6.0 if abs(a) < _SINC_SERIES else math.sin(a) / a


def _sinc_derivative(a: float) -> float:
    """``d/da sin(a)/a = (a cos a − sin a)/a²``, with its series near 0."""
    return -a / 3.0 if abs(a) < _SINC_SERIES else (a * math.cos(a) - math.sin(a)) / (a * a)


@dataclass(frozen=True)
class Horizon:
    """The MPC's prediction horizon, ``steps`` (N) of ``dt`` each, on which every reference is
    sampled. No defaults: :class:`~cropnav_gym.stack.control.mpc.MpcConfig` owns the values
    (``horizon``, ``dt``) and hands them out as ``MpcConfig.prediction``."""

    steps: int  # [-] N
    dt: float  # [s] step

    def __post_init__(self) -> None:
        if isinstance(self.steps, bool) or not isinstance(self.steps, int):
            raise ValueError(f"horizon: must be an integer, got {self.steps!r}")
        if not 1 <= self.steps <= 200:
            raise ValueError(f"horizon: must be in [1, 200], got {self.steps}")
        check_range("dt", self.dt, 0.01, 1.0)


@dataclass(frozen=True)
class SkidSteer:
    """Conversion between the model input ``(v, ω)`` and the wheel-speed commands (§II.F).

    The MPC plans the body velocity it wants and commands ``v_l,r = v/μ ∓ L·ω/2`` so that the
    body really drives at ``μ·(v/μ) = v`` (paper §II.F divides only ``v`` by μ); the MHE and
    EKF read the commanded wheel speeds back as ``v = (v_l + v_r)/2, ω = (v_r − v_l)/L``. The
    two are inverse for ``μ = 1``; for any μ, ``command`` of ``wheel_speeds(v, ω, μ)`` is
    ``(v/μ, ω)``.
    """

    # [m] L, the distance between the left and right tracks; no default here: the robot's
    # facts have one owner (the stack's AgentConfig.track_width)
    track_width: float

    def __post_init__(self) -> None:
        check_range("track_width", self.track_width, 0.0, 10.0, low_open=True)

    def wheel_speeds(self, v: Any, omega: Any, mu: Any = 1.0) -> tuple[Any, Any]:
        """Left and right wheel-speed commands for a wanted body velocity.

        Plain arithmetic: works on floats, numpy arrays and casadi symbols (the MPC uses it as a
        constraint). The caller keeps μ away from 0 (the MPC floors μ̂).

        Args:
            v: Wanted forward speed [m/s].
            omega: Yaw-rate command [rad/s].
            mu: Linear traction coefficient μ [-], > 0.

        Returns:
            ``(v_l, v_r)`` [m/s].
        """
        half = 0.5 * self.track_width * omega
        return v / mu - half, v / mu + half

    def command(self, v_left: Any, v_right: Any) -> tuple[Any, Any]:
        """The model input of Eq. (1) from the commanded wheel speeds.

        Args:
            v_left: Left wheel-speed command [m/s].
            v_right: Right wheel-speed command [m/s].

        Returns:
            ``(v, ω)`` [m/s, rad/s].
        """
        return 0.5 * (v_left + v_right), (v_right - v_left) / self.track_width
