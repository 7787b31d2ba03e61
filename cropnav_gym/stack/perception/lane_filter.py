"""Filters the lane state: an EKF on (d_lane, φ) in lane coordinates (paper §II.C, Eq. (1)).

:func:`predict_lane` predicts with the kinodynamic model, :func:`kalman_correct` corrects with a
direct measurement of the state, :func:`fuse` re-initialises the state from independent
measurements, and :func:`wrap_lane` keeps the state in the lane the robot is in (the
conventions of :mod:`cropnav_gym.stack.perception.rows`).
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np


def predict_lane(
    state: np.ndarray,
    cov: np.ndarray,
    u: tuple[float, float],
    mu: float,
    nu: float,
    dt: float,
    process_std: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction of (d_lane, φ) with the kinodynamic model of Eq. (1) in lane coordinates.

    ḋ_lane = μ·v·sin φ and φ̇ = ν·ω (the lane taken as straight), integrated by Euler over dt;
    F = ∂f/∂x = [[1, μ·v·cos φ·dt], [0, 1]], Q = diag(σ_d², σ_φ²)·dt.

    Args:
        state: ``(2,)`` (d_lane [m], φ [rad]).
        cov: ``(2, 2)`` covariance of ``state``.
        u: Commanded (v [m/s], ω [rad/s]).
        mu: Linear traction coefficient μ of Eq. (1) [-].
        nu: Angular traction coefficient ν of Eq. (1) [-].
        dt: Time step [s].
        process_std: (σ_d [m/√s], σ_φ [rad/√s]) of the random walk added per √s.

    Returns:
        The predicted state and covariance.
    """
    v, omega = u
    d_lane, phi = float(state[0]), float(state[1])
    f = mu * v * math.cos(phi) * dt  # F = [[1, f], [0, 1]]; F P Fᵀ + Q written out
    p00, p01, p11 = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])
    cross = p01 + f * p11
    predicted = np.array([d_lane + mu * v * math.sin(phi) * dt, phi + nu * omega * dt])
    return predicted, np.array(
        [
            [p00 + f * (p01 + cross) + process_std[0] ** 2 * dt, cross],
            [cross, p11 + process_std[1] ** 2 * dt],
        ]
    )


def kalman_correct(
    state: np.ndarray, cov: np.ndarray, z: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF correction with a direct measurement of the state (H = I), written out for 2 × 2:
    K = P (P + R)⁻¹, x + K (z − x), P − K P."""
    p00, p01, p10, p11 = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 0]), float(cov[1, 1])
    s00, s01 = p00 + float(noise[0, 0]), p01 + float(noise[0, 1])
    s10, s11 = p10 + float(noise[1, 0]), p11 + float(noise[1, 1])
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    k00, k01 = p00 * i00 + p01 * i10, p00 * i01 + p01 * i11
    k10, k11 = p10 * i00 + p11 * i10, p10 * i01 + p11 * i11
    e0, e1 = float(z[0] - state[0]), float(z[1] - state[1])
    corrected = np.array([state[0] + k00 * e0 + k01 * e1, state[1] + k10 * e0 + k11 * e1])
    return corrected, np.array(
        [
            [p00 - (k00 * p00 + k01 * p10), p01 - (k00 * p01 + k01 * p11)],
            [p10 - (k10 * p00 + k11 * p10), p11 - (k10 * p01 + k11 * p11)],
        ]
    )


def _inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a 2 × 2 matrix in closed form (np.linalg.inv costs more than the maths)."""
    (p, q), (r, t) = matrix
    return np.array([[t, -q], [-r, p]]) / (p * t - q * r)


def wrap_lane(state: np.ndarray, row_spacing: float) -> np.ndarray:
    """The state of the lane the robot is in: φ in [-π/2, π/2) and d_lane in [-s/2, s/2).

    A lane has two directions (taking the other one flips d_lane's sign), and a robot between
    two rows is never farther than s/2 from its lane's centre: an estimate beyond that says it
    is in the neighbouring lane (after a gap, a turn or a placement).
    """
    d_lane, phi = float(state[0]), float(state[1])
    turns = math.floor((phi + 0.5 * math.pi) / math.pi)
    if turns % 2:
        d_lane = -d_lane
    phi -= turns * math.pi
    d_lane -= row_spacing * math.floor(d_lane / row_spacing + 0.5)
    return np.array([d_lane, phi])


def mahalanobis(
    measurement: tuple[np.ndarray, np.ndarray], state: np.ndarray, cov: np.ndarray
) -> float:
    """Mahalanobis distance² of a measurement from the prediction."""
    z, noise = measurement
    innovation = z - state
    return float(innovation @ _inverse(cov + noise) @ innovation)


def fuse(measurements: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Information-weighted mean of independent measurements of the state, and its
    covariance (re-initialises the filter after a re-acquisition)."""
    information = cast(np.ndarray, sum(_inverse(noise) for _, noise in measurements))
    weighted = sum(_inverse(noise) @ z for z, noise in measurements)
    cov = _inverse(information)
    return cov @ weighted, cov
