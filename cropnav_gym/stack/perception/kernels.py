"""The per-point work of the row perception, compiled: region, histogram, boxes, line fits.

:class:`~cropnav_gym.stack.perception.rows.RowPerception` calls these once per scan, and
:func:`~cropnav_gym.stack.perception.row_lines.fit_line` calls :func:`fit`. They do the region, the
smoothed y-histogram and its peaks, the boxes, the line fits and the re-acquisition sweep in one
pass over the points without temporaries: a scan is ≈ 400 points, and at that size numpy's
per-call cost, not the arithmetic, would be most of the perception's time.
``tests/stack/test_rows.py`` checks them against the same steps in numpy; the sums
run in sequence where numpy's sum pairwise, so the two differ in the last bits.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["LINE_FIELDS", "fit", "scan_lines", "sharpest"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: The columns of one side's row in :func:`scan_lines`'s output.
LINE_FIELDS = (
    "status",  # 0 no box (no peak in the window), 1 a box but no line (< 3 points), 2 a line
    "intercept",
    "slope",
    "n_points",
    "x_min",
    "x_max",
    "residual_std",
    "var_intercept",
    "cov",
    "var_slope",
)


@_jit
def _least_squares(
    x: np.ndarray, y: np.ndarray, mask: np.ndarray, use_mask: bool
) -> tuple[int, float, float, float, float]:
    """``(n, a, b, mean of x, Σ(x − x̄)²)`` of the least-squares line through the points (those
    with ``mask`` if ``use_mask``) from their moments; n = 0 with fewer than three points or
    no spread along x."""
    n, sx, sy, sxx, sxy = 0, 0.0, 0.0, 0.0, 0.0
    for i in range(x.shape[0]):
        if use_mask and not mask[i]:
            continue
        n += 1
        sx += x[i]
        sy += y[i]
        sxx += x[i] * x[i]
        sxy += x[i] * y[i]
    if n < 3:
        return 0, 0.0, 0.0, 0.0, 0.0
    spread = sxx - sx * sx / n
    if spread <= 1e-9:
        return 0, 0.0, 0.0, 0.0, 0.0
    b = (sxy - sx * sy / n) / spread
    return n, (sy - b * sx) / n, b, sx / n, spread


@_jit
def fit(x: np.ndarray, y: np.ndarray, outlier: float, mask: np.ndarray, row: np.ndarray) -> None:
    """The least-squares line of the points ``x, y``, refitted once without those farther than
    ``outlier`` from the first fit, into ``row`` (the columns :data:`LINE_FIELDS`; status 1
    with fewer than three points or no spread along x). ``mask`` is work space of at least
    ``len(x)``. The covariance of (a, b) is the ordinary least-squares one, σ²·(XᵀX)⁻¹."""
    row[0] = 1.0
    n, a, b, x_mean, spread = _least_squares(x, y, mask, False)
    if n == 0:
        return
    dropped = False
    for i in range(n):
        mask[i] = abs(y[i] - (a + b * x[i])) <= outlier
        dropped = dropped or not mask[i]
    if dropped:
        n, a, b, x_mean, spread = _least_squares(x, y, mask, True)
        if n == 0:
            return
    squares, lo, hi = 0.0, math.inf, -math.inf
    for i in range(x.shape[0]):
        if dropped and not mask[i]:
            continue
        r = y[i] - (a + b * x[i])
        squares += r * r
        lo, hi = min(lo, x[i]), max(hi, x[i])
    variance = squares / (n - 2)
    row[0], row[1], row[2], row[3], row[4], row[5] = 2.0, a, b, n, lo, hi
    row[6] = math.sqrt(variance)
    row[7] = variance * (1.0 / n + x_mean * x_mean / spread)
    row[8] = -variance * x_mean / spread
    row[9] = variance / spread


@_jit
def scan_lines(
    points: np.ndarray,
    rotation: float,
    roi: np.ndarray,
    expected: np.ndarray,
    search: float,
    out: np.ndarray,
    work: np.ndarray,
    counts: np.ndarray,
    mask: np.ndarray,
) -> int:
    """The region of interest of a scan rotated by ``rotation``, and the line of each side's box.

    Args:
        points: ``(k, 2)`` scan points in the body frame [m].
        rotation: The scan's rotation [rad] (rows along x after it).
        roi: ``(x_min, x_max, half_width, bin, box_half_width, outlier_distance)`` [m].
        expected: ``(2,)`` each side's predicted row y (left, right) [m].
        search: A side's peak is sought within this of its expected y [m].
        out: ``(2, 10)`` each side's line, the columns :data:`LINE_FIELDS`.
        work: ``(4, k)`` work space (the region's x, y; a box's x, y).
        counts: ``(2, n_bins)`` work space (the histogram, raw and smoothed).
        mask: ``(k,)`` boolean work space.

    Returns:
        The number of points in the region of interest.
    """
    x_min, x_max, half_width, width = roi[0], roi[1], roi[2], roi[3]
    box_half, outlier = roi[4], roi[5]
    c, s = math.cos(rotation), math.sin(rotation)
    n_bins = counts.shape[1]
    raw, smooth = counts[0], counts[1]
    raw[:] = 0.0
    n = 0
    for i in range(points.shape[0]):
        x = c * points[i, 0] - s * points[i, 1]
        y = s * points[i, 0] + c * points[i, 1]
        if x >= x_min and x <= x_max and abs(y) < half_width:
            work[0, n], work[1, n] = x, y
            raw[min(int((y + half_width) / width), n_bins - 1)] += 1.0
            n += 1
    for b in range(n_bins):  # over three bins: a row straddling a bin edge makes one peak
        below = raw[b - 1] if b > 0 else 0.0
        above = raw[b + 1] if b + 1 < n_bins else 0.0
        smooth[b] = raw[b] + below + above
    for side in range(2):
        row = out[side]
        row[:] = 0.0
        peak, best, any_bin = -1, -1.0, False
        for b in range(n_bins):
            centre = (b + 0.5) * width - half_width
            if abs(centre - expected[side]) <= search:
                any_bin = True
                if smooth[b] > best:
                    peak, best = b, smooth[b]
        if not any_bin or best <= 0.0:
            continue  # status 0: no box
        centre = (peak + 0.5) * width - half_width
        m = 0
        for i in range(n):
            if abs(work[1, i] - centre) <= box_half:
                work[2, m], work[3, m] = work[0, i], work[1, i]
                m += 1
        fit(work[2, :m], work[3, :m], outlier, mask, row)
    return n


@_jit
def sharpest(
    px: np.ndarray,
    py: np.ndarray,
    trials: np.ndarray,
    radius: float,
    width: float,
    counts: np.ndarray,
) -> int:
    """Index of the trial rotation whose rotated y-histogram (bins of ``width`` over
    ``±radius``, ``counts`` their work space) has the largest sum of squared counts."""
    best, best_index = -1.0, 0
    for t in range(trials.shape[0]):
        counts[:] = 0.0
        sin, cos = math.sin(trials[t]), math.cos(trials[t])
        for i in range(px.shape[0]):
            counts[int((sin * px[i] + cos * py[i] + radius) / width)] += 1.0
        sharpness = 0.0
        for b in range(counts.shape[0]):
            sharpness += counts[b] * counts[b]
        if sharpness > best:
            best, best_index = sharpness, t
    return best_index
