"""In-row / out-row classification from the LiDAR point count (paper §II.C).

The robot is in a row when at least N_inrow = 50 scan points fall in a region of interest
beside it; the paper chose the threshold so that *out of crop* triggers when too few points are
left to extract the lateral lines, about 0.3 m before the end of a lane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from cropnav_gym.config import check_range

__all__ = ["InRowClassifier", "InRowConfig", "InRowResult", "count_in_region"]


@dataclass(frozen=True)
class InRowConfig:
    """The classifier's region of interest (body frame, x forward, y left) and threshold."""

    n_inrow: int = 50  # [points] in-row when the region holds at least this many (paper)
    roi_x_min: float = -0.2  # [m] nearest x of the region (body centre = 0)
    roi_x_max: float = 1.5  # [m] farthest x of the region
    roi_half_width: float = 0.6  # [m] the region keeps |y| below this: the lane's two rows
    # [points] once in-row, stay in-row down to n_inrow − hysteresis; 0 is the paper's plain
    # threshold (AgentConfig.engineered() sets 10)
    hysteresis: int = 0

    def __post_init__(self) -> None:
        for name in ("n_inrow", "hysteresis"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{name}: must be an integer, got {value!r}")
        check_range("n_inrow", self.n_inrow, 1, 100_000)
        check_range("roi_x_min", self.roi_x_min, -10.0, 10.0)
        check_range("roi_x_max", self.roi_x_max, self.roi_x_min, 10.0, low_open=True)
        check_range("roi_half_width", self.roi_half_width, 0.0, 10.0, low_open=True)
        check_range("hysteresis", self.hysteresis, 0, self.n_inrow - 1)


@dataclass(frozen=True)
class InRowResult:
    """One classification."""

    in_row: bool  # the robot is under the canopy, between two rows
    count: int  # [points] scan points in the region of interest


def count_in_region(points_body: np.ndarray, config: InRowConfig) -> int:
    """Number of points in the classifier's region of interest.

    Args:
        points_body: ``(k, 2)`` scan returns in the body frame [m], no-return beams excluded.
        config: The region.

    Returns:
        The count.
    """
    return int(_count(points_body, config.roi_x_min, config.roi_x_max, config.roi_half_width))


@numba.njit(cache=True, nogil=True)
def _count(points: np.ndarray, x_min: float, x_max: float, half_width: float) -> int:
    """Points with ``x_min <= x <= x_max`` and ``|y| < half_width``."""
    count = 0
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        count += x >= x_min and x <= x_max and abs(y) < half_width
    return count


class InRowClassifier:
    """The paper's heuristic in/out-of-row classifier, with optional hysteresis.

    With ``hysteresis = h`` the robot enters the row at ``count >= n_inrow`` and leaves it only
    at ``count < n_inrow − h``, so that a count hovering at the threshold near a row end (a
    gap, leaf clutter) does not toggle the supervisor's mode several times; ``h = 0`` is the
    paper's plain threshold and the default. The default region (x from −0.2 to 1.5 m,
    |y| < 0.6 m) with ``h = 10`` (``AgentConfig.engineered``) switches, on the simulator's
    default stand, 0.4–0.7 m before the body centre enters the rows (the region looks ahead)
    and 0–0.4 m before it leaves them (the paper: ≈ 0.3 m), with about 70–150 points mid-lane.
    """

    def __init__(self, config: InRowConfig | None = None) -> None:
        """Builds the classifier.

        Args:
            config: The parameters; the defaults when None.
        """
        self.config = config or InRowConfig()
        self.in_row = False

    def reset(self, in_row: bool = False) -> None:
        """Starts an episode.

        Args:
            in_row: The state the hysteresis starts from.
        """
        self.in_row = bool(in_row)

    def update(self, points_body: np.ndarray) -> InRowResult:
        """Classifies one scan.

        Args:
            points_body: ``(k, 2)`` scan returns in the body frame [m] (x forward, y left), as
                from :meth:`cropnav_gym.geometry.LidarGeometry.points`.

        Returns:
            Whether the robot is in a row, and the point count.
        """
        points_body = np.asarray(points_body, dtype=np.float64)
        if points_body.ndim != 2 or points_body.shape[1] != 2:
            raise ValueError(f"points_body: expected shape (k, 2), got {points_body.shape}")
        cfg = self.config
        count = count_in_region(points_body, cfg)
        threshold = cfg.n_inrow - cfg.hysteresis if self.in_row else cfg.n_inrow
        self.in_row = count >= threshold
        return InRowResult(in_row=self.in_row, count=count)
