"""Under-canopy LiDAR perception: the lane estimate with its EKF, and the in-row classifier."""

from cropnav_gym.stack.perception.inrow import (
    InRowClassifier,
    InRowConfig,
    InRowResult,
    count_in_region,
)
from cropnav_gym.stack.perception.row_lines import RowLine
from cropnav_gym.stack.perception.rows import LaneEstimate, RowPerception, RowPerceptionConfig

__all__ = [
    "InRowClassifier",
    "InRowConfig",
    "InRowResult",
    "LaneEstimate",
    "RowLine",
    "RowPerception",
    "RowPerceptionConfig",
    "count_in_region",
]
