"""Test-wide settings and helpers: the hypothesis profiles, ``make_env``, ``drive`` and headless
rendering.

CI runs the ``ci`` profile: derandomised (each property draws the same examples on every run,
from a seed derived from the test's name), no example database, no deadline (an env build
takes as long as it takes on a loaded machine); each property sets its own ``max_examples``.
``HYPOTHESIS_PROFILE=explore`` draws fresh examples on every run instead, to hunt for new
failures locally.

The shared helpers, one copy each instead of one per test file:

- ``make_env`` (fixture): ``make_env(env_id, **kwargs)`` is ``gym.make``, and every env it made
  is closed when the test ends, passed or failed.
- ``drive`` (fixture): ``drive(env, policy, steps)`` is :func:`rollout`, one rollout of a
  policy (a driver, a CropNavAgent, a function, random or fixed actions) from a seeded reset,
  returned as a :class:`Rollout` (the observations, actions, rewards and infos, and whatever
  the test asked to record).
- ``headless`` (fixture): pygame draws without a display and matplotlib without a window, in
  this process and in the subprocesses a test starts with ``os.environ``.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Iterator
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "explore",
    parent=settings.get_profile("ci"),
    derandomize=False,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

#: What a headless test sets: SDL's dummy video and audio drivers (no window, no sound card)
#: and matplotlib's file-only backend.
HEADLESS = {"SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "MPLBACKEND": "Agg"}


@pytest.fixture
def headless(monkeypatch: pytest.MonkeyPatch) -> None:
    """Rendering without a display, for this test and the subprocesses it starts."""
    for name, value in HEADLESS.items():
        monkeypatch.setenv(name, value)


@pytest.fixture
def make_env() -> Iterator[Callable[..., gym.Env]]:
    """``gym.make`` whose envs are closed when the test ends."""
    made: list[gym.Env] = []

    def make(env_id: str = "CropNav-v0", **kwargs: Any) -> gym.Env:
        env = gym.make(env_id, **kwargs)
        made.append(env)
        return env

    yield make
    for env in reversed(made):
        env.close()


class Driver(Protocol):
    """A policy that starts each episode from the reset ``info``: the experiments' drivers
    (:mod:`cropnav_gym.experiments.drivers`) and the learning tasks' oracles."""

    def reset(self, info: dict[str, Any]) -> None: ...

    def act(self, observation: Any, info: dict[str, Any]) -> Any: ...


class StackAgent(Protocol):
    """The CropNav stack (:class:`cropnav_gym.stack.agent.CropNavAgent`, whatever its
    components)."""

    def reset(self, info: dict[str, Any] | None = None) -> None: ...

    def predict(self, observation: Any) -> tuple[np.ndarray, Any]: ...

    def carried(self) -> None: ...


#: A policy for :func:`rollout`: a driver, a stack agent, a function of the observation and
#: the last info, ``"random"`` (the action space's draws, seeded by the reset's seed) or one
#: action for every step.
Policy = Driver | StackAgent | Callable[[Any, dict[str, Any]], Any] | str | np.ndarray


@dataclasses.dataclass
class Rollout:
    """One rollout: index 0 of ``observations`` and ``infos`` is the reset's, index k + 1 the
    step's after ``actions[k]``; ``records[k]`` is what ``record`` returned after that step.
    ``resets`` holds the (observation, info) of each reset after an episode ended (with
    ``until_done=False``)."""

    observations: list[Any]
    infos: list[dict[str, Any]]
    actions: list[Any]
    rewards: list[float]
    records: list[Any]
    resets: list[tuple[Any, dict[str, Any]]] = dataclasses.field(default_factory=list)
    terminated: bool = False
    truncated: bool = False

    @property
    def steps(self) -> int:
        """How many steps were taken."""
        return len(self.actions)

    @property
    def info(self) -> dict[str, Any]:
        """The last info (the reset's when no step was taken)."""
        return self.infos[-1]

    @property
    def done(self) -> bool:
        """Whether the episode ended (terminated or truncated)."""
        return self.terminated or self.truncated

    @property
    def total_reward(self) -> float:
        return float(sum(self.rewards))


def rollout(
    env: gym.Env,
    policy: Policy,
    steps: int | None = None,
    *,
    seed: int | None = 0,
    options: dict[str, Any] | None = None,
    record: Callable[[gym.Env, Any], Any] | None = None,
    until_done: bool = True,
    observe: Callable[[gym.Env, Any], Any] | None = None,
) -> Rollout:
    """Reset ``env`` on ``seed`` and step it under ``policy``.

    Args:
        env: The env (``make_env``'s, or any).
        policy: A :class:`Driver` (reset with the reset's info, then ``act(observation,
            info)`` each step), a :class:`StackAgent` (driven as the experiments'
            ``StackDriver`` drives the stack: reset with the info, told ``carried()`` after
            an intervention, ``predict`` each step), a function ``(observation, info) ->
            action``, ``"random"`` (the action space's draws, the space seeded with
            ``seed``) or an action to send on every step.
        steps: At most this many steps; None: until the episode ends.
        seed: The reset's seed.
        options: The reset's options.
        record: Called as ``record(env, policy)`` after every step; its results are the
            rollout's ``records`` (what the env or the policy holds beyond the info).
        until_done: Stop when the episode ends; False: reset (unseeded) and go on from the
            new episode's reset (kept in ``resets``).
        observe: What the policy reads in place of each observation, ``observe(env,
            observation)`` (a learning task's base observation, which the stack reads when
            it labels the task's steps); the rollout keeps the env's own.
    """
    if steps is None and not until_done:
        raise ValueError("drive: steps=None needs until_done=True")
    reset = getattr(policy, "reset", None)
    act = _actor(env, policy, seed)
    observation, info = env.reset(seed=seed, options=options)
    if reset is not None:
        reset(info)
    run = Rollout([observation], [info], [], [], [])
    while steps is None or run.steps < steps:
        action = act(observation if observe is None else observe(env, observation), info)
        observation, reward, terminated, truncated, info = env.step(action)
        run.actions.append(action)
        run.rewards.append(float(reward))
        run.observations.append(observation)
        run.infos.append(info)
        if record is not None:
            run.records.append(record(env, policy))
        run.terminated, run.truncated = bool(terminated), bool(truncated)
        if terminated or truncated:
            if until_done:
                break
            observation, info = env.reset()
            run.resets.append((observation, info))
            if reset is not None:
                reset(info)
    return run


def _actor(env: gym.Env, policy: Policy, seed: int | None) -> Callable[[Any, dict[str, Any]], Any]:
    """``policy`` as a function of the observation and the last info."""
    if isinstance(policy, str):
        if policy != "random":
            raise ValueError(f"drive: unknown policy {policy!r} (a driver, a function, 'random')")
        env.action_space.seed(seed)
        return lambda observation, info: env.action_space.sample()
    if hasattr(policy, "carried"):
        return functools.partial(_stack_act, policy)
    if hasattr(policy, "act"):
        return policy.act
    if callable(policy):
        return policy
    return lambda observation, info: policy


def _stack_act(agent: StackAgent, observation: Any, info: dict[str, Any]) -> np.ndarray:
    """The stack's action: after an intervention the person who put the robot back on the
    path restarts it there, as in the experiments."""
    if info.get("intervention"):
        agent.carried()
    action, _ = agent.predict(observation)
    return action


@pytest.fixture(scope="session")
def drive() -> Callable[..., Rollout]:
    """The rollout helper, :func:`rollout` (session-scoped: module fixtures may use it)."""
    return rollout
