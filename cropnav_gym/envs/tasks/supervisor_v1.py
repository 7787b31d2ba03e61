"""CropNav-Supervisor-v1: the mode chosen on what the stack sensed from the newest observation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.envs.tasks.features import SENSED_FEATURE_NAMES, SensedHistory, sensed_features
from cropnav_gym.envs.tasks.supervisor import DECISION_PERIOD, SupervisorEnv
from cropnav_gym.stack.agent import Sensing
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.supervisor import Mode


class SupervisorV1Env(SupervisorEnv):
    """Choose the CropNav stack's navigation mode — in-row, out-row or recovery — from what the
    stack has just sensed, in place of its hand-built supervisor (paper §II.D).

    ## Description

    The whole CropNav stack runs inside, as in ``CropNav-Supervisor-v0``: MHE and EKF
    estimation, LiDAR row perception and the in-row classifier, the failure detector, reference
    generation and the MPC; only the supervisor's choice is the agent's. Each control step of
    the stack is split at the choice (:meth:`~cropnav_gym.stack.agent.CropNavAgent.sense`, then
    :meth:`~cropnav_gym.stack.agent.CropNavAgent.decide`): a step of this env finishes the
    pending control step in the chosen mode, steps the base env, and senses its new observation
    — gate, estimation, perception, the failure detector — which the next observation's features
    describe. So the agent chooses on the newest observation, as the hand-built supervisor does,
    and the features carry what the hand-built rules read over time: how long the in-row verdict
    has been out, μ̂'s recent minimum and trend, whether a recovery goes on.

    The rule of the ``cropnav-hold`` baseline (hold in-row through 1.5 s of missing row points,
    the failure detector's recoveries) is a function of these features alone:
    :class:`~cropnav_gym.envs.tasks.supervisor_rules.HoldRule` takes the same modes as that
    baseline, step for step.

    A decision holds for ``decision_period`` control steps (default 5, i.e. 0.5 s; see
    ``CropNav-Supervisor-v0`` for why); every control step within it senses and decides in the
    chosen mode.

    ## Action Space

    ``Discrete(3)``: 0 in-row, 1 out-row, 2 recovery
    (:data:`cropnav_gym.envs.tasks.features.MODES`), taken as ``CropNav-Supervisor-v0`` takes
    them: choosing recovery starts a recovery manoeuvre exactly as a detected failure does;
    choosing it again lets that recovery run until its path is driven back or the supervisor's
    recovery timeout (15 s by default) passes, after which the in-row verdict picks the mode
    until recovery is chosen anew; choosing in-row or out-row abandons a running recovery. An
    action is a whole number 0, 1 or 2 (a Python or numpy integer or float of that value, or an
    array of one such element); anything else raises ``ValueError``.

    ## Observation Space

    ``Box(-1, 1, (21,), float32)``: the features of
    :func:`~cropnav_gym.envs.tasks.features.sensed_features`
    (:data:`~cropnav_gym.envs.tasks.features.SENSED_FEATURE_NAMES`, the second table of
    :mod:`cropnav_gym.envs.tasks.features`): v0's 17 — in-row point count, in-row verdict,
    perception validity, d_lane, φ, μ̂, ν̂, failure verdict, GNSS reported std and fix, distance
    and bearing (sin, cos; relative to the EKF heading) to the next waypoint, the mode one-hot
    and the time in it — sensed from the newest observation, the mode and time in it those of
    the step before the choice; then the time since the in-row verdict last said in-row (on the
    simulated clock: it grows by one control period per control step), μ̂'s minimum over the
    last 2 s, μ̂'s change over them, and whether a recovery is under way and goes on.

    ## Rewards

    The base env's, summed over the decision's control steps: ``progress`` (+1 per metre),
    ``contact`` (−0.5 per plant contact), ``intervention`` (−20), ``completion`` (+50); the
    per-term sums are in ``info["rewards"]``.

    ## Starting State

    The base env's (the robot 2 m before the first waypoint, facing along the first lane) with
    the stack reset and its first observation sensed: out-row mode, μ̂ and ν̂ at their priors
    until the MHE has spoken.

    ## Reset options

    ``reset(seed=None, options=None)``: without a seed, the episode's seed is drawn from the
    env's generator in the train split, so that a pickled copy can replay the episode from it;
    ``options`` goes to the base env, which reads none of it (see :class:`CropNavEnv`).

    ## Episode End

    The base env's: the mission is complete or, with ``intervention="terminate"`` (the default),
    the first intervention. Truncates at the registered ``max_episode_steps`` = 1600 decisions
    (8000 control steps, the limit of ``CropNav-RandomField-v0``); it counts decisions, so pass
    ``max_episode_steps`` to ``gym.make`` along with another ``decision_period``.

    ## Arguments

    - ``preset``, ``scenario``: the base env's scenario (see :class:`CropNavEnv`).
    - ``intervention``: ``"terminate"`` (default, for training) or ``"place"`` (evaluation).
    - ``agent``: the stack's :class:`~cropnav_gym.stack.agent_config.AgentConfig` or a YAML path
      (e.g. ``agents/cropnav.yaml``); the defaults when None. Its ``control_period`` and
      ``wheel_speed_max`` must be the scenario's, or ``ValueError`` names the one that differs.
    - ``decision_period``: control steps per decision, an integer in [1, 100].
    - ``render_mode``: ``"rgb_array"`` or ``"human"``; the frame shows the stack's mode and
      reference.

    ## Info

    As ``CropNav-Supervisor-v0``'s: the base env's info of the decision's last control step with
    ``rewards`` summed over the decision, ``intervention`` the code of the first intervention
    within it (0 none), the stack's ``mode`` (an int, the mode of the decision's last control
    step) and ``recoveries``.

    ## Version History

    - v1: the features are sensed from the newest observation. v0's are the stack's belief
      after its last control step, 0.1 s older than the observation the chosen mode is applied
      to, so no v0 policy could take the hand-built supervisor's choices; and v0's cannot tell
      how long the row has been missing, which the ``cropnav-hold`` baseline reads. v1 adds
      that time, μ̂'s recent minimum and trend and whether a recovery goes on, on the task's
      own simulated clock (the supervisor's stands still while the mode is requested). The
      episodes, actions, rewards and infos are v0's: the same actions drive the same episode.
    - v0: the first release, frozen: the committed agent ``agents/ppo_supervisor`` is trained on
      its 17 features.
    """

    feature_names = SENSED_FEATURE_NAMES

    def __init__(
        self,
        preset: str = "random_field",
        scenario: str | Path | dict[str, Any] | Scenario | None = None,
        intervention: str | None = "terminate",
        agent: AgentConfig | str | Path | None = None,
        decision_period: int = DECISION_PERIOD,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(preset, scenario, intervention, agent, decision_period, render_mode)
        config = self.agent_config
        self.history = SensedHistory(config.control_period, config.mu_init)
        self._sensing: Sensing | None = None  # what the stack sensed from the newest observation

    def _start(self, info: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        self.history.reset()
        self._sense()
        return super()._start(info)

    def _control_step(self, mode: Mode) -> tuple[bool, dict[str, Any]]:
        """Finish the pending control step in ``mode``, step the base env, and sense its new
        observation."""
        action = self.agent.decide(mode)
        self.base.set_render_overlay(**self.agent.render_overlay())
        _, terminated, info = self._base_step(action)
        self._sense()
        return terminated, info

    def _sense(self) -> None:
        """The first half of the stack's control step on the newest observation."""
        self._sensing = self.agent.sense(self._observation)
        self.history.update(self._sensing)

    def _features(self) -> np.ndarray:
        return sensed_features(self.agent, self._observation, self._sensing, self.history)
