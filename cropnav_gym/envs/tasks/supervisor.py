"""CropNav-Supervisor-v0: a learned supervisor chooses the CropNav stack's navigation mode."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from cropnav_gym.envs.action import real_action
from cropnav_gym.envs.episode_info import INTERVENTION_NONE
from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.envs.tasks import LEARNING_TASKS
from cropnav_gym.envs.tasks.features import FEATURE_NAMES, MODES, stack_features
from cropnav_gym.envs.tasks.stack_task import StackTaskEnv
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.supervisor import Mode

MAX_DECISION_PERIOD = 100  # [control steps] 10 s at the default 0.1 s step
#: [control steps] per decision by default: the task's declaration owns it (envs.tasks).
DECISION_PERIOD = LEARNING_TASKS["CropNav-Supervisor-v0"].decision_steps


class SupervisorEnv(StackTaskEnv):
    """Choose the CropNav stack's navigation mode — in-row, out-row or recovery — from compact
    features, in place of its hand-built supervisor (paper §II.D).

    ## Description

    The whole CropNav stack runs inside: MHE and EKF estimation, LiDAR row perception and the
    in-row classifier, the failure detector, reference generation and the MPC. Only the
    supervisor's choice is the agent's: which reference the MPC tracks — the lane centre from
    the LiDAR (in-row), the GNSS waypoint path (out-row), or the recovery manoeuvre, a reverse
    drive along the last seconds of estimated poses. The base env is :class:`CropNavEnv` on the
    domain-randomised fields of ``CropNav-RandomField-v0`` by default.

    A decision holds for ``decision_period`` control steps (default 5, i.e. 0.5 s). The
    hand-built supervisor's switches are rare — a lane entry or exit every minute or so, a
    recovery of 3–6 s — and half a second is 0.3 m of travel at cruise speed, less than the
    in-row classifier's own look-ahead (0.4–0.7 m); deciding every 0.5 s rather than every 0.1 s
    makes an episode five times fewer decisions, which shortens PPO's credit assignment.

    ## Action Space

    ``Discrete(3)``: 0 in-row, 1 out-row, 2 recovery
    (:data:`cropnav_gym.envs.tasks.features.MODES`). Choosing recovery starts a recovery manoeuvre
    exactly as a detected failure does; choosing it again lets that recovery run until its path is
    driven back or the supervisor's recovery timeout (15 s by default) passes, after which the
    in-row verdict picks the mode until recovery is chosen anew. Choosing in-row or out-row
    abandons a running recovery. See :meth:`cropnav_gym.stack.agent.CropNavAgent.act`. An action
    is a whole number 0, 1 or 2: a Python or numpy integer or float of that value (``1.0`` is
    out-row), or an array of one such element; any other value (``1.5``, 3), size, or a
    complex, bool, string or object dtype raises ``ValueError``.

    ## Observation Space

    ``Box(-1, 1, (17,), float32)``: the features of :mod:`cropnav_gym.envs.tasks.features` — in-row
    point count, in-row verdict, perception validity, d_lane, φ, μ̂, ν̂, failure verdict, GNSS
    reported std and fix, distance and bearing (sin, cos; relative to the EKF heading) to the
    next waypoint, the mode one-hot and the time in it. The stack's features are from its last
    control step, 0.1 s before the decision takes effect; GNSS and waypoint from the newest
    observation.

    ## Rewards

    The base env's, summed over the decision's control steps: ``progress`` (+1 per metre),
    ``contact`` (−0.5 per plant contact), ``intervention`` (−20), ``completion`` (+50); the
    per-term sums are in ``info["rewards"]``.

    ## Starting State

    The base env's (the robot 2 m before the first waypoint, facing along the first lane) with
    the stack reset: out-row mode, μ̂ and ν̂ at their priors.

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

    The base env's info of the decision's last control step (ground truth, counters, the
    mission; the same keys and types at reset and at every step) with ``rewards`` summed over
    the decision, ``intervention`` the code of the first intervention within it (0 none), and
    the stack's ``mode`` (an int: :data:`~cropnav_gym.envs.tasks.stack_task.MODE_NAMES`, the
    order of the actions) and ``recoveries`` (recoveries started this episode).

    ## Version History

    - v1 (:class:`~cropnav_gym.envs.tasks.supervisor_v1.SupervisorV1Env`): the features are
      sensed from the newest observation, and add what the hand-built rules read over time.
    - v0: the first release, frozen: the committed agent ``agents/ppo_supervisor`` is trained on
      its 17 features.
    """

    #: The observation's features, in order (:mod:`cropnav_gym.envs.tasks.features`).
    feature_names: tuple[str, ...] = FEATURE_NAMES

    def __init__(
        self,
        preset: str = "random_field",
        scenario: str | Path | dict[str, Any] | Scenario | None = None,
        intervention: str | None = "terminate",
        agent: AgentConfig | str | Path | None = None,
        decision_period: int = DECISION_PERIOD,
        render_mode: str | None = None,
    ) -> None:
        if (
            isinstance(decision_period, bool)
            or not isinstance(decision_period, int | np.integer)
            or not 1 <= decision_period <= MAX_DECISION_PERIOD
        ):
            raise ValueError(
                f"decision_period: must be an integer in [1, {MAX_DECISION_PERIOD}] control "
                f"steps, got {decision_period!r}"
            )
        super().__init__(preset, scenario, intervention, agent, render_mode)
        self.decision_period = int(decision_period)
        self.action_space = spaces.Discrete(len(MODES))
        shape = (len(self.feature_names),)
        self.observation_space = spaces.Box(-1.0, 1.0, shape, np.float32)

    def _start(self, info: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        return self._features(), self._info(info)

    def _checked(self, action: Any) -> int:
        value = real_action(action)
        index = value.reshape(()).item() if value.size == 1 else None
        if index is None or index != int(index) or not (0 <= index < len(MODES)):
            raise ValueError(
                f"action: expected a mode index 0 (in-row), 1 (out-row) or 2 (recovery), "
                f"got {action!r}"
            )
        return int(index)

    def _advance(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        mode = MODES[action]
        rewards: dict[str, float] = {}
        reason = INTERVENTION_NONE
        for _ in range(self.decision_period):
            terminated, info = self._control_step(mode)
            for term, value in info["rewards"].items():
                rewards[term] = rewards.get(term, 0.0) + value
            if reason == INTERVENTION_NONE:
                reason = info["intervention"]
            if terminated:
                break
        info = self._info({**info, "rewards": rewards, "intervention": reason})
        return self._features(), float(sum(rewards.values())), terminated, False, info

    def _control_step(self, mode: Mode) -> tuple[bool, dict[str, Any]]:
        """One control step in ``mode``: the stack's step on the newest observation, then the
        base env's; whether it terminated, and its info."""
        _, terminated, info = self._base_step(self._stack_action(mode))
        return terminated, info

    def _features(self) -> np.ndarray:
        """The observation: the stack's features after its last step and the newest
        observation's."""
        return stack_features(self.agent, self._observation)
