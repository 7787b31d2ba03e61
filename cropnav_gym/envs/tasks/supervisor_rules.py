"""Hand-built supervisor rules written on ``CropNav-Supervisor-v1``'s observation alone.

:class:`HoldRule` is the ``cropnav-hold`` baseline (the stack's supervisor with
``supervisor.inrow_hold``) as a fixed policy on the features of
:func:`~cropnav_gym.envs.tasks.features.sensed_features`: with ``decision_period=1`` it takes
that baseline's mode at every control step, so the baseline is inside the task's policy class.
It has the ``predict`` signature of stable-baselines3 policies, so that it runs wherever a
trained supervisor does::

    env = gym.make("CropNav-Supervisor-v1", decision_period=1)
    rule = HoldRule()
    obs, info = env.reset(seed=1_000_000)
    action, _ = rule.predict(obs)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cropnav_gym.envs.tasks.features import MODES, SENSED_FEATURE_NAMES, FeatureScales
from cropnav_gym.stack.supervisor import Mode

__all__ = ["HoldRule"]

_INDEX = {name: i for i, name in enumerate(SENSED_FEATURE_NAMES)}
_MODE_FEATURES = [_INDEX[name] for name in ("mode_in_row", "mode_out_row", "mode_recovery")]
# [s] below the resolution of the clock (a control step) and above the float32 rounding of its
# feature (about 1e-7 of its scale)
_CLOCK_TOLERANCE = 1e-3


@dataclass(frozen=True)
class HoldRule:
    """The stack's supervisor (§II.D) with the in-row hold, read off the v1 features.

    In priority order, as :meth:`Supervisor.update <cropnav_gym.stack.supervisor.Supervisor.update>`
    decides:

    1. in recovery, recovery while it goes on (``recovery_running``), else the in-row verdict's
       mode (in-row when ``time_since_in_row`` is 0);
    2. a failure verdict (``failure``) starts a recovery;
    3. in-row while the verdict says in-row, and, once in-row, until it has been out for
       ``hold`` (``time_since_in_row``); out-row otherwise.

    The verdict the rule reads is the one the supervisor takes (``time_since_in_row``). It is
    the supervisor without its ablation switches and with no grace after a recovery, as the
    ``cropnav-hold`` driver runs it.
    """

    hold: float = 1.5  # [s] the cropnav-hold driver's supervisor.inrow_hold
    scales: FeatureScales = field(default_factory=FeatureScales)  # those the features used

    def mode(self, features: np.ndarray) -> Mode:
        """The mode for one observation of ``CropNav-Supervisor-v1``."""
        features = np.asarray(features, dtype=np.float64)
        if features.shape != (len(SENSED_FEATURE_NAMES),):
            raise ValueError(
                f"features: expected shape ({len(SENSED_FEATURE_NAMES)},) of "
                f"CropNav-Supervisor-v1's observation, got {features.shape}"
            )
        current = MODES[int(np.argmax(features[_MODE_FEATURES]))]
        out_for = features[_INDEX["time_since_in_row"]] * self.scales.time_since_in_row  # [s]
        in_row = out_for < _CLOCK_TOLERANCE
        if current is Mode.RECOVERY:
            if features[_INDEX["recovery_running"]] > 0.5:
                return Mode.RECOVERY
            return Mode.IN_ROW if in_row else Mode.OUT_ROW
        if features[_INDEX["failure"]] > 0.5:
            return Mode.RECOVERY
        held = current is Mode.IN_ROW and out_for < self.hold - _CLOCK_TOLERANCE
        return Mode.IN_ROW if in_row or held else Mode.OUT_ROW

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action (a mode index) for one observation, or one per row of a batch."""
        observation = np.asarray(observation)
        if observation.ndim == 2:
            actions = [MODES.index(self.mode(row)) for row in observation]
            return np.array(actions, dtype=np.int64), state
        return np.array(MODES.index(self.mode(observation)), dtype=np.int64), state
