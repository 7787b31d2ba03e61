"""The unified model predictive controller of the paper's Eq. (3), for every navigation mode.

It tracks a reference of ``N + 1`` states from :mod:`cropnav_gym.stack.reference` with the
kinodynamic model of Eq. (1). Its decision is the body velocity ``u = (v, ω)`` the robot should
drive; the wheels are then commanded ``v_l,r = v/μ̂ ∓ L·ω/2`` (paper §II.F), so the model's
translation ``μ·(v/μ̂)`` is ``v`` and its rotation ``ν̂·ω``. Every wheel command is kept within
``±v_max``, which with μ̂ and the parameters fixed over the horizon is a linear constraint on
``(v, ω)``::

    min  Σ_{i<N} ‖x_i − x_i^r‖²_Q + ‖u_i − u_i^r‖²_R + ‖x_N − x_N^r‖²_{Q_N}          Eq. (3)
    s.t. x_0 = x̂,  x_{i+1} = f(x_i, u_i),  −v_max ≤ v_i/μ̂ ∓ L·ω_i/2 ≤ v_max

Two solvers of the same problem, chosen by :attr:`MpcConfig.solver`, each warm-started from
the previous solution shifted by one step and tried in the stack's one solver policy
(:class:`~cropnav_gym.stack.solvers.fallback.FallbackNlp`):

- ``"condensed"`` (the default): :mod:`~cropnav_gym.stack.control.mpc_sqp`, an SQP in the
  wheel commands with the states eliminated, where the wheel limit is a box, so every QP is
  feasible; numba-compiled. A solve that does not converge within ``max_iter`` is retried
  once from the reference inputs with ``4·max_iter`` iterations (``"condensed-cold"``).
  Every step of it is bounded, so is its time.
- ``"casadi"``: the problem built once in casadi (multiple shooting), ``sqpmethod`` over
  ``qrqp``, then IPOPT (capped in iterations and wall time) from the same warm start; to
  compare against.

An attempt fails when it raised, reported failure, gave a non-finite output or violated a wheel
limit. When every attempt failed, or the input is not finite, the controller's safe result is
the previous plan's next input if there is one, else a stop.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numba
import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.stack.control.mpc_sqp import MpcSqpCall
from cropnav_gym.stack.model import Horizon, KinodynamicModel, SkidSteer
from cropnav_gym.stack.solvers.casadi_call import BufferedCall
from cropnav_gym.stack.solvers.fallback import Attempt, FallbackNlp, SolverCall

logger = logging.getLogger(__name__)


# The per-solve bookkeeping around the solver, compiled: a dozen numpy calls on 60-element
# vectors cost more than the condensed solve itself.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _fill_parameters(
    params: np.ndarray,
    state: np.ndarray,
    ref_states: np.ndarray,
    ref_inputs: np.ndarray,
    mu: float,
    nu: float,
) -> bool:
    """Write ``[x̂, vec(X^r), vec(U^r), μ̂, ν̂]`` into ``params``; whether all are finite."""
    at = 0
    for a in range(3):
        params[at] = state[a]
        at += 1
    for k in range(ref_states.shape[0]):
        for a in range(3):
            params[at] = ref_states[k, a]
            at += 1
    for k in range(ref_inputs.shape[0]):
        for a in range(2):
            params[at] = ref_inputs[k, a]
            at += 1
    params[at], params[at + 1] = mu, nu
    for value in params:  # noqa: SIM110 (a plain loop compiles to a tight one)
        if not math.isfinite(value):
            return False
    return True


@_jit
def _shift_guess(guess: np.ndarray, previous: np.ndarray, params: np.ndarray) -> None:
    """The previous solution shifted by one step, its last step repeated, from the new state;
    its headings moved by whole turns onto the new state's branch."""
    n = (params.shape[0] - 8) // 5
    n_x = 3 * (n + 1)
    for i in range(n_x - 3):
        guess[i] = previous[i + 3]
    for i in range(n_x - 3, n_x):
        guess[i] = previous[i]
    for i in range(n_x, n_x + 2 * n - 2):
        guess[i] = previous[i + 2]
    guess[n_x + 2 * n - 2] = previous[n_x + 2 * n - 2]
    guess[n_x + 2 * n - 1] = previous[n_x + 2 * n - 1]
    turns = round((params[2] - guess[5]) / (2.0 * math.pi))
    if turns != 0.0:
        for k in range(n + 1):
            guess[3 * k + 2] += 2.0 * math.pi * turns
    for a in range(3):
        guess[a] = params[a]


@_jit
def _wheels_within(
    solution: np.ndarray, n_x: int, mu: float, half_track: float, limit: float
) -> bool:
    """Whether every planned wheel command ``|v/μ| + |L·ω/2|`` is within ``limit`` (+1e-6)."""
    for i in range(n_x, solution.shape[0], 2):
        if abs(solution[i]) / mu + half_track * abs(solution[i + 1]) > limit + 1e-6:
            return False
    return True


SOLVERS = ("condensed", "casadi")  # MpcConfig.solver's values


@dataclass(frozen=True)
class MpcConfig:
    """Horizon, weights and limits of Eq. (3).

    The robot's facts (track width L, wheel limit v_max) are not here: the stack's
    ``AgentConfig`` owns them and gives them to :class:`Mpc` at construction. The horizon is
    owned here and given to the reference generators (:attr:`prediction`).
    """

    horizon: int = 20  # [-] N
    dt: float = 0.1  # [s] step of the horizon
    q: tuple[float, float, float] = (8.0, 8.0, 1.0)  # Q: x, y [1/m²], θ [1/rad²]
    q_terminal: tuple[float, float, float] = (16.0, 16.0, 2.0)  # Q_N
    r: tuple[float, float] = (1.0, 0.1)  # R: v [s²/m²], ω [s²/rad²]
    # The MPC plans with μ̂, ν̂ but no less than these: stuck, μ̂ ≈ 0 says the wheels move
    # nothing, and a plan under that model is arbitrary (full power into the stalks); v/μ̂ in
    # the wheel limit is unbounded as μ̂ → 0.
    mu_floor: float = 0.5  # [-]
    nu_floor: float = 0.3  # [-]
    # "condensed" (the structured SQP, default) or "casadi" (sqpmethod, then IPOPT): see the
    # module docstring. Both solve Eq. (3) as written; they agree to their tolerances.
    solver: str = "condensed"
    max_iter: int = 8  # [-] SQP iterations per solve (the condensed cold retry: 4x)
    # [-] the condensed solver's convergence test, on the projected gradient of half the cost
    # in the wheel commands (casadi's sqpmethod's default tol_du is the same 1e-6): an input
    # within ≈ 1e-5 m/s of the optimum, below any wheel's resolution
    tol: float = 1.0e-6
    # Bounds on the time one solve can take on degenerate data (an active-set QP can cycle
    # through its default 1000 iterations, ≈ 0.1 s each SQP iteration): a solve that hits one
    # has failed, and the fallback takes over.
    qp_max_iter: int = 200  # [-] active-set iterations of one QP (qrqp)
    ipopt_max_iter: int = 100  # [-] iterations of the IPOPT fallback
    ipopt_max_time: float = 0.2  # [s] wall time of the IPOPT fallback

    def __post_init__(self) -> None:
        Horizon(self.horizon, self.dt)  # which checks both
        for name in ("q", "q_terminal", "r"):
            if any(not math.isfinite(w) or w < 0.0 for w in getattr(self, name)):
                raise ValueError(f"{name}: weights must be finite and >= 0")
        if min(self.r) <= 0.0:
            raise ValueError("r: input weights must be > 0 (R positive definite)")
        check_range("mu_floor", self.mu_floor, 0.01, 1.0)
        check_range("nu_floor", self.nu_floor, 0.01, 1.0)
        if self.solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {SOLVERS}, got {self.solver!r}")
        check_range("tol", self.tol, 0.0, 1.0e-2, low_open=True)
        if not 1 <= self.max_iter <= 100:
            raise ValueError(f"max_iter: must be in [1, 100], got {self.max_iter}")
        if not 1 <= self.qp_max_iter <= 10_000:
            raise ValueError(f"qp_max_iter: must be in [1, 10000], got {self.qp_max_iter}")
        if not 1 <= self.ipopt_max_iter <= 10_000:
            raise ValueError(f"ipopt_max_iter: must be in [1, 10000], got {self.ipopt_max_iter}")
        check_range("ipopt_max_time", self.ipopt_max_time, 0.0, 60.0, low_open=True)

    @property
    def prediction(self) -> Horizon:
        """The horizon (N steps of dt) the references are sampled on."""
        return Horizon(self.horizon, self.dt)


@dataclass(frozen=True)
class MpcSolution:
    """The first input of the optimal plan and how it was obtained."""

    v: float  # [m/s] body speed to drive
    omega: float  # [rad/s] yaw-rate command
    wheels: tuple[float, float]  # (v_l, v_r) wheel-speed commands [m/s], within ±v_max
    states: np.ndarray  # (N + 1, 3) predicted states
    solver: str  # the accepted attempt ("condensed", "condensed-cold"; "sqp", "ipopt"),
    # or the safe result: "previous" or "stop"
    solve_time: float  # [s]
    # the primary solver's return status ("converged", "max_iter", ...; casadi's own with
    # mpc.solver: casadi; "raised"), "not run" when the input was not finite
    status: str = "not run"


class Mpc:
    """Build once, then :meth:`solve` every control step.

    Args:
        config: Horizon, weights, floors and solver caps.
        skid: The robot's skid-steer conversion (its track width L).
        wheel_speed_max: [m/s] v_max, the limit of every wheel command.
    """

    def __init__(
        self, config: MpcConfig | None = None, *, skid: SkidSteer, wheel_speed_max: float
    ) -> None:
        self.config = cfg = config or MpcConfig()
        check_range("wheel_speed_max", wheel_speed_max, 0.01, 10.0)
        self.skid = skid
        self.wheel_speed_max = wheel_speed_max
        n = cfg.horizon
        self._n_x = 3 * (n + 1)
        self._mu_at = 3 + 3 * (n + 1) + 2 * n  # index of μ̂ in the parameter vector (then ν̂)
        attempts = (
            self._condensed_attempts() if cfg.solver == "condensed" else self._casadi_attempts()
        )
        self.nlp = FallbackNlp("MPC", attempts, self._within_limits)
        self._primary = attempts[0].name
        vmax = wheel_speed_max
        args = self.nlp.args  # every attempt starts from these: set the constant bounds once
        args["lbx"][:] = -np.inf  # no bounds on the variables
        args["ubx"][:] = np.inf
        args["lbg"][:] = np.r_[np.zeros(self._n_x), np.full(2 * n, -vmax)]
        args["ubg"][:] = np.r_[np.zeros(self._n_x), np.full(2 * n, vmax)]
        self.reset()
        if cfg.solver == "condensed" and not Mpc._kernels_loaded:
            Mpc._kernels_loaded = True
            self._load_kernels()

    #: Whether this process has loaded the condensed solver's compiled kernels.
    _kernels_loaded: ClassVar[bool] = False

    def _load_kernels(self) -> None:
        """Loads the compiled kernels of a solve (from numba's cache, or compiles them) at
        construction, so that a first solve is not a tenth of a second: two solves, cold and
        warm-started, of a throwaway controller that shares no buffer with this one."""
        n = self.config.horizon
        spare = Mpc(self.config, skid=self.skid, wheel_speed_max=self.wheel_speed_max)
        states = np.zeros((n + 1, 3))
        states[:, 0] = np.linspace(0.0, 0.5 * n * self.config.dt, n + 1)
        inputs = np.tile([0.5, 0.0], (n, 1))
        for _ in range(2):
            spare.solve(np.zeros(3), states, inputs, 1.0, 1.0)

    def _condensed_attempts(self) -> list[Attempt]:
        """The structured SQP, then the same from the reference inputs with more iterations."""
        cfg = self.config
        n, n_x = cfg.horizon, self._n_x

        def call(max_iter: int) -> MpcSqpCall:
            return MpcSqpCall(
                n, cfg.dt, cfg.q, cfg.q_terminal, cfg.r, self.skid.track_width,
                self.wheel_speed_max, cfg.tol, max_iter, cfg.qp_max_iter,
            )  # fmt: skip

        def from_reference(args: dict[str, np.ndarray]) -> None:
            reference_inputs = args["p"][3 + n_x : 3 + n_x + 2 * n]
            args["x0"][n_x:] = reference_inputs

        return [
            Attempt("condensed", call(cfg.max_iter)),
            Attempt("condensed-cold", call(4 * cfg.max_iter), prepare=from_reference),
        ]

    def _casadi_attempts(self) -> list[Attempt]:
        """Eq. (3) in casadi (multiple shooting): sqpmethod over qrqp, then IPOPT."""
        cfg = self.config
        n = cfg.horizon
        opti_x = ca.SX.sym("x", 3, n + 1)
        opti_u = ca.SX.sym("u", 2, n)
        x0 = ca.SX.sym("x0", 3)
        x_ref = ca.SX.sym("x_ref", 3, n + 1)
        u_ref = ca.SX.sym("u_ref", 2, n)
        mu = ca.SX.sym("mu")
        nu = ca.SX.sym("nu")
        q = ca.diag(ca.DM(cfg.q))
        q_n = ca.diag(ca.DM(cfg.q_terminal))
        r = ca.diag(ca.DM(cfg.r))
        cost: Any = 0  # a casadi expression from the first term on
        gaps = [opti_x[:, 0] - x0]
        wheels = []
        for i in range(n):
            dx = opti_x[:, i] - x_ref[:, i]
            du = opti_u[:, i] - u_ref[:, i]
            cost += ca.mtimes([dx.T, q, dx]) + ca.mtimes([du.T, r, du])
            # μ is folded into the command v/μ̂, so the body translates at v (see the docstring)
            step = KinodynamicModel.step_expr(opti_x[:, i], opti_u[:, i], 1.0, nu, cfg.dt)
            gaps.append(opti_x[:, i + 1] - step)
            left, right = self.skid.wheel_speeds(opti_u[0, i], opti_u[1, i], mu)
            wheels += [left, right]
        dx = opti_x[:, n] - x_ref[:, n]
        cost += ca.mtimes([dx.T, q_n, dx])
        variables = ca.vertcat(ca.vec(opti_x), ca.vec(opti_u))
        params = ca.vertcat(x0, ca.vec(x_ref), ca.vec(u_ref), mu, nu)
        constraints = ca.vertcat(*gaps, *wheels)
        nlp: dict[str, ca.SX] = {"x": variables, "p": params, "f": cost, "g": constraints}
        quiet = {"print_time": False, "error_on_fail": False}
        self._sqp = ca.nlpsol(
            "mpc_sqp",
            "sqpmethod",
            nlp,
            {
                **quiet,
                "qpsol": "qrqp",
                "qpsol_options": {
                    "print_iter": False,
                    "print_header": False,
                    "error_on_fail": False,
                    "max_iter": cfg.qp_max_iter,
                },
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "max_iter": cfg.max_iter,
            },
        )
        self._ipopt = ca.nlpsol(
            "mpc_ipopt",
            "ipopt",
            nlp,
            {
                **quiet,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "max_iter": cfg.ipopt_max_iter,
                    "max_wall_time": cfg.ipopt_max_time,
                },
            },
        )
        return [
            Attempt("sqp", BufferedCall(self._sqp)),
            Attempt("ipopt", BufferedCall(self._ipopt)),
        ]

    def reset(self) -> None:
        self._guess: np.ndarray | None = None
        self._plan: np.ndarray | None = None  # (N, 2) inputs of the last good solution
        self._plan_mu = 1.0  # the μ̂ that plan was made for
        self._plan_age = 0
        self.nlp.reset_stats()

    @property
    def failures(self) -> int:
        """[-] Primary-solver solves since :meth:`reset` whose result was not used."""
        return self.nlp.stats[self._primary].failures

    def solve(
        self,
        state: np.ndarray,
        ref_states: np.ndarray,
        ref_inputs: np.ndarray,
        mu_hat: float,
        nu_hat: float,
    ) -> MpcSolution:
        """The input to apply now, tracking the reference from the estimated state."""
        cfg = self.config
        n = cfg.horizon
        ref_states, ref_inputs = np.asarray(ref_states), np.asarray(ref_inputs)
        if ref_states.shape != (n + 1, 3) or ref_inputs.shape != (n, 2):
            raise ValueError(
                f"reference: expected states ({n + 1}, 3) and inputs ({n}, 2) for horizon {n}, "
                f"got {ref_states.shape} and {ref_inputs.shape}"
            )
        began = time.perf_counter()
        mu = max(float(mu_hat), cfg.mu_floor)
        nu = max(float(nu_hat), cfg.nu_floor)
        args = self.nlp.args
        finite = _fill_parameters(args["p"], state, ref_states, ref_inputs, mu, nu)
        if not finite:
            return self._fallback(began, "non-finite input")
        guess = args["x0"]
        if self._guess is None:  # no previous solution: the reference from the new state
            n_x = self._n_x
            guess[:] = args["p"][3 : 3 + n_x + 2 * n]
            guess[:3] = args["p"][:3]
        else:
            _shift_guess(guess, self._guess, args["p"])
        outcome = self.nlp.solve()
        try:
            status = str(self.nlp.attempts[0].call.stats().get("return_status", ""))
        except RuntimeError:  # a casadi solver that raised has no statistics
            status = "raised"
        if outcome.call is None or outcome.solver is None:  # both None together
            return self._fallback(began, "both solvers failed", status)
        return self._accept(outcome.call.res["x"].copy(), outcome.solver, began, mu, status)

    def _within_limits(self, call: SolverCall) -> bool:
        """Whether a (finite) solution keeps every wheel command within ±v_max under the μ̂
        it was solved for."""
        mu = call.args["p"][self._mu_at]
        half_track = 0.5 * self.skid.track_width
        return _wheels_within(call.res["x"], self._n_x, mu, half_track, self.wheel_speed_max)

    def _accept(
        self, solution: np.ndarray, name: str, began: float, mu: float, status: str
    ) -> MpcSolution:
        n = self.config.horizon
        self._guess = solution
        us = solution[self._n_x :].reshape(n, 2)
        # the plan's inputs are body velocities under this μ̂: its wheel speeds need the same μ̂
        self._plan, self._plan_age, self._plan_mu = us, 0, mu
        v, omega = float(us[0, 0]), float(us[0, 1])
        return MpcSolution(
            v=v,
            omega=omega,
            wheels=self._wheel_command(v, omega, mu),
            states=solution[: self._n_x].reshape(n + 1, 3),
            solver=name,
            solve_time=time.perf_counter() - began,
            status=status,
        )

    def _fallback(self, began: float, why: str, status: str = "not run") -> MpcSolution:
        logger.debug("MPC fallback: %s", why)
        n = self.config.horizon
        self._guess = None
        if self._plan is not None and self._plan_age + 1 < n:
            self._plan_age += 1
            v, omega = (float(c) for c in self._plan[self._plan_age])
            name, mu = "previous", self._plan_mu
        else:
            v, omega, name, mu = 0.0, 0.0, "stop", 1.0
        return MpcSolution(
            v=v,
            omega=omega,
            wheels=self._wheel_command(v, omega, mu),
            states=np.full((n + 1, 3), np.nan),
            solver=name,
            solve_time=time.perf_counter() - began,
            status=status,
        )

    def _wheel_command(self, v: float, omega: float, mu: float) -> tuple[float, float]:
        limit = self.wheel_speed_max
        left, right = self.skid.wheel_speeds(v, omega, mu)
        return (min(max(left, -limit), limit), min(max(right, -limit), limit))
