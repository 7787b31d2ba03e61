"""The perception stage of the stack: the lane filter and the in-row classifier on the gated scan.

:class:`LidarRowPerception` is the stack's default row perception
(:class:`~cropnav_gym.stack.components.PerceptionComponent`): the scan becomes body-frame points
(the LiDAR's beam geometry), the lane filter (§II.C) and the in-row classifier (§II.D) read them,
and the in-row verdict the supervisor takes is the classifier's, through the optional gates of
the stack's config (``inrow_requires_lane``, ``lane_phi_max``).
"""

from __future__ import annotations

from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.gates import Readings
from cropnav_gym.stack.perception.inrow import InRowClassifier
from cropnav_gym.stack.perception.rows import RowPerception
from cropnav_gym.stack.telemetry import Perception, StateEstimate

__all__ = ["LidarRowPerception"]


class LidarRowPerception:
    """The lane estimate and the in-row verdict from the LiDAR scan (paper §II.C–D).

    Args:
        config: The stack's config (``lidar``, ``rows``, ``inrow``, ``control_period`` and the
            in-row gates).

    Attributes:
        rows: The lane filter.
        inrow: The in-row classifier.
    """

    def __init__(self, config: AgentConfig) -> None:
        self.config = config
        self.lidar = config.lidar
        self.rows = RowPerception(config.rows)
        self.inrow = InRowClassifier(config.inrow)

    def reset(self) -> None:
        """Forgets the lane and the classifier's history (a new episode, or a restart)."""
        self.rows.reset()
        self.inrow.reset()

    def perceive(
        self, readings: Readings, estimate: StateEstimate, command: tuple[float, float]
    ) -> Perception:
        """Perceive: the lane filter and the in-row classifier on the scan (§II.C–D).

        Args:
            readings: The step's gated readings (the scan, invalid beams as no return).
            estimate: The estimation stage's result (μ̂, ν̂ for the lane filter's prediction).
            command: The ``(v, ω)`` commanded over the last step.
        """
        cfg = self.config
        points = self.lidar.points(readings.lidar)
        lane = self.rows.update(points, command, estimate.mu, estimate.nu, cfg.control_period)
        classifier = self.inrow.update(points)
        in_row = classifier.in_row  # §II.D: the classifier alone, unless a gate is configured
        if cfg.inrow_requires_lane:
            in_row = in_row and lane.tracking
        if cfg.lane_phi_max is not None:
            in_row = in_row and abs(lane.phi) < cfg.lane_phi_max
        return Perception(lane=lane, classifier=classifier, in_row=in_row)
