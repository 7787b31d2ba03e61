"""The EKF that fills in the pose between MHE outputs (paper §II.A, "Prediction/Correction step").

Model choice. The paper's EKF predicts a 2.5-D body state ``(p_x, p_y, α, β, θ)`` with a 3-D
rigid-body model driven by the gyro and accelerometer, and corrects it with the MHE output
augmented by the IMU's roll and pitch. The simulator is planar (roll and pitch are zero and the
IMU's roll/pitch rates are pure error), so this EKF is the planar version of it:

- state ``x = (p_x, p_y, θ)`` [m, m, rad], θ wrapped to ``[−π, π)``;
- prediction at the IMU rate with Eq. (1)'s exact arc step driven by the speed ``v̂ = μ̂·v``
  (the MHE's μ̂ times the commanded forward speed) and the gyro's yaw rate ``ω_z`` — the gyro
  replaces ``ν·ω`` because it measures the yaw rate directly, while a planar robot has no
  useful accelerometer speed (integrating it drifts within seconds);
- process noise from white speed and yaw-rate errors mapped through the input Jacobian, plus a
  small position random walk for side slip;
- correction with the MHE's ``(p_x, p_y, θ)`` whenever it arrives (``H = I``), with the heading
  innovation wrapped to ``[−π, π)`` so that a correction across ±π is a small one.

The maths are small pure functions: :meth:`Ekf.predict_step` (numpy, the reference: Eq. (1)'s
step and Jacobians from :class:`~cropnav_gym.stack.model.KinodynamicModel`),
:meth:`Ekf.predict_batch` (the same per IMU sample, written out in scalars and compiled: on
3×3 arrays numpy's per-call cost is most of the work), :meth:`Ekf.innovation` and
:meth:`Ekf.update_step`; the :class:`Ekf` object only holds the state and covariance between
calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike

from cropnav_gym.config import check_range
from cropnav_gym.geometry import wrap_angle_compiled
from cropnav_gym.stack.model import KinodynamicModel, wrap_angle
from cropnav_gym.stack.solvers.fallback import all_finite

__all__ = ["Ekf", "EkfConfig"]


@dataclass(frozen=True)
class EkfConfig:
    """Noise parameters of the planar EKF."""

    speed_noise: float = 0.05  # [m/s/√Hz] density of the error of μ̂·v (μ̂ lag, slip)
    yaw_rate_noise: float = 0.01  # [rad/s/√Hz] density of the gyro's yaw-rate error (noise, bias)
    slip_noise: float = 0.01  # [m/√s] position random walk per axis (side slip)
    mhe_position_std: float = 0.05  # [m] std of the MHE's position output (correction R)
    mhe_heading_std: float = 0.02  # [rad] std of the MHE's heading output (correction R)
    initial_position_std: float = 1.0  # [m] std of the initial position
    initial_heading_std: float = 0.5  # [rad] std of the initial heading

    def __post_init__(self) -> None:
        for name in ("speed_noise", "yaw_rate_noise", "slip_noise"):
            check_range(name, getattr(self, name), 0.0, 100.0)
        for name in (
            "mhe_position_std",
            "mhe_heading_std",
            "initial_position_std",
            "initial_heading_std",
        ):
            check_range(name, getattr(self, name), 0.0, 1.0e4, low_open=True)


class Ekf:
    """Planar EKF on ``(p_x, p_y, θ)``: gyro + μ̂·v prediction, MHE correction.

    Attributes:
        config: The noise parameters.
        state: ``(3,)`` the current estimate ``(p_x, p_y, θ)``, θ in ``[−π, π)``.
        covariance: ``(3, 3)`` its covariance.
        finite: Whether the state and covariance that :meth:`predict_imu` last left are finite
            (a non-finite entry stays non-finite through a prediction, so this also tells of a
            correction before it).
    """

    def __init__(self, config: EkfConfig | None = None) -> None:
        """Builds the filter (call :meth:`reset` with a pose before using it).

        Args:
            config: The noise parameters (defaults if None).
        """
        self.config = config or EkfConfig()
        self.state = np.zeros(3)
        self.covariance = self._initial_covariance()
        self.finite = True
        cfg = self.config
        self._input_density = np.array([cfg.speed_noise**2, cfg.yaw_rate_noise**2])
        self._slip_density = cfg.slip_noise**2
        self._mhe_covariance = np.diag(
            [cfg.mhe_position_std**2, cfg.mhe_position_std**2, cfg.mhe_heading_std**2]
        )

    def _initial_covariance(self) -> np.ndarray:
        cfg = self.config
        return np.diag(
            [cfg.initial_position_std**2, cfg.initial_position_std**2, cfg.initial_heading_std**2]
        )

    def reset(
        self, x0: np.ndarray | tuple[float, float, float], covariance: np.ndarray | None = None
    ) -> None:
        """Starts from a pose.

        Args:
            x0: The pose ``(p_x, p_y, θ)`` [m, m, rad].
            covariance: Its (3, 3) covariance; the configured initial stds if None.

        Raises:
            ValueError: If ``x0`` or ``covariance`` has the wrong shape or is not finite.
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (3,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0: expected 3 finite values (p_x, p_y, θ), got {x0!r}")
        self.state = np.array([x0[0], x0[1], wrap_angle(float(x0[2]))])
        if covariance is None:
            self.covariance = self._initial_covariance()
        else:
            covariance = np.asarray(covariance, dtype=float)
            if covariance.shape != (3, 3) or not np.all(np.isfinite(covariance)):
                raise ValueError(f"covariance: expected a finite (3, 3) array, got {covariance!r}")
            self.covariance = covariance.copy()
        self.finite = True

    def predict(self, v_command: float, yaw_rate: float, mu_hat: float, dt: float) -> np.ndarray:
        """One prediction step (one IMU sample).

        Args:
            v_command: Commanded forward speed v [m/s] (the model input of Eq. (1)).
            yaw_rate: The gyro's yaw rate ω_z [rad/s].
            mu_hat: The MHE's μ̂ [-].
            dt: Sample period [s].

        Returns:
            The predicted state (3,).
        """
        return self.predict_imu(v_command, (yaw_rate,), mu_hat, dt)

    def predict_imu(
        self, v_command: float, yaw_rates: ArrayLike, mu_hat: float, sample_dt: float
    ) -> np.ndarray:
        """Predicts through a batch of IMU samples taken at a constant commanded speed.

        Args:
            v_command: Commanded forward speed v [m/s] over the batch.
            yaw_rates: ``(k,)`` gyro yaw rates [rad/s], oldest first.
            mu_hat: The MHE's μ̂ [-].
            sample_dt: IMU sample period [s].

        Returns:
            The predicted state (3,) after the last sample.
        """
        rates = np.ascontiguousarray(yaw_rates, dtype=np.float64).reshape(-1)
        if rates.size:
            density = self._input_density
            self.state, self.covariance, self.finite = _predict_batch(
                self.state, self.covariance, float(mu_hat * v_command), rates, float(sample_dt),
                float(density[0]), float(density[1]), float(self._slip_density),
            )  # fmt: skip
        else:
            self.finite = _all_finite(self.state, self.covariance)
        return self.state

    def correct(self, z: np.ndarray, covariance: np.ndarray | None = None) -> np.ndarray:
        """Corrects with an MHE output.

        Args:
            z: The MHE pose ``(p_x, p_y, θ)`` [m, m, rad] at the current time.
            covariance: Its (3, 3) covariance R; the configured MHE stds if None.

        Returns:
            The innovation ``z − x`` (3,) before the correction, θ wrapped; NaNs, and no
            correction, if ``z`` is not three finite numbers (a failed MHE output is skipped).
        """
        z = np.asarray(z, dtype=float)
        if z.shape != (3,) or not all_finite(z):
            return np.full(3, np.nan)
        r = self._mhe_covariance if covariance is None else np.asarray(covariance, dtype=float)
        self.state, self.covariance, innovation = self.update_step(
            self.state, self.covariance, z, r
        )
        return innovation

    @staticmethod
    def motion(x: np.ndarray, speed: float, yaw_rate: float, dt: float) -> np.ndarray:
        """Prediction model: Eq. (1)'s arc step with ``μ·v = speed`` and ``ν·ω = yaw_rate``.

        Args:
            x: State ``(p_x, p_y, θ)`` [m, m, rad].
            speed: Body speed μ̂·v [m/s].
            yaw_rate: Gyro yaw rate [rad/s].
            dt: Step [s].

        Returns:
            The predicted state (3,), θ wrapped.
        """
        x_next = KinodynamicModel.step(x, (speed, yaw_rate), 1.0, 1.0, dt)
        x_next[2] = wrap_angle(float(x_next[2]))
        return x_next

    @staticmethod
    def process_noise(
        b: np.ndarray, dt: float, input_density: np.ndarray, slip_density: float
    ) -> np.ndarray:
        """``Q = B·Σ_u·Bᵀ/dt + diag(s, s, 0)·dt``: white input errors through ``B = ∂x⁺/∂u``.

        ``B ≈ G·dt`` with ``G`` the input matrix of Eq. (1), so the first term is the usual
        ``G·Σ_u·Gᵀ·dt`` of a continuous white-noise density ``Σ_u``; the second is a position
        random walk for side slip.

        Args:
            b: (3, 2) input Jacobian of the step (:meth:`KinodynamicModel.linearise`).
            dt: Step [s].
            input_density: (2,) densities of the speed and yaw-rate errors (diagonal Σ_u).
            slip_density: Density ``s`` of the position random walk [m²/s].

        Returns:
            (3, 3) process covariance.
        """
        q = (b * input_density) @ b.T / dt
        q[0, 0] += slip_density * dt
        q[1, 1] += slip_density * dt
        return q

    @staticmethod
    def predict_step(
        x: np.ndarray,
        p: np.ndarray,
        speed: float,
        yaw_rate: float,
        dt: float,
        input_density: np.ndarray,
        slip_density: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """EKF prediction: ``x⁺ = f(x, u)``, ``P⁺ = F·P·Fᵀ + Q`` with Eq. (1)'s exact arc.

        Args:
            x: State (3,).
            p: Covariance (3, 3).
            speed: Body speed μ̂·v [m/s].
            yaw_rate: Gyro yaw rate [rad/s].
            dt: Step [s], > 0.
            input_density: (2,) densities of the speed and yaw-rate errors.
            slip_density: Density of the position random walk [m²/s].

        Returns:
            ``(x⁺, P⁺)``, θ wrapped.
        """
        x_next, f, b = KinodynamicModel.linearise(x, (speed, yaw_rate), 1.0, 1.0, dt)
        x_next[2] = wrap_angle(float(x_next[2]))
        return x_next, f @ p @ f.T + Ekf.process_noise(b, dt, input_density, slip_density)

    @staticmethod
    def predict_batch(
        x: np.ndarray,
        p: np.ndarray,
        speed: float,
        yaw_rates: np.ndarray,
        dt: float,
        input_density: np.ndarray,
        slip_density: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict_step` once per IMU sample, written out in scalars.

        On 3×3 arrays numpy's per-call cost, not the arithmetic, dominates, so the samples run
        in one compiled loop of scalars (:func:`_predict_batch`). The step's Jacobian is
        ``F = I + (a, b, 0)ᵀ·e₃ᵀ`` with ``(a, b) = chord·(−sin, cos)`` at the mid
        heading, so ``F·P·Fᵀ`` has the closed form below; ``B`` is
        :meth:`KinodynamicModel.jacobian_input` at ``μ = ν = 1``.

        Args:
            x: State (3,).
            p: Covariance (3, 3), symmetric.
            speed: Body speed μ̂·v [m/s], constant over the batch.
            yaw_rates: (k,) gyro yaw rates [rad/s], oldest first.
            dt: Sample period [s], > 0.
            input_density: (2,) densities of the speed and yaw-rate errors.
            slip_density: Density of the position random walk [m²/s].

        Returns:
            ``(x⁺, P⁺)`` after the last sample, θ wrapped.
        """
        x_next, p_next, _ = _predict_batch(
            np.asarray(x, dtype=np.float64), np.asarray(p, dtype=np.float64), float(speed),
            np.ascontiguousarray(yaw_rates, dtype=np.float64).reshape(-1), float(dt),
            float(input_density[0]), float(input_density[1]), float(slip_density),
        )  # fmt: skip
        return x_next, p_next

    @staticmethod
    def innovation(x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``y = z − h(x)`` with ``h(x) = x``, the heading difference wrapped to ``[−π, π)``.

        Args:
            x: Predicted state (3,).
            z: Measured pose (3,).

        Returns:
            The innovation (3,).
        """
        return np.array([z[0] - x[0], z[1] - x[1], wrap_angle(float(z[2] - x[2]))])

    @staticmethod
    def update_step(
        x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """EKF correction with ``H = I``, in Joseph form (keeps P symmetric positive definite).

        ``S = P + R``, ``K = P·S⁻¹``, ``x⁺ = x + K·y``, ``P⁺ = (I − K)·P·(I − K)ᵀ + K·R·Kᵀ``.

        Args:
            x: Predicted state (3,).
            p: Predicted covariance (3, 3).
            z: Measured pose (3,).
            r: Measurement covariance (3, 3).

        Returns:
            ``(x⁺, P⁺, y)`` with ``y`` the innovation before the correction.
        """
        return _update_step(
            np.asarray(x, dtype=np.float64), np.asarray(p, dtype=np.float64),
            np.asarray(z, dtype=np.float64), np.asarray(r, dtype=np.float64),
        )  # fmt: skip

    @property
    def heading_std(self) -> float:
        """Standard deviation of the heading estimate [rad]."""
        return math.sqrt(max(float(self.covariance[2, 2]), 0.0))


@numba.njit(cache=True, nogil=True)
def _predict_batch(
    x: np.ndarray,
    p: np.ndarray,
    speed: float,
    yaw_rates: np.ndarray,
    dt: float,
    speed_density: float,
    yaw_density: float,
    slip_density: float,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """:meth:`Ekf.predict_batch`, compiled, and whether its result is finite (every entry
    carries its own previous value, so a non-finite input stays non-finite)."""
    px, py, theta = x[0], x[1], x[2]
    p00, p01, p02, p11, p12, p22 = p[0, 0], p[0, 1], p[0, 2], p[1, 1], p[1, 2], p[2, 2]
    speed_q, yaw_q = speed_density / dt, yaw_density / dt
    slip = slip_density * dt
    base = speed * dt
    for rate in yaw_rates:
        half = 0.5 * rate * dt
        if abs(half) < 1.0e-4:
            sinc, d_sinc = 1.0 - half * half / 6.0, -half / 3.0
        else:
            sinc = math.sin(half) / half
            d_sinc = (math.cos(half) - sinc) / half
        mid = theta + half
        cos, sin = math.cos(mid), math.sin(mid)
        chord = base * sinc
        a, b = -chord * sin, chord * cos
        # B = ∂x⁺/∂(v, ω): speed column (bv0, bv1, 0), yaw-rate column (bw0, bw1, dt)
        bv0, bv1 = dt * sinc * cos, dt * sinc * sin
        bw0 = 0.5 * dt * base * (d_sinc * cos - sinc * sin)
        bw1 = 0.5 * dt * base * (d_sinc * sin + sinc * cos)
        # P⁺ = F·P·Fᵀ + B·Σ_u·Bᵀ/dt + slip (old entries on the right-hand side)
        p00, p01, p11, p02, p12 = (
            p00 + 2.0 * a * p02 + a * a * p22 + speed_q * bv0 * bv0 + yaw_q * bw0 * bw0 + slip,
            p01 + a * p12 + b * p02 + a * b * p22 + speed_q * bv0 * bv1 + yaw_q * bw0 * bw1,
            p11 + 2.0 * b * p12 + b * b * p22 + speed_q * bv1 * bv1 + yaw_q * bw1 * bw1 + slip,
            p02 + a * p22 + yaw_q * bw0 * dt,
            p12 + b * p22 + yaw_q * bw1 * dt,
        )
        p22 += yaw_q * dt * dt
        px += chord * cos
        py += chord * sin
        theta += 2.0 * half
    covariance = np.empty((3, 3))
    covariance[0, 0], covariance[0, 1], covariance[0, 2] = p00, p01, p02
    covariance[1, 0], covariance[1, 1], covariance[1, 2] = p01, p11, p12
    covariance[2, 0], covariance[2, 1], covariance[2, 2] = p02, p12, p22
    state = np.array([px, py, wrap_angle_compiled(theta)])
    return state, covariance, _all_finite(state, covariance)


@numba.njit(cache=True, nogil=True)
def _all_finite(x: np.ndarray, p: np.ndarray) -> bool:
    """Whether every entry of the state ``x`` and the covariance ``p`` is finite."""
    for value in x:
        if not math.isfinite(value):
            return False
    for i in range(p.shape[0]):
        for j in range(p.shape[1]):
            if not math.isfinite(p[i, j]):
                return False
    return True


@numba.njit(cache=True, nogil=True)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            for k in range(a.shape[1]):
                out[i, j] += a[i, k] * b[k, j]
    return out


@numba.njit(cache=True, nogil=True)
def _update_step(
    x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`Ekf.update_step`, compiled; ``S⁻¹`` by its adjugate (3 × 3)."""
    y = np.array([z[0] - x[0], z[1] - x[1], wrap_angle_compiled(z[2] - x[2])])
    s = p + r
    adjugate = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            a0, a1 = (j + 1) % 3, (j + 2) % 3
            b0, b1 = (i + 1) % 3, (i + 2) % 3
            adjugate[i, j] = s[a0, b0] * s[a1, b1] - s[a0, b1] * s[a1, b0]
    det = s[0, 0] * adjugate[0, 0] + s[0, 1] * adjugate[1, 0] + s[0, 2] * adjugate[2, 0]
    gain = _matmul(p, adjugate / det)
    x_new = x + _matmul(gain, y.reshape(3, 1)).reshape(3)
    x_new[2] = wrap_angle_compiled(x_new[2])
    i_k = np.eye(3) - gain
    p_new = _matmul(_matmul(i_k, p), i_k.T) + _matmul(_matmul(gain, r), gain.T)
    return x_new, 0.5 * (p_new + p_new.T), y
