"""Moving-horizon estimation of the pose and the traction parameters (paper Eq. (1)–(2)).

The MHE runs at the GNSS rate. Each call adds one epoch (a GNSS fix, a compass reading and the
mean commanded input since the previous epoch) to a window of ``N + 1`` epochs and solves::

    min_{x_k..x_{k+N}, m}  ‖x_k − x̃_k‖²_Px + ‖m − m̃‖²_Pm
                           + Σ_i ‖y_i − h(x_i, z_i, Δθ)‖²_Pw,i                     Eq. (2)
    s.t.  x_{i+1} = f(x_i, u_i, μ, ν, dt_i)   (exact arc step of Eq. (1)),
          μ, ν ∈ [0, 1],   Δθ ∈ [−π, π)

with ``m = (μ, ν, Δθ)`` constant over the window and the residual of the paper's measurement
model ``y − h = (p_x − z_x, p_y − z_y, θ − (z_θ + Δθ))``.

Interface::

    mhe = Mhe(MheConfig())
    mhe.reset()                      # or reset(x0=(p_x, p_y, θ)) when the pose is known
    estimate = mhe.update(z_gnss=(east, north), gnss_std=std, gnss_fix=fix,
                          z_compass=heading, u_mean=(v, ω), dt=0.2)
    estimate.state, estimate.mu, estimate.nu, estimate.heading_offset, estimate.success

``u_mean`` is the mean commanded ``(v, ω)`` over the interval since the previous call (the
model input of Eq. (1), see :class:`cropnav_gym.stack.model.SkidSteer`) and ``dt`` its length;
both are ignored on the first call. A missing fix (``z_gnss=None``, ``gnss_fix=0`` or a
non-finite value) or a missing compass reading only removes that residual: the window keeps its
epoch grid, so the call rate stays the GNSS rate through dropouts.

Design choices:

- **Heading wrap.** States keep a continuous (unwrapped) heading inside the window. Before each
  solve every compass reading (wrapped to ``[−π, π)``) is unwrapped to within π of the warm
  start's ``θ_i − Δθ``, so the heading residual stays the paper's plain quadratic (sin/cos
  residuals would work too, but are not quadratic and lose curvature near ±π). The window is
  shifted by whole turns to keep its first heading in ``[−π, π)``; reported angles are wrapped.
- **Δθ ∈ [−π, π).** The decision variable is bounded to within π of its prior ``Δθ̃`` (itself in
  ``[−π, π)``) and the result is wrapped: this removes the 2π ambiguity as the paper's bound does
  but never lets the bound bind at the ±π seam.
- **Weights.** ``Pw`` per epoch: the GNSS weight is ``1/σ²`` with ``σ`` the receiver's reported
  std, floored at ``gnss_std_min`` and inflated by fix quality (RTK × 2, float and single × 3 by
  default: a receiver under canopy reports an optimistic std while a slow multipath bias grows,
  and a missing fix weighs 0); the compass weight is ``1/compass_std²``. ``Px``/``Pm`` are fixed
  diagonal arrival weights: loose on μ and ν (0.1) so that a stuck robot shows within a window,
  tight on Δθ (0.005 rad per epoch) because the offset is an episode constant, which keeps the
  canopy's GNSS bias from dragging it.
- **Initialisation.** While the window is still filling (the first ``N`` epochs) the problem is
  full-information estimation from a weak prior: the first fix (or ``x0``), the compass with
  ``Δθ = offset_init``, the nominal μ, ν. Once the fixes are ``course_init_distance`` apart the
  course over ground re-seeds the warm start's Δθ if it disagrees by more than π/4 (a compass
  mounted backwards would otherwise trap the local solver in μ = 0). Once full, the arrival
  cost is the paper's: ``x̃_k`` the previous solution's state at the new window start, ``m̃``
  the previous ``m``.
- **Inputs.** ``u_i`` is the mean commanded ``(v, ω)`` between two epochs, as Eq. (1) uses
  commands, not encoders; the motors' lag (≈ 0.1 s) is not modelled.
- **Transcription.** By default (``transcription="single"``) the decision variables are ``x_k``
  and ``m``, the later states the dynamics substituted (single shooting); ``"multiple"`` makes
  every ``x_i`` a variable. Both are built once in casadi
  (:mod:`~cropnav_gym.stack.estimation.mhe_nlp`).
- **Solvers.** The primary, warm-started from the previous solution shifted by one epoch, is
  chosen by ``MheConfig.solver``: ``"condensed"`` (default) is the MHE's own projected Newton
  method (:mod:`~cropnav_gym.stack.estimation.mhe_newton`; single shooting only),
  ``"casadi"`` casadi's ``sqpmethod`` over ``qrqp`` (exact Hessian, multipliers warm-started
  too). Either is tried in the stack's one solver policy
  (:class:`~cropnav_gym.stack.solvers.fallback.FallbackNlp`): a solve fails when the solver
  says so, raises, returns non-finite values, violates the bounds or the dynamics; then IPOPT
  (silent) solves from the same warm start; if that fails too the estimate is the prediction
  of the previous one through Eq. (1) with ``success=False`` and ``solver="prediction"``. No
  solve failure ever raises, and none runs unbounded: the primary and its QPs and IPOPT have
  iteration caps, IPOPT a wall-time cap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal, cast

import numba
import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.geometry import wrap_angle_compiled
from cropnav_gym.stack.estimation.mhe_newton import MheNewtonCall
from cropnav_gym.stack.estimation.mhe_nlp import (
    build_nlp,
    feasible,
    fill_problem,
    ipopt_solver,
    sqp_solver,
)
from cropnav_gym.stack.model import KinodynamicModel, wrap_angle
from cropnav_gym.stack.solvers.arc import sinc_pair
from cropnav_gym.stack.solvers.casadi_call import BufferedCall
from cropnav_gym.stack.solvers.fallback import Attempt, FallbackNlp, SolverCall, all_finite

__all__ = ["Mhe", "MheConfig", "MheEstimate"]

_TWO_PI = 2.0 * math.pi

SolverName = Literal["condensed", "sqp", "ipopt", "prediction", "none"]
Transcription = Literal["single", "multiple"]
MheSolver = Literal["condensed", "casadi"]
SOLVERS = ("condensed", "casadi")  # MheConfig.solver's values


# The window's bookkeeping around the solve, compiled (:meth:`Mhe.update`): some forty numpy
# calls on arrays of a dozen numbers each cost more than the condensed solve itself. The
# arithmetic is that of the numpy it replaced (KinodynamicModel.step, wrap_angle, np.clip).
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _advance_window(
    first: bool,
    states: np.ndarray,
    m_previous: np.ndarray,
    command: tuple[float, float, float],
    fix: tuple[float, float, float, float],
    compass: tuple[float, float, float],
    u: np.ndarray,
    dts: np.ndarray,
    z: np.ndarray,
    w_gnss: np.ndarray,
    w_compass: np.ndarray,
    lam_g: np.ndarray,
    x_prior: np.ndarray,
    guess: np.ndarray,
) -> None:
    """The new epoch into the window, and the warm start ``guess`` from the last solution.

    After the first epoch the inputs ``u``, ``dts`` and the multipliers ``lam_g`` shift by one
    interval, the new interval's ``command`` ``(v, ω, dt)`` enters, and the guess is the last
    solution's ``states`` shifted with its newest state stepped by Eq. (1) under
    ``m_previous``'s μ, ν. The measurements shift by one epoch and the new one enters: ``fix``
    ``(present, east, north, weight)`` (not present: the previous position repeated) and
    ``compass`` ``(present, heading, weight)`` (not present: 0 with weight 0). The guess's
    and the prior's headings then move by whole turns so that the first lies within π of 0.
    """
    if first:
        guess[:] = states
    else:
        v, omega, dt = command
        u[:-1] = u[1:]
        u[-1, 0], u[-1, 1] = v, omega
        dts[:-1] = dts[1:]
        dts[-1] = dt
        guess[:-1] = states[1:]
        newest = states[-1]
        half = 0.5 * m_previous[1] * omega * dt  # Eq. (1)'s arc step (KinodynamicModel.step)
        chord = m_previous[0] * v * dt * sinc_pair(half)[0]
        mid = newest[2] + half
        guess[-1, 0] = newest[0] + chord * math.cos(mid)
        guess[-1, 1] = newest[1] + chord * math.sin(mid)
        guess[-1, 2] = newest[2] + 2.0 * half
        if lam_g.size:
            lam_g[:-3] = lam_g[3:]
            lam_g[-3:] = 0.0
    z[:-1] = z[1:]
    w_gnss[:-1] = w_gnss[1:]
    w_compass[:-1] = w_compass[1:]
    if fix[0]:
        z[-1, 0], z[-1, 1] = fix[1], fix[2]
    else:
        z[-1, 0], z[-1, 1] = z[-2, 0], z[-2, 1]
    z[-1, 2] = compass[1] if compass[0] else 0.0
    w_gnss[-1] = fix[3]
    w_compass[-1] = compass[2] if compass[0] else 0.0
    turns = np.rint(guess[0, 2] / _TWO_PI)  # round(): to the nearest, halves to even
    if turns != 0.0:
        for i in range(guess.shape[0]):
            guess[i, 2] -= turns * _TWO_PI
        x_prior[2] -= turns * _TWO_PI


@_jit
def _pose_problem(
    guess: np.ndarray,
    m_guess: np.ndarray,
    x_arrival: np.ndarray,
    m_arrival: np.ndarray,
    arrival: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
) -> tuple[float, float]:
    """The arrival cost's centre ``arrival`` (``x_arrival``, ``m_arrival``'s μ, ν and its Δθ
    wrapped), ``m_guess``'s Δθ within π of it, and Δθ's bounds in ``lbx``, ``ubx`` (within π
    of its prior: the paper's [−π, π) without a bound at the ±π seam); returns the guess's
    first position, the window-local frame's origin."""
    offset_prior = wrap_angle_compiled(m_arrival[2])
    m_guess[2] = offset_prior + wrap_angle_compiled(m_guess[2] - offset_prior)
    arrival[0], arrival[1], arrival[2] = x_arrival[0], x_arrival[1], x_arrival[2]
    arrival[3], arrival[4], arrival[5] = m_arrival[0], m_arrival[1], offset_prior
    lbx[-1] = offset_prior - math.pi
    ubx[-1] = offset_prior + math.pi
    return guess[0, 0], guess[0, 1]


@_jit
def _place_solution(states: np.ndarray, m: np.ndarray, origin: tuple[float, float]) -> None:
    """The window's ``states`` back from the window-local frame (``origin`` added) and ``m``'s
    μ, ν clipped to [0, 1] as ``np.clip`` does, its Δθ wrapped, in place."""
    for i in range(states.shape[0]):
        states[i, 0] += origin[0]
        states[i, 1] += origin[1]
    for k in range(2):
        value = m[k]
        value = value if math.isnan(value) or value > 0.0 else 0.0
        m[k] = value if math.isnan(value) or value < 1.0 else 1.0
    m[2] = wrap_angle_compiled(m[2])


@dataclass(frozen=True)
class MheConfig:
    """Horizon, weights, bounds and solver options of the MHE (Eq. (2))."""

    horizon: int = 10  # [-] N: intervals in the window (N + 1 epochs; 2 s at 5 Hz)
    transcription: Transcription = "single"  # "single": x_k, m; "multiple": every x_i (slower)
    # "condensed" (default): the numba Newton method of stack/estimation/mhe_newton.py, then
    # IPOPT; "casadi": casadi's sqpmethod over qrqp, then IPOPT, to compare against. Both
    # solve Eq. (2) as written, to their tolerances.
    solver: MheSolver = "condensed"
    mu_init: float = 0.97  # [-] prior μ before any data (the robot's nominal on soil)
    nu_init: float = 0.85  # [-] prior ν before any data
    offset_init: float = 0.0  # [rad] prior compass offset Δθ before any data
    course_init_distance: float = 0.5  # [m] travel that lets the GNSS course seed Δθ (warm start)
    gnss_std_min: float = 0.02  # [m] floor on the receiver's reported per-axis std
    std_scale_single: float = 3.0  # [-] reported std × this for a single-point fix
    std_scale_float: float = 3.0  # [-] reported std × this for a float fix
    std_scale_rtk: float = 2.0  # [-] reported std × this for an RTK fix
    compass_std: float = 0.03  # [rad] compass noise plus the model's heading error per epoch
    arrival_position_std: float = 0.05  # [m] Px: window-start position vs the previous solution
    arrival_heading_std: float = 0.03  # [rad] Px: window-start heading vs the previous solution
    arrival_mu_std: float = 0.1  # [-] Pm: μ vs the previous window's
    arrival_nu_std: float = 0.1  # [-] Pm: ν vs the previous window's
    arrival_offset_std: float = 0.005  # [rad] Pm: Δθ vs the previous window's (a constant)
    init_position_std: float = 1.0  # [m] prior on the first position around the first fix
    init_heading_std: float = 0.5  # [rad] prior on the first heading around compass + Δθ_init
    init_mu_std: float = 0.2  # [-] prior on μ around mu_init
    init_nu_std: float = 0.2  # [-] prior on ν around nu_init
    init_offset_std: float = 0.5  # [rad] prior on Δθ around offset_init
    sqp_max_iter: int = 15  # [-] primary iterations (SQP, or condensed Newton) before it failed
    sqp_tol: float = 1.0e-6  # [m, rad] primary stopping tolerance (gradient of the scaled cost)
    qp_max_iter: int = 100  # [-] active-set iterations of one step's QP (qrqp, or the box QP)
    # [-] the condensed solver's tolerance on the projected gradient of the scaled cost; its
    # iterations are cheap, so it stops tighter than sqp_tol: within ≈ 1e-5 of the exact
    # minimiser in μ̂, ν̂ (≈ 1e-4 at 1e-6, on the synthetic drives of test_mhe.py)
    condensed_tol: float = 1.0e-8
    ipopt_max_iter: int = 200  # [-] iterations of the IPOPT fallback
    ipopt_max_time: float = 0.2  # [s] wall time of the IPOPT fallback (degenerate windows)
    ipopt_tol: float = 1.0e-8  # [-] IPOPT's stopping tolerance

    def __post_init__(self) -> None:
        for name in ("horizon", "sqp_max_iter", "qp_max_iter", "ipopt_max_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{name}: must be an integer, got {value!r}")
        check_range("horizon", self.horizon, 1, 200)
        check_range("sqp_max_iter", self.sqp_max_iter, 1, 1000)
        check_range("qp_max_iter", self.qp_max_iter, 1, 10000)
        check_range("ipopt_max_iter", self.ipopt_max_iter, 1, 10000)
        check_range("ipopt_max_time", self.ipopt_max_time, 0.0, 60.0, low_open=True)
        if self.transcription not in ("single", "multiple"):
            raise ValueError(
                f"transcription: must be 'single' or 'multiple', got {self.transcription!r}"
            )
        if self.solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {SOLVERS}, got {self.solver!r}")
        if self.solver == "condensed" and self.transcription != "single":
            raise ValueError(
                "transcription: 'multiple' needs solver='casadi' (the condensed solver "
                "substitutes the dynamics)"
            )
        check_range("mu_init", self.mu_init, 0.0, 1.0)
        check_range("nu_init", self.nu_init, 0.0, 1.0)
        check_range("offset_init", self.offset_init, -math.pi, math.pi, high_open=True)
        check_range("gnss_std_min", self.gnss_std_min, 0.0, 100.0, low_open=True)
        check_range("course_init_distance", self.course_init_distance, 0.0, 1000.0, low_open=True)
        for name in ("std_scale_single", "std_scale_float", "std_scale_rtk"):
            check_range(name, getattr(self, name), 0.0, 1000.0, low_open=True)
        for name in (
            "compass_std",
            "arrival_position_std",
            "arrival_heading_std",
            "arrival_mu_std",
            "arrival_nu_std",
            "arrival_offset_std",
            "init_position_std",
            "init_heading_std",
            "init_mu_std",
            "init_nu_std",
            "init_offset_std",
        ):
            check_range(name, getattr(self, name), 0.0, 1.0e4, low_open=True)
        check_range("sqp_tol", self.sqp_tol, 0.0, 1.0, low_open=True)
        check_range("condensed_tol", self.condensed_tol, 0.0, 1.0, low_open=True)
        check_range("ipopt_tol", self.ipopt_tol, 0.0, 1.0, low_open=True)

    def fix_std_scale(self, fix: int) -> float:
        """The std inflation of a fix quality.

        Args:
            fix: Fix quality as the receiver reports it (1 single, 2 float, 3 RTK).

        Returns:
            The factor [-] on the reported std.
        """
        if fix >= 3:
            return self.std_scale_rtk
        return self.std_scale_float if fix == 2 else self.std_scale_single


@dataclass(frozen=True, eq=False)
class MheEstimate:
    """The MHE's output at the newest epoch."""

    state: np.ndarray  # (3,) (p_x [m], p_y [m], θ [rad] in [−π, π)) at the newest epoch
    mu: float  # [-] μ̂, the linear traction coefficient of Eq. (1)
    nu: float  # [-] ν̂, the angular traction coefficient
    heading_offset: float  # [rad] Δθ̂ in [−π, π): true heading ≈ compass + Δθ̂
    solve_time: float  # [s] wall time spent in the solver(s) this call
    solver: SolverName  # which one gave the estimate ("none": not initialised yet)
    success: bool  # False when every solver failed (or before the first fix)
    epochs: int  # [-] epochs in the window (N + 1 once full)
    window: np.ndarray  # (epochs, 3) states over the window, oldest first, θ unwrapped


class Mhe:
    """The paper's MHE (Eq. (2)): one casadi NLP built in the constructor, warm-started per call.

    Attributes:
        config: The MHE parameters.
        model: The shared kinodynamic model of Eq. (1).
    """

    def __init__(self, config: MheConfig | None = None, model: KinodynamicModel | None = None):
        """Builds the NLP and both solvers.

        Args:
            config: The MHE parameters (defaults if None).
            model: The kinodynamic model (a new one if None).
        """
        self.config = config or MheConfig()
        self.model = model or KinodynamicModel()
        cfg = self.config
        n = cfg.horizon
        nlp, window = build_nlp(self.model, n, cfg.transcription, cfg.gnss_std_min)
        ipopt = BufferedCall(
            ipopt_solver(
                nlp, max_iter=cfg.ipopt_max_iter, max_time=cfg.ipopt_max_time, tol=cfg.ipopt_tol
            )
        )
        if cfg.solver == "condensed":
            scale = 0.5 * cfg.gnss_std_min**2
            newton = MheNewtonCall(n, scale, cfg.condensed_tol, cfg.sqp_max_iter, cfg.qp_max_iter)
            primary = Attempt("condensed", newton)
        else:
            sqp = sqp_solver(
                nlp, max_iter=cfg.sqp_max_iter, tol=cfg.sqp_tol, qp_max_iter=cfg.qp_max_iter
            )
            primary = Attempt("sqp", BufferedCall(sqp))
        self.nlp = FallbackNlp("MHE", [primary, Attempt("ipopt", ipopt)], self._feasible)
        self._window = BufferedCall(window)
        args = self.nlp.args
        self._p = args["p"]
        args["lbx"][:] = -np.inf
        args["ubx"][:] = np.inf
        args["lbx"][-3:-1] = 0.0  # μ, ν ∈ [0, 1]
        args["ubx"][-3:-1] = 1.0

        def inverse_square(*stds: float) -> np.ndarray:
            return 1.0 / np.square(np.array(stds))

        position, heading = cfg.arrival_position_std, cfg.arrival_heading_std
        self._w_x_arrival = inverse_square(position, position, heading)
        self._w_m_arrival = inverse_square(
            cfg.arrival_mu_std, cfg.arrival_nu_std, cfg.arrival_offset_std
        )
        position, heading = cfg.init_position_std, cfg.init_heading_std
        self._w_x_init = inverse_square(position, position, heading)
        self._w_m_init = inverse_square(cfg.init_mu_std, cfg.init_nu_std, cfg.init_offset_std)
        self._w_compass = 1.0 / cfg.compass_std**2
        self._arrival = np.zeros(6)  # (x̃_k, m̃) of this window, world frame
        self.reset()
        if cfg.solver == "condensed" and not Mhe._kernels_loaded:
            Mhe._kernels_loaded = True
            self._load_kernels()

    #: Whether this process has loaded the condensed solver's compiled kernels.
    _kernels_loaded: ClassVar[bool] = False

    def _load_kernels(self) -> None:
        """Loads the compiled kernels of an update (from numba's cache, or compiles them) at
        construction, so that a first update is not a fifth of a second: a few epochs of a
        throwaway estimator that shares no buffer with this one."""
        spare = Mhe(self.config, KinodynamicModel())
        for epoch in range(3):
            spare.update((0.1 * epoch, 0.0), 0.02, 0.0, (0.5, 0.0), 0.2)

    def reset(
        self,
        x0: np.ndarray | tuple[float, float, float] | None = None,
        parameters: tuple[float, float, float] | None = None,
    ) -> None:
        """Forgets every epoch and starts again.

        Args:
            x0: The pose ``(p_x, p_y, θ)`` [m, m, rad] if known; otherwise the first fix and the
                compass (with ``Δθ = offset_init``) initialise the estimate.
            parameters: The prior ``(μ, ν, Δθ)`` (e.g. what was learnt before a restart); the
                configured ``mu_init``, ``nu_init``, ``offset_init`` if None.

        Raises:
            ValueError: If ``x0`` or ``parameters`` is not three finite numbers.
        """
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (3,) or not np.all(np.isfinite(x0)):
                raise ValueError(f"x0: expected 3 finite values (p_x, p_y, θ), got {x0!r}")
        cfg = self.config
        n = cfg.horizon
        self._z = np.zeros((n + 1, 3))  # raw (x, y, compass) per epoch, oldest first
        self._w_gnss_window = np.zeros(n + 1)  # [1/m²]
        self._w_compass_window = np.zeros(n + 1)  # [1/rad²]
        self._u = np.zeros((n, 2))  # mean commanded (v, ω) per interval
        self._dt = np.zeros(n)  # [s] interval lengths; 0 pads a window still filling
        self._epochs = 0  # epochs received since the start
        self._states = np.zeros((n + 1, 3))  # the latest solution, θ unwrapped
        if parameters is None:
            parameters = (cfg.mu_init, cfg.nu_init, cfg.offset_init)
        self._m = np.array(parameters, dtype=float)
        if self._m.shape != (3,) or not np.all(np.isfinite(self._m)):
            raise ValueError(f"parameters: expected 3 finite values (μ, ν, Δθ), got {parameters!r}")
        self._m_prior = self._m.copy()
        self._x_prior = np.zeros(3)
        self._w_x_prior = self._w_x_init
        self.nlp.args["lam_x0"][:] = 0.0
        self.nlp.args["lam_g0"][:] = 0.0
        self._initialised = False
        self._course_checked = False
        if x0 is not None:
            # a known heading needs no course-over-ground seed
            self._course_checked = True
            self._w_x_prior = self._w_x_arrival
            self._initialise(np.array([x0[0], x0[1], wrap_angle(float(x0[2]))]))

    def _initialise(self, x0: np.ndarray) -> None:
        self._x_prior = x0.copy()
        self._states[:] = x0
        self._initialised = True

    @property
    def initialised(self) -> bool:
        """Whether the estimate has a position (a first fix or ``x0``)."""
        return self._initialised

    def update(
        self,
        z_gnss: tuple[float, float] | np.ndarray | None,
        gnss_std: float,
        z_compass: float | None,
        u_mean: tuple[float, float] | np.ndarray,
        dt: float,
        gnss_fix: int = 3,
    ) -> MheEstimate:
        """Adds one epoch and solves Eq. (2).

        Args:
            z_gnss: The fix ``(east, north)`` [m], or None for a dropout.
            gnss_std: The receiver's reported per-axis std [m].
            z_compass: The compass heading [rad] (any wrap), or None.
            u_mean: Mean commanded ``(v, ω)`` [m/s, rad/s] since the previous call.
            dt: Time since the previous call [s], > 0 (ignored on the first call).
            gnss_fix: Fix quality (0 none, 1 single, 2 float, 3 RTK).

        Returns:
            The estimate at this epoch. Before the first fix (when no ``x0`` was given) it is
            not initialised: ``success=False``, ``solver="none"``.

        Raises:
            ValueError: If ``u_mean`` is not two finite numbers, or ``dt`` is not finite and
                > 0 after the first epoch. Solver failures never raise.
        """
        cfg = self.config
        v, omega = self._checked_input(u_mean)
        first = self._epochs == 0
        if not first and not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: must be finite and > 0 s, got {dt!r}")
        gnss_xy, w_gnss = self._gnss_residual(z_gnss, gnss_std, gnss_fix)
        compass = self._compass_reading(z_compass)

        if not self._initialised:
            if gnss_xy is None:
                return self._not_initialised()
            heading = 0.0 if compass is None else compass
            self._initialise(np.array([gnss_xy[0], gnss_xy[1], wrap_angle(heading + self._m[2])]))

        m_previous = self._m
        guess = np.empty_like(self._states)
        _advance_window(
            first, self._states, m_previous, (v, omega, float(dt)),
            (0.0, 0.0, 0.0, w_gnss) if gnss_xy is None else (1.0, *gnss_xy, w_gnss),
            (0.0, 0.0, 0.0) if compass is None else (1.0, compass, self._w_compass),
            self._u, self._dt, self._z, self._w_gnss_window, self._w_compass_window,
            self.nlp.args["lam_g0"], self._x_prior, guess,
        )  # fmt: skip
        self._epochs += 1
        # full once the first epoch of the window is one that an older solution also covered
        if self._epochs > cfg.horizon + 1:
            x_arrival, m_arrival = guess[0], m_previous
            w_x, w_m = self._w_x_arrival, self._w_m_arrival
        else:
            x_arrival, m_arrival = self._x_prior, self._m_prior
            w_x, w_m = self._w_x_prior, self._w_m_init
        m_guess = m_previous.copy()
        if not self._course_checked:
            self._course_warm_start(guess, m_guess)
        args = self.nlp.args
        arrival = self._arrival
        origin = _pose_problem(
            guess, m_guess, x_arrival, m_arrival, arrival, args["lbx"], args["ubx"]
        )
        self._fill_parameters(guess, m_guess, arrival, w_x, w_m)

        solver, solve_time, call = self._solve()
        if call is None:
            states, m = guess, m_guess
        else:
            states, m = self._window_states(call), call.res["x"][-3:].copy()
        _place_solution(states, m, origin)
        self._states, self._m = states, m
        epochs = min(self._epochs, cfg.horizon + 1)
        newest = states[-1]
        return MheEstimate(
            state=np.array([newest[0], newest[1], wrap_angle(float(newest[2]))]),
            mu=float(m[0]),
            nu=float(m[1]),
            heading_offset=float(m[2]),
            solve_time=solve_time,
            solver=solver,
            success=solver != "prediction",
            epochs=epochs,
            window=states[-epochs:].copy(),
        )

    def _course_warm_start(self, guess: np.ndarray, m_guess: np.ndarray) -> None:
        """Moves the warm start into the basin of the GNSS course, once, while the window fills.

        With a compass offset far from ``offset_init`` (a compass mounted backwards), a local
        solver started from ``Δθ = offset_init`` can settle in a spurious minimum (a robot that
        "does not move", μ = 0). Once the window's fixes are ``course_init_distance`` apart while
        commanded to drive, the course over ground minus the compass gives a Δθ guess; if it is
        more than π/4 from the current one, the warm start's headings and Δθ take it, and so
        does the first state's heading prior (compass + Δθ guess); the prior on Δθ stays.

        Args:
            guess: (N + 1, 3) warm-start states, headings updated in place.
            m_guess: Warm-start m, Δθ updated in place.
        """
        valid = np.flatnonzero(self._w_gnss_window > 0.0)
        if valid.size < 2 or self._epochs > self.config.horizon + 1:
            self._course_checked = self._epochs > self.config.horizon + 1
            return
        first, last = valid[0], valid[-1]
        dx, dy = self._z[last, :2] - self._z[first, :2]
        v_mean = float(np.mean(self._u[first:last, 0])) if last > first else 0.0
        compass = self._w_compass_window[first : last + 1] > 0.0
        if math.hypot(dx, dy) < self.config.course_init_distance or abs(v_mean) < 0.05:
            return
        if not compass.any():
            return
        self._course_checked = True
        course = math.atan2(dy, dx) + (0.0 if v_mean > 0.0 else math.pi)
        readings = self._z[first : last + 1, 2][compass]
        heading = math.atan2(float(np.mean(np.sin(readings))), float(np.mean(np.cos(readings))))
        offset = wrap_angle(course - heading)
        if abs(wrap_angle(offset - float(m_guess[2]))) <= math.pi / 4.0:
            return
        shift = offset - float(m_guess[2])
        guess[:, 2] += shift
        m_guess[2] = offset
        # the first state's heading prior is the compass plus the Δθ guess: keep them together
        self._x_prior[2] += shift

    @staticmethod
    def _checked_input(u_mean: tuple[float, float] | np.ndarray) -> tuple[float, float]:
        try:
            if isinstance(u_mean, tuple) and len(u_mean) == 2:  # the localiser's: no array
                v, omega = float(u_mean[0]), float(u_mean[1])
            else:
                v, omega = np.asarray(u_mean, dtype=float).reshape(2).tolist()
        except (TypeError, ValueError) as err:
            raise ValueError(f"u_mean: expected 2 numbers (v, ω), got {u_mean!r}") from err
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"u_mean: must be finite, got {u_mean!r}")
        return v, omega

    def _gnss_residual(
        self, z_gnss: tuple[float, float] | np.ndarray | None, gnss_std: float, gnss_fix: int
    ) -> tuple[tuple[float, float] | None, float]:
        """The fix and its weight 1/σ² [1/m²]; ``(None, 0)`` for a missing or invalid fix."""
        if z_gnss is None or not gnss_fix > 0:
            return None, 0.0
        try:
            if isinstance(z_gnss, tuple) and len(z_gnss) == 2:  # the localiser's: no array
                east, north = float(z_gnss[0]), float(z_gnss[1])
            else:
                east, north = np.asarray(z_gnss, dtype=float).reshape(2).tolist()
            std = float(gnss_std)
        except (TypeError, ValueError):
            return None, 0.0
        if not (math.isfinite(east) and math.isfinite(north) and math.isfinite(std)):
            return None, 0.0
        cfg = self.config
        std = max(std, cfg.gnss_std_min) * cfg.fix_std_scale(int(gnss_fix))
        return (east, north), 1.0 / (std * std)

    @staticmethod
    def _compass_reading(z_compass: float | None) -> float | None:
        """The compass reading [rad], or None if missing or not finite."""
        if z_compass is None:
            return None
        if isinstance(z_compass, float):  # the localiser's: no array
            return z_compass if math.isfinite(z_compass) else None
        try:
            value = float(np.asarray(z_compass, dtype=float).reshape(-1)[0])
        except (TypeError, ValueError, IndexError):
            return None
        return value if math.isfinite(value) else None

    def _fill_parameters(
        self,
        guess: np.ndarray,
        m_guess: np.ndarray,
        arrival: np.ndarray,
        w_x: np.ndarray,
        w_m: np.ndarray,
    ) -> None:
        """Writes the window's measurements, inputs and arrival cost into p and the warm start
        into x0, in the window-local frame (``guess`` is moved into it, in place)."""
        fill_problem(
            self._z, self._w_gnss_window, self._w_compass_window, self._u, self._dt,
            guess, m_guess, arrival, w_x, w_m, self._p, self.nlp.args["x0"],
        )  # fmt: skip

    def _solve(self) -> tuple[SolverName, float, SolverCall | None]:
        """The primary SQP, then IPOPT from the same warm start; the accepted solve's
        multipliers warm-start the next primary.

        Returns:
            The solver whose result is accepted (``"prediction"`` if none), the seconds spent
            and its buffers (None if none).
        """
        outcome = self.nlp.solve()
        if outcome.call is None:
            return "prediction", outcome.solve_time, None
        lam_x, lam_g = outcome.call.res["lam_x"], outcome.call.res["lam_g"]
        finite = all_finite(lam_x) and all_finite(lam_g)
        args = self.nlp.args
        args["lam_x0"][:] = lam_x if finite else 0.0
        args["lam_g0"][:] = lam_g if finite else 0.0
        return cast(SolverName, outcome.solver), outcome.solve_time, outcome.call

    @staticmethod
    def _feasible(call: SolverCall) -> bool:
        """Whether a converged, finite solution has finite constraints and keeps its bounds
        and, for multiple shooting, the dynamics."""
        return feasible(call.res["x"], call.args["lbx"], call.args["ubx"], call.res["g"])

    def _window_states(self, call: SolverCall) -> np.ndarray:
        """(N + 1, 3) window-local states of a solver's solution."""
        if "states" in call.res:  # the condensed solver rolled them out already
            return call.res["states"].reshape(-1, 3).copy()
        w = call.res["x"]
        window = self._window
        window.args["w"][:] = w
        window.args["p"][:] = self._p
        window()
        return window.res["states"].reshape(-1, 3).copy()

    def _not_initialised(self) -> MheEstimate:
        m = self._m
        return MheEstimate(
            state=np.zeros(3),
            mu=float(m[0]),
            nu=float(m[1]),
            heading_offset=float(m[2]),
            solve_time=0.0,
            solver="none",
            success=False,
            epochs=0,
            window=np.zeros((0, 3)),
        )
