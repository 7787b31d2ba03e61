"""The part the learning tasks with the CropNav stack inside share: the base env, the stack, the
episode's seed and pickling.

The stack (:class:`~cropnav_gym.stack.agent.CropNavAgent`) is built once per env instance — its
casadi solvers take long to build — and reset at every episode. Its solver buffers do not
pickle, so a pickled env carries the stack's configuration, the episode's seed and the actions
taken since reset, and the unpickled copy replays them: the stack and the simulator resume in
exactly the state they had.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from cropnav_gym.envs.cropnav_env import CropNavEnv
from cropnav_gym.envs.scenario import Scenario
from cropnav_gym.envs.tasks.features import MODES
from cropnav_gym.seeds import TRAIN
from cropnav_gym.stack.agent import CropNavAgent
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.supervisor import Mode

#: ``info["mode"]`` codes: ``MODE_NAMES[code]`` is the mode's label, in the order of
#: :data:`~cropnav_gym.envs.tasks.features.MODES` (the Supervisor env's actions).
MODE_NAMES: tuple[str, ...] = tuple(mode.value for mode in MODES)

#: Episode seeds drawn from the env's generator lie in [0, SEED_RANGE): the train split, since
#: only training resets these envs without a seed.
SEED_RANGE = TRAIN.stop


def agent_config(agent: AgentConfig | str | Path | None) -> AgentConfig:
    """The stack's configuration from an ``agent`` argument (a config, a YAML path or None)."""
    if agent is None:
        return AgentConfig()
    if isinstance(agent, AgentConfig):
        return agent
    if isinstance(agent, str | Path):
        return AgentConfig.from_yaml(agent)
    raise ValueError(f"agent: expected an AgentConfig, a YAML path or None, got {agent!r}")


class StackTaskEnv(gym.Env):
    """A :class:`CropNavEnv` driven by the CropNav stack, which a learner steers.

    Subclasses define the spaces and three hooks: ``_start(info)`` gives the first observation
    and info after the stack and the base env are reset; ``_checked(action)`` validates an action
    (raising ``ValueError``; :func:`~cropnav_gym.envs.action.real_action` first) and
    returns it in the form ``_advance`` takes; ``_advance(action)`` runs one step of the task and
    returns Gymnasium's five-tuple. Every info, at reset and at every step, has the same keys
    of fixed types (see :class:`CropNavEnv`'s Info), to which :meth:`_info` adds ``mode`` and
    ``recoveries``.
    """

    metadata = CropNavEnv.metadata

    def __init__(
        self,
        preset: str,
        scenario: str | Path | dict[str, Any] | Scenario | None,
        intervention: str | None,
        agent: AgentConfig | str | Path | None,
        render_mode: str | None,
    ) -> None:
        self.base = CropNavEnv(
            preset=preset, scenario=scenario, intervention=intervention, render_mode=render_mode
        )
        self.agent_config = config = agent_config(agent)
        scenario_used = self.base.base_scenario
        if abs(config.control_period - scenario_used.control_period) > 1e-9:
            raise ValueError(
                f"agent.control_period: {config.control_period} s differs from the scenario's "
                f"control_period {scenario_used.control_period} s"
            )
        if abs(config.wheel_speed_max - scenario_used.robot.wheel_speed_max) > 1e-9:
            raise ValueError(
                f"agent.wheel_speed_max: {config.wheel_speed_max} m/s differs from the scenario's "
                f"robot.wheel_speed_max {scenario_used.robot.wheel_speed_max} m/s"
            )
        self.agent = CropNavAgent(config)
        self.render_mode = render_mode
        self._episode: tuple[int, dict[str, Any] | None] | None = None  # seed, options
        self._trace: list[Any] = []  # the checked actions since reset
        self._observation: dict[str, np.ndarray] = {}  # the base env's newest observation

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        # an explicit seed per episode lets a pickled copy replay the episode
        if seed is None:
            seed = int(self.np_random.integers(SEED_RANGE))
        self._episode = (seed, options)
        self._trace = []
        return self._begin()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        checked = self._checked(action)
        self._trace.append(checked)
        return self._advance(checked)

    def render(self) -> np.ndarray | None:
        return self.base.render()

    def close(self) -> None:
        self.base.close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["agent"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.agent = CropNavAgent(self.agent_config)
        if self._episode is not None:
            self._begin()
            for action in self._trace:
                self._advance(action)

    def _begin(self) -> tuple[np.ndarray, dict[str, Any]]:
        seed, options = self._episode
        self._observation, info = self.base.reset(seed=seed, options=options)
        self.agent.reset(info)
        return self._start(info)

    def _stack_action(self, mode: Mode | None = None) -> np.ndarray:
        """One control step of the stack on the newest observation: its wheel action."""
        action = self.agent.act(self._observation, mode)
        if self.render_mode is not None:  # the overlay reads the step's whole telemetry
            self.base.set_render_overlay(**self.agent.render_overlay())
        return action

    def _base_step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """One control step of the base env: reward, terminated and info."""
        self._observation, reward, terminated, _, info = self.base.step(action)
        if info["intervention"]:
            self.agent.carried()  # the person put it back on the path and restarts it there
        return reward, terminated, info

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        """The base env's info with the stack's ``mode`` (an int, :data:`MODE_NAMES`; before
        the stack's first step the mode it starts in, out-row) and ``recoveries`` (int,
        recoveries started this episode) added."""
        telemetry = self.agent.telemetry
        mode = self.agent.supervisor.mode.value if telemetry is None else telemetry.mode
        return {
            **info,
            "mode": MODE_NAMES.index(mode),
            "recoveries": int(self.agent.supervisor.recoveries),
        }

    def _start(self, info: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        raise NotImplementedError

    def _checked(self, action: Any) -> Any:
        raise NotImplementedError

    def _advance(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        raise NotImplementedError
