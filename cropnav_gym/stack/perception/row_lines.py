"""Fits a row's least-squares line to its scan points and turns the line into a lane
measurement.

A row's line is y = a + b·x in the scan rotated by the lane-heading estimate (rows along x):
:func:`fit_line` fits it (refitted once without the outliers), :func:`lane_from_line` turns it
into a measurement of (d_lane, φ) with its covariance (the conventions of
:mod:`cropnav_gym.stack.perception.rows`), and :class:`RowLine` records it with the verdict of
the checks that :class:`~cropnav_gym.stack.perception.rows.RowPerception` makes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from cropnav_gym.stack.perception.kernels import LINE_FIELDS, fit

#: Why a side's line was rejected; "" when it is valid.
RejectReason = Literal[
    "", "few_points", "short", "residual", "offset_jump", "heading_jump", "lane_width"
]


@dataclass(frozen=True)
class RowLine:
    """A least-squares line y = intercept + slope·x fitted to one side's box.

    Coordinates are those of the rotated scan (see
    :attr:`~cropnav_gym.stack.perception.rows.LaneEstimate.rotation`).
    """

    intercept: float  # [m] y at x = 0 (beside the body centre)
    slope: float  # [-] dy/dx
    n_points: int  # [-] points the line was fitted to, after outlier removal
    x_min: float  # [m] extent of those points along x
    x_max: float  # [m]
    residual_std: float  # [m] scatter of the points about the line
    cov: tuple[float, float, float]  # (var intercept [m²], cov [m], var slope [-]) of the fit
    valid: bool = False  # passed every check
    reason: RejectReason = ""  # why it was rejected; "" when valid

    def endpoints_body(self, rotation: float) -> np.ndarray:
        """The fitted segment in the body frame, for drawing.

        Args:
            rotation: The angle the scan was rotated by [rad] (``LaneEstimate.rotation``).

        Returns:
            ``(2, 2)`` array of the segment's ends ``[[x, y], [x, y]]`` [m], body frame.
        """
        xs = np.array([self.x_min, self.x_max])
        ys = self.intercept + self.slope * xs
        c, s = math.cos(rotation), math.sin(rotation)
        return np.column_stack((c * xs + s * ys, -s * xs + c * ys))


def fit_line(x: np.ndarray, y: np.ndarray, outlier_distance: float) -> RowLine | None:
    """Least-squares line y = a + b·x, refitted once without the points far from the first fit.

    The covariance of (a, b) is the ordinary least-squares one, σ²·(XᵀX)⁻¹ with σ the residual
    scatter.

    Args:
        x: ``(n,)`` x of the points [m].
        y: ``(n,)`` y of the points [m].
        outlier_distance: Points farther than this from the first fit are dropped [m].

    Returns:
        The fitted line (not yet validated), or None with fewer than three points or no spread
        along x.
    """
    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1)
    y = np.ascontiguousarray(y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"x, y: expected the same length, got {x.size} and {y.size}")
    row = np.zeros(len(LINE_FIELDS))
    fit(x, y, outlier_distance, np.zeros(x.size, dtype=np.bool_), row)  # compiled (kernels.py)
    return row_line(row)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def measurement_terms(
    row: np.ndarray,
    side: float,
    row_spacing: float,
    rotation: float,
    floors: tuple[float, float],
    fit_scale: float,
    out: np.ndarray,
) -> None:
    """:func:`lane_from_line` on one side's row of the kernels' output (the columns
    ``LINE_FIELDS``), the floors as variances: ``(d_lane, φ, R00, R01, R10, R11)`` into
    ``out`` (compiled: the row perception's tracking update calls it, rows.py)."""
    a, b = row[1], row[2]
    norm_sq = 1.0 + b * b
    norm = math.sqrt(norm_sq)
    out[0], out[1] = side * 0.5 * row_spacing - a / norm, rotation - math.atan(b)
    # J = [[j00, j01], [0, j11]]; J Σ Jᵀ written out
    j00, j01, j11 = -1.0 / norm, a * b / (norm_sq * norm), -1.0 / norm_sq
    var_a, cov_ab, var_b = row[7], row[8], row[9]
    scale = fit_scale * fit_scale
    n00 = scale * (j00 * j00 * var_a + 2.0 * j00 * j01 * cov_ab + j01 * j01 * var_b)
    n01 = scale * j11 * (j00 * cov_ab + j01 * var_b)
    n11 = scale * j11 * j11 * var_b
    out[2], out[3], out[4], out[5] = n00 + floors[0], n01, n01, n11 + floors[1]


def lane_from_line(
    line: RowLine,
    side: float,
    row_spacing: float,
    rotation: float,
    std_min: tuple[float, float],
    fit_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The lane measurement (d_lane, φ) that one row's line gives, and its covariance.

    In the rotated frame the robot's true heading relative to the rows is rotation − atan b and
    its perpendicular distance to the row is a / √(1 + b²), so
    d_lane = side·s/2 − a / √(1 + b²); the covariance is the fit's, scaled by fit_scale² and
    mapped through the Jacobian of (a, b) ↦ (d_lane, φ), plus the floors ``std_min`` on the
    diagonal.

    Args:
        line: The fitted line in the rotated frame.
        side: +1 for the left row, −1 for the right row.
        row_spacing: Known row spacing s [m].
        rotation: The angle the scan was rotated by [rad].
        std_min: Floors (d_lane [m], φ [rad]) of the measurement noise.
        fit_scale: Factor on the fit's standard deviations [-].

    Returns:
        ``(2,)`` measurement (d_lane [m], φ [rad]) and its ``(2, 2)`` covariance.
    """
    row = np.array([2.0, line.intercept, line.slope, 0.0, 0.0, 0.0, 0.0, *line.cov])
    out = np.empty(6)
    floors = (float(std_min[0] ** 2), float(std_min[1] ** 2))
    measurement_terms(
        row, float(side), float(row_spacing), float(rotation), floors, float(fit_scale), out
    )
    return out[:2].copy(), out[2:].reshape(2, 2).copy()


def row_line(row: np.ndarray, verdict: RejectReason | None = None) -> RowLine | None:
    """The :class:`RowLine` of one side's row of the kernel's output (None without a line),
    not yet judged, or with a ``verdict`` judged (valid when ``""``)."""
    if row[0] != 2.0:
        return None
    _, intercept, slope, n, x_min, x_max, residual_std, var_a, cov_ab, var_b = row.tolist()
    cov = (var_a, cov_ab, var_b)
    if verdict is None:
        return RowLine(intercept, slope, int(n), x_min, x_max, residual_std, cov)
    return RowLine(intercept, slope, int(n), x_min, x_max, residual_std, cov, not verdict, verdict)


def reject(line: RowLine, reason: RejectReason) -> RowLine:
    """The line rejected for ``reason``."""
    return judged(line, reason)


def judged(line: RowLine, reason: RejectReason) -> RowLine:
    """The line marked valid (``reason=""``) or rejected (dataclasses.replace costs ≈ 10×)."""
    return RowLine(
        line.intercept, line.slope, line.n_points, line.x_min, line.x_max,
        line.residual_std, line.cov, valid=not reason, reason=reason,
    )  # fmt: skip


def perpendicular(line: RowLine) -> float:
    """Signed perpendicular distance from the body centre to the line [m]."""
    return line.intercept / math.sqrt(1.0 + line.slope * line.slope)
