"""Drivers: who chooses the actions in an episode (the stack, its ablations, an oracle, a policy).

A driver is built once and reset per episode, so the stack's casadi solvers are built once per
process. :data:`DRIVERS` maps the names the CLI and the protocols use to factories;
:data:`STACK_DRIVERS` are those that are the stack, which a stack config (``--agent PATH``, a
sparse ``AgentConfig`` YAML such as ``agents/cropnav.yaml``) configures.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cropnav_gym.oracle import OracleConfig, OraclePursuit


class Driver:
    """One way of choosing actions; ``label`` is what tables and plots call it."""

    label = ""

    def reset(self, info: dict[str, Any]) -> None:
        """Start an episode from the env's reset ``info`` (the mission, the start pose)."""
        raise NotImplementedError

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        """The action for this step, from the observation and the last step's ``info`` (the
        oracle drives on its true pose; the stack reads only whether the person stepped in)."""
        raise NotImplementedError

    @property
    def recoveries(self) -> int:
        """Recovery manoeuvres started since the reset (0 for drivers without any)."""
        return 0

    def render_overlay(self) -> dict[str, Any]:
        """What the env's renderer should draw for this driver (its mode, its reference)."""
        return {"mode": None, "reference": None}


class OracleDriver(Driver):
    """Pure pursuit on the true pose: an upper bound, not a navigation system.

    Args:
        config: The pursuit's settings (its speed, look-ahead); None: the defaults.
    """

    label = "ground-truth oracle (OraclePursuit, reads the true pose)"

    def __init__(self, config: OracleConfig | None = None) -> None:
        self.oracle = OraclePursuit(config)

    def reset(self, info: dict[str, Any]) -> None:
        self.oracle.reset(info)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        return self.oracle.act(info)


#: Labels of the stack's ablations.
ABLATION_LABELS = {
    "full": "",
    "no_recovery": ", without recovery",
    "gnss_only": ", GNSS only",
    "engineered": " with the rules it had beyond the paper",
}

#: [s] The hand-built supervisor rule that a learned supervisor is compared with: hold in-row
#: through this long a loss of row points. Fixed before any run, from the leaf occlusions the
#: LiDAR model documents (0.5–3 s): long enough for most of them, short enough that a robot
#: leaving the rows at a headland goes out-row within two metres at 1.2 m/s. Not tuned.
INROW_HOLD = 1.5


class StackDriver(Driver):
    """The CropNav stack, seeing only the observations (the reset ``info`` gives the mission).

    Args:
        ablation: The paper's ablation (a key of :data:`ABLATION_LABELS`).
        config: The stack's YAML config (``AgentConfig``); None: the defaults.
        inrow_hold: Overrides ``supervisor.inrow_hold`` [s] when given.
    """

    def __init__(
        self, ablation: str = "full", config: str | None = None, inrow_hold: float | None = None
    ) -> None:
        from cropnav_gym.stack.agent import CropNavAgent
        from cropnav_gym.stack.agent_config import AgentConfig

        agent_config = AgentConfig() if config is None else AgentConfig.from_yaml(config)
        if inrow_hold is not None:
            supervisor = dataclasses.replace(agent_config.supervisor, inrow_hold=inrow_hold)
            agent_config = dataclasses.replace(agent_config, supervisor=supervisor)
        self.agent = CropNavAgent(agent_config.ablation(ablation))
        details = ABLATION_LABELS[ablation]
        if config is not None:
            details += f", config {Path(config).name}"
        if inrow_hold is not None:
            details += f", holds in-row through {inrow_hold:g} s"
        self.label = f"CropNav stack{details} (observations only)"

    def reset(self, info: dict[str, Any]) -> None:
        self.agent.reset(info)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        if info.get("intervention"):
            self.agent.carried()  # the person put it back on the path and restarts it there
        action, _ = self.agent.predict(observation)
        return action

    @property
    def recoveries(self) -> int:
        return self.agent.supervisor.recoveries

    def render_overlay(self) -> dict[str, Any]:
        return self.agent.render_overlay()


class RowFollowerDriver(StackDriver):
    """The stack as a row follower only: in-row mode on every step (the perception path and
    the MPC), never the GNSS waypoint path nor a recovery; what a learned row follower
    replaces."""

    def __init__(self, config: str | None = None) -> None:
        super().__init__("full", config)
        details = "" if config is None else f", config {Path(config).name}"
        self.label = (
            f"CropNav stack as a row follower (in-row mode throughout{details}, observations only)"
        )

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        from cropnav_gym.stack.supervisor import Mode

        if info.get("intervention"):
            self.agent.carried()
        return self.agent.act(observation, mode=Mode.IN_ROW)


class PolicyDriver(Driver):
    """Any policy with stable-baselines3's ``predict(observation, deterministic=True)``, e.g. a
    trained PPO agent on the env it was trained on. Recoveries are the env's count
    (``info["recoveries"]``, which the learning tasks around the stack report)."""

    def __init__(self, policy: Any, label: str) -> None:
        self.policy = policy
        self.label = label
        self._recoveries = 0

    def reset(self, info: dict[str, Any]) -> None:
        self._recoveries = int(info.get("recoveries", 0))
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(info)

    def act(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        self._recoveries = int(info.get("recoveries", self._recoveries))
        return self.predict(observation)

    def predict(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The policy's deterministic action for ``observation``."""
        action, _ = self.policy.predict(observation, deterministic=True)
        return np.asarray(action)

    @property
    def recoveries(self) -> int:
        return self._recoveries


PPO_PREFIX = "ppo:"


def ppo_driver(path: str) -> PolicyDriver:
    """A trained agent (a model zip, or the folder holding ``model.zip``) as a driver, of any
    algorithm the trainer has (the prefix is ``ppo:`` for each of them).

    The agent is loaded as :func:`cropnav_gym.load` loads it, checked against the env its
    ``config.yml`` records: a damaged zip or a model of another task is a ConfigError naming
    the file, before any episode. Sets torch to one thread in this process: the policy sees
    one observation at a time, where more threads only add overhead, and the runner's workers,
    one per core, would otherwise each spin a thread per core against the others.
    """
    import torch

    from cropnav_gym.loading import load

    torch.set_num_threads(1)
    policy, env = load(path)
    env.close()
    # the label names the algorithm the agent was trained with (PPO, SAC, QRDQN)
    return PolicyDriver(policy, f"{type(policy).__name__} agent {Path(path).name}")


RLLIB_PREFIX = "rllib:"
#: The file that makes a folder an RLlib run (``cropnav train --engine rllib``): its env steps,
#: recipe hash, env id and env kwargs, beside RLlib's ``checkpoint/``.
RLLIB_RUN_FILE = "rllib.json"
#: The RLlib policy class, named as a string: ray is an optional extra, and its module
#: (cropnav_gym.ray) sits above the experiments.
RLLIB_POLICY = "cropnav_gym.ray.train:RLlibPolicy"


def rllib_driver(path: str) -> PolicyDriver:
    """An RLlib run folder of ``cropnav train --engine rllib`` as a driver (the ray extra).

    Raises:
        FileNotFoundError: no run folder at ``path``.
        ConfigError: its ``rllib.json`` is damaged, names an unregistered env id, or the
            folder has no policy checkpoint; the message names the file.
    """
    import importlib

    import torch

    check_rllib_run(Path(path))
    torch.set_num_threads(1)  # as ppo_driver: one observation at a time
    module, _, name = RLLIB_POLICY.partition(":")
    policy_class = getattr(importlib.import_module(module), name)
    return PolicyDriver(policy_class(path), f"RLlib PPO agent {Path(path).name}")


#: The keys every ``rllib.json`` holds (``lidar_encoder`` may be left out).
RLLIB_RUN_KEYS = ("env_steps", "iterations", "recipe_hash", "env_id", "env_kwargs")
#: Where an RLlib run folder keeps its policy, below the folder.
RLLIB_MODULE = ("checkpoint", "learner_group", "learner", "rl_module", "default_policy")


def check_rllib_run(run: Path) -> None:
    """Check what an RLlib run folder must hold before Ray reads it: ``rllib.json`` with the
    registered env id and its env kwargs, and the policy module's checkpoint folder."""
    import json

    import gymnasium as gym

    from cropnav_gym.config import ConfigError

    state_path = run / RLLIB_RUN_FILE
    if not state_path.is_file():
        raise FileNotFoundError(f"{run}: no {RLLIB_RUN_FILE}, not a cropnav RLlib run folder")
    try:
        state = json.loads(state_path.read_bytes())
    except (OSError, ValueError) as error:
        raise ConfigError(f"{state_path}: not valid JSON ({error})") from None
    if not isinstance(state, dict):
        raise ConfigError(f"{state_path}: not a JSON object")
    missing = sorted(set(RLLIB_RUN_KEYS) - set(state))
    unknown = sorted(set(state) - {*RLLIB_RUN_KEYS, "lidar_encoder"})
    if missing or unknown:
        raise ConfigError(
            f"{state_path}: not a cropnav RLlib run's record ("
            + "; ".join(
                f"{what}: {', '.join(keys)}"
                for what, keys in (("missing", missing), ("unknown", unknown))
                if keys
            )
            + ")"
        )
    env_id, env_kwargs = state.get("env_id"), state.get("env_kwargs")
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ConfigError(f"{state_path}: env_id {env_id!r} is not a registered env id")
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{state_path}: env_kwargs must be a mapping")
    if not run.joinpath(*RLLIB_MODULE).is_dir():
        raise ConfigError(
            f"{run.joinpath(*RLLIB_MODULE)}: missing; the run has no policy checkpoint"
        )


#: A stack with its own config: ``cropnav:<path of an AgentConfig YAML>``.
STACK_PREFIX = "cropnav:"

#: A user's own policy: ``policy:<module:factory or path/to/file.py:factory>``
#: (:mod:`cropnav_gym.experiments.user_policy`).
POLICY_PREFIX = "policy:"


def user_policy_driver(spec: str) -> Driver:
    """A user's policy (``module:factory`` or ``file.py:factory``) as a driver."""
    from cropnav_gym.experiments.user_policy import UserPolicyDriver

    return UserPolicyDriver(spec)


def _oracle(name: str) -> Callable[[str | None], Driver]:
    """The factory of the privileged oracle ``name`` of :mod:`cropnav_gym.experiments.oracles`
    (imported when one is made: its drivers build on this module's)."""

    def factory(config: str | None) -> Driver:
        from cropnav_gym.experiments import oracles

        return getattr(oracles, name)(config)

    return factory


#: The drivers that are the stack: name -> factory of the stack config's path (None: the
#: defaults). Each applies its ablation or rule on top of that config.
STACK_DRIVERS: dict[str, Callable[[str | None], Driver]] = {
    "cropnav": lambda config: StackDriver("full", config),
    "cropnav-hold": lambda config: StackDriver("full", config, inrow_hold=INROW_HOLD),
    "row-follower": RowFollowerDriver,
    "no-recovery": lambda config: StackDriver("no_recovery", config),
    "gnss-only": lambda config: StackDriver("gnss_only", config),
    "cropnav-engineered": lambda config: StackDriver("engineered", config),
    # the learning tasks' privileged oracles that are the stack with one decision from truth
    "oracle-supervisor": _oracle("SupervisorOracle"),
    "oracle-assist": _oracle("AssistOracle"),
}

#: Driver names (``--driver`` and :attr:`Protocol.driver`) -> factories.
DRIVERS: dict[str, Callable[[], Driver]] = {
    **{name: functools.partial(factory, None) for name, factory in STACK_DRIVERS.items()},
    "oracle": OracleDriver,
    "oracle-row-follow": functools.partial(_oracle("RowFollowOracle"), None),
}

#: Drivers named by a prefix and a path -> (what the path is, factory).
PATH_DRIVERS: dict[str, tuple[str, Callable[[str], Driver]]] = {
    PPO_PREFIX: ("the path of a trained agent", ppo_driver),
    RLLIB_PREFIX: ("the run folder of an RLlib agent (cropnav train --engine rllib)", rllib_driver),
    STACK_PREFIX: ("the path of a stack config YAML", lambda path: StackDriver(config=path)),
    POLICY_PREFIX: ("a policy's module:factory or file.py:factory", user_policy_driver),
}


def check_driver(name: str) -> None:
    """Raise ValueError unless ``name`` is a key of :data:`DRIVERS` or ``<prefix><path>`` with a
    prefix of :data:`PATH_DRIVERS` (``ppo:<path>``, ``rllib:<run>``, ``cropnav:<path.yaml>``)."""
    for prefix, (what, _) in PATH_DRIVERS.items():
        if name.startswith(prefix):
            if not name[len(prefix) :]:
                raise ValueError(f"driver: {prefix!r} needs {what}")
            return
    if name not in DRIVERS:
        known = ", ".join([*DRIVERS, *(prefix + "<path>" for prefix in PATH_DRIVERS)])
        raise ValueError(f"driver: unknown {name!r}; known: {known}")


def make_driver(name: str, agent: str | None = None) -> Driver:
    """The driver called ``name``: a key of :data:`DRIVERS`, ``ppo:<path>`` or
    ``cropnav:<path.yaml>``.

    Args:
        name: The driver's name.
        agent: A stack config YAML for the drivers of :data:`STACK_DRIVERS` (None: the
            defaults). The others ignore it: the oracle and trained agents are not the stack,
            and ``cropnav:<path.yaml>`` names its own config.
    """
    check_driver(name)
    for prefix, (_, factory) in PATH_DRIVERS.items():
        if name.startswith(prefix):
            return factory(name[len(prefix) :])
    if name in STACK_DRIVERS:
        return STACK_DRIVERS[name](agent)
    return DRIVERS[name]()
