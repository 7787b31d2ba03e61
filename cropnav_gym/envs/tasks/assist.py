"""CropNav-Assist-v0: the CropNav stack drives and a learned residual corrects its commands."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from cropnav_gym.config import check_range
from cropnav_gym.envs.action import real_action
from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.envs.tasks.features import FEATURE_NAMES, stack_features
from cropnav_gym.envs.tasks.stack_task import StackTaskEnv
from cropnav_gym.stack.agent_config import AgentConfig


class AssistEnv(StackTaskEnv):
    """Add a bounded residual to the CropNav stack's wheel commands.

    ## Description

    The whole CropNav stack drives the base env :class:`CropNavEnv` (the domain-randomised
    fields of ``CropNav-RandomField-v0`` by default), its hand-built supervisor included; every
    control step (0.1 s) the agent sees the stack's features and its proposed wheel command and
    adds a correction. The stack is told what the robot was actually commanded, so its MHE,
    EKF and lane filter integrate the corrected command.

    The residual is the only action: when to recover is the Supervisor env's question
    (``CropNav-Supervisor-v0``), and a continuous action alone keeps this a plain
    continuous-control task.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: left and right residuals; the robot gets
    ``clip(stack + residual_scale · residual, -1, 1)`` in the base env's units (fractions of
    the 1.2 m/s wheel-speed limit), so with the default ``residual_scale = 0.2`` the correction
    is at most ±0.24 m/s per wheel. Residuals outside [-1, 1] are clipped, however large (1e300
    reads as 1); NaN or inf, a wrong shape, or a complex, bool, string or object dtype raise
    ``ValueError``. A zero residual reproduces the stack exactly.

    ## Observation Space

    ``Box(-1, 1, (19,), float32)``: the 17 features of :mod:`cropnav_gym.envs.tasks.features` (as in
    ``CropNav-Supervisor-v0``, here from the stack's step on the newest observation) followed by
    the stack's proposed command for this step (left, right, fractions of the wheel-speed limit).

    ## Rewards

    The base env's: ``progress`` (+1 per metre), ``contact`` (−0.5 per plant contact),
    ``intervention`` (−20), ``completion`` (+50), each in ``info["rewards"]``.

    ## Starting State

    The base env's (the robot 2 m before the first waypoint, facing along the first lane); the
    stack is reset and has proposed its first command.

    ## Reset options

    As ``CropNav-Supervisor-v0``'s: without a seed, the episode's seed is drawn from the env's
    generator in the train split; ``options`` goes to the base env, which reads none of it.

    ## Episode End

    The base env's: the mission is complete or, with ``intervention="terminate"`` (the default),
    the first intervention. Truncates at the registered ``max_episode_steps`` = 8000 control
    steps (as ``CropNav-RandomField-v0``).

    ## Arguments

    - ``preset``, ``scenario``: the base env's scenario (see :class:`CropNavEnv`).
    - ``intervention``: ``"terminate"`` (default, for training) or ``"place"`` (evaluation).
    - ``agent``: the stack's :class:`~cropnav_gym.stack.agent_config.AgentConfig` or a YAML path;
      the defaults when None. Its ``control_period`` and ``wheel_speed_max`` must be the
      scenario's, or ``ValueError`` names the one that differs.
    - ``residual_scale``: the residual's bound as a fraction of the wheel-speed limit, in
      (0, 2].
    - ``render_mode``: ``"rgb_array"`` or ``"human"``.

    ## Info

    The base env's info (ground truth, counters, rewards, the mission; the same keys and types
    at reset and at every step) with the stack's ``mode`` (an int,
    :data:`~cropnav_gym.envs.tasks.stack_task.MODE_NAMES`) and ``recoveries``,
    ``stack_action`` (2,) float32, the stack's proposal for the step just taken (at reset, its
    first proposal, the one the observation ends with), and ``applied_action`` (2,) float32,
    what the robot got (zeros at reset).

    ## Version History

    - v0: the first release (cropnav-gym 0.1.0), frozen: its episodes are recorded in
      ``tests/env_versions.json`` and a change that moves them makes a ``-v1``.
    """

    def __init__(
        self,
        preset: str = "random_field",
        scenario: str | Path | dict[str, Any] | Scenario | None = None,
        intervention: str | None = "terminate",
        agent: AgentConfig | str | Path | None = None,
        residual_scale: float = 0.2,
        render_mode: str | None = None,
    ) -> None:
        check_range("residual_scale", residual_scale, 0.0, 2.0, low_open=True)
        super().__init__(preset, scenario, intervention, agent, render_mode)
        self.residual_scale = float(residual_scale)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, (len(FEATURE_NAMES) + 2,), np.float32)
        self._proposal = np.zeros(2, np.float32)  # the stack's command for the coming step

    def _start(self, info: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        self._proposal = self._stack_action()
        applied = np.zeros(2, np.float32)
        return self._features(), self._info(
            {**info, "stack_action": self._proposal.copy(), "applied_action": applied}
        )

    def _checked(self, action: Any) -> np.ndarray:
        # clipped in the action's own precision first: a finite 1e300 cast to float32 is inf
        residual = real_action(action, (2,))
        return np.clip(residual, -1.0, 1.0).astype(np.float32)

    def _advance(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        proposal = self._proposal
        correction = np.float32(self.residual_scale) * action
        applied = np.clip(proposal + correction, -1.0, 1.0).astype(np.float32)
        if not np.array_equal(applied, proposal):
            # otherwise the stack keeps its own, unrounded command: a zero residual is exact
            self.agent.set_applied_action(applied)
        reward, terminated, info = self._base_step(applied)
        self._proposal = self._stack_action()
        info = self._info({**info, "stack_action": proposal, "applied_action": applied})
        return self._features(), reward, terminated, False, info

    def _features(self) -> np.ndarray:
        return np.concatenate([stack_features(self.agent, self._observation), self._proposal])
