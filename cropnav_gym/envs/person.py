"""Plays the simulated person (``scenario.intervention``): follows the robot's progress along
the mission path and steps in when it is stuck or lost, putting it back on the path ahead of its
best progress in ``place`` mode.
"""

from __future__ import annotations

from cropnav_gym.envs.episode_info import INTERVENTION_LOST, INTERVENTION_NONE, INTERVENTION_STUCK
from cropnav_gym.envs.scenario import InterventionSpec
from cropnav_gym.sim.field import Field
from cropnav_gym.sim.mission import MissionPath
from cropnav_gym.sim.world import World


class Person:
    """The simulated person of one episode: watches the robot along the mission ``path`` of the
    ``field`` by the ``rules`` of ``scenario.intervention``.

    Attributes:
        progress: [m] the robot's best progress along the mission path.
        interventions: [-] how often the person has stepped in.
        stuck_since: (time [s], progress [m]) when the robot last made ``stuck_progress``.
    """

    def __init__(self, rules: InterventionSpec, path: MissionPath, field: Field) -> None:
        self.rules = rules
        self.path = path
        self.field = field
        self.progress = 0.0
        self.stuck_since = (0.0, 0.0)
        self.interventions = 0

    def follow(self, x: float, y: float) -> tuple[float, float]:
        """Follows the robot to (x, y) [m]; returns the progress it gained [m] and its distance
        from the mission path [m]."""
        s, off_path = self.path.project(x, y, self.progress - 2.0, self.progress + 5.0)
        gained = max(0.0, s - self.progress)
        self.progress += gained
        return gained, off_path

    def reason(self, off_path: float, x: float, y: float, now: float) -> int:
        """This step's intervention code
        (:data:`~cropnav_gym.envs.episode_info.INTERVENTION_REASONS`) at time ``now`` [s]."""
        rules = self.rules
        since_time, since_progress = self.stuck_since
        if self.progress - since_progress >= rules.stuck_progress:
            self.stuck_since = (now, self.progress)
        elif now - since_time >= rules.stuck_window:
            return INTERVENTION_STUCK
        if off_path > rules.corridor or not self.field.inside(x, y):
            return INTERVENTION_LOST
        return INTERVENTION_NONE

    def place(self, world: World) -> None:
        """Puts the robot back on the mission path, ``place_ahead`` ahead of its best progress."""
        path = self.path
        s = min(self.progress + self.rules.place_ahead, path.length)
        world.place(path.point_at(s))
        self.progress = max(self.progress, s)
        self.stuck_since = (world.time, self.progress)
