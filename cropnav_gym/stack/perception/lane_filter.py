"""Filters the lane state: an EKF on (d_lane, φ) in lane coordinates (paper §II.C, Eq. (1)).

:func:`predict_lane` predicts with the kinodynamic model, :func:`kalman_correct` corrects with a
direct measurement of the state, :func:`fuse` re-initialises the state from independent
measurements, and :func:`wrap_lane` keeps the state in the lane the robot is in (the
conventions of :mod:`cropnav_gym.stack.perception.rows`).
"""

from __future__ import annotations

import math
from typing import cast

import numba
import numpy as np

# Compiled so that the row perception's whole tracking update runs as one compiled call
# (rows.py); the arithmetic is written in the order of the Python it replaced, so the results
# are the same to the bit.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def predict_terms(
    d_lane: float,
    phi: float,
    p00: float,
    p01: float,
    p11: float,
    v: float,
    omega: float,
    mu: float,
    nu: float,
    dt: float,
    q_offset: float,
    q_heading: float,
) -> tuple[float, float, float, float, float]:
    """:func:`predict_lane` on scalars, ``q_offset``, ``q_heading`` the process variances per
    second (σ²): the predicted ``(d_lane, φ, P00, P01, P11)``."""
    f = mu * v * math.cos(phi) * dt  # F = [[1, f], [0, 1]]; F P Fᵀ + Q written out
    cross = p01 + f * p11
    return (
        d_lane + mu * v * math.sin(phi) * dt,
        phi + nu * omega * dt,
        p00 + f * (p01 + cross) + q_offset * dt,
        cross,
        p11 + q_heading * dt,
    )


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
    d_lane, phi, p00, cross, p11 = predict_terms(
        float(state[0]), float(state[1]), float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1]),
        float(v), float(omega), float(mu), float(nu), float(dt),
        process_std[0] ** 2, process_std[1] ** 2,
    )  # fmt: skip
    return np.array([d_lane, phi]), np.array([[p00, cross], [cross, p11]])


@_jit
def correct_terms(state: np.ndarray, cov: np.ndarray, measurement: np.ndarray) -> None:
    """:func:`kalman_correct` in place on ``state`` and ``cov``, with ``measurement``
    ``(z0, z1, R00, R01, R10, R11)``."""
    p00, p01, p10, p11 = cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]
    z0, z1 = measurement[0], measurement[1]
    s00, s01 = p00 + measurement[2], p01 + measurement[3]
    s10, s11 = p10 + measurement[4], p11 + measurement[5]
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    k00, k01 = p00 * i00 + p01 * i10, p00 * i01 + p01 * i11
    k10, k11 = p10 * i00 + p11 * i10, p10 * i01 + p11 * i11
    e0, e1 = z0 - state[0], z1 - state[1]
    state[0], state[1] = state[0] + k00 * e0 + k01 * e1, state[1] + k10 * e0 + k11 * e1
    cov[0, 0], cov[0, 1] = p00 - (k00 * p00 + k01 * p10), p01 - (k00 * p01 + k01 * p11)
    cov[1, 0], cov[1, 1] = p10 - (k10 * p00 + k11 * p10), p11 - (k10 * p01 + k11 * p11)


def kalman_correct(
    state: np.ndarray, cov: np.ndarray, z: np.ndarray, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF correction with a direct measurement of the state (H = I), written out for 2 × 2:
    K = P (P + R)⁻¹, x + K (z − x), P − K P."""
    corrected = np.array(state, dtype=np.float64)
    covariance = np.array(cov, dtype=np.float64)
    measurement = np.concatenate([np.ravel(z), np.ravel(noise)]).astype(np.float64)
    correct_terms(corrected, covariance, measurement)
    return corrected, covariance


def _inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a 2 × 2 matrix in closed form (np.linalg.inv costs more than the maths)."""
    (p, q), (r, t) = matrix
    return np.array([[t, -q], [-r, p]]) / (p * t - q * r)


@_jit
def wrap_terms(d_lane: float, phi: float, row_spacing: float) -> tuple[float, float]:
    """:func:`wrap_lane` on scalars."""
    turns = math.floor((phi + 0.5 * math.pi) / math.pi)
    if turns % 2:
        d_lane = -d_lane
    phi -= turns * math.pi
    d_lane -= row_spacing * math.floor(d_lane / row_spacing + 0.5)
    return d_lane, phi


def wrap_lane(state: np.ndarray, row_spacing: float) -> np.ndarray:
    """The state of the lane the robot is in: φ in [-π/2, π/2) and d_lane in [-s/2, s/2).

    A lane has two directions (taking the other one flips d_lane's sign), and a robot between
    two rows is never farther than s/2 from its lane's centre: an estimate beyond that says it
    is in the neighbouring lane (after a gap, a turn or a placement).
    """
    return np.array(wrap_terms(float(state[0]), float(state[1]), float(row_spacing)))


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
