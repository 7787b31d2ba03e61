"""Imitation of the CropNav stack before RL: a policy that starts from the stack's driving.

PPO from scratch on ``CropNav-RowFollow-v0`` learns to drive along a lane, not to hold its
centre: 2 M steps ended at 14 cm lateral RMS, the stack's LiDAR row follower holds 6 cm; with
this imitation first (and the bird's-eye grid observation), 500 k PPO steps reached 2.7 cm. A
recipe's ``imitation`` section (:class:`Imitation`) first teaches the PPO policy what the stack
does, then PPO goes on from there:

1. **Expert episodes with noise** (DART, Laskey et al. 2017): the stack drives the task's env;
   the robot is given the stack's action plus Gaussian noise, and the stack is told so
   (:meth:`CropNavAgent.set_applied_action`), so that the data shows how the stack corrects
   errors it would otherwise never make. The label is the stack's own action.
2. **DAgger rounds** (Ross et al. 2011): in each round the current policy drives an episode with
   probability ``rounds[k]`` (else the noisy stack does); the stack, running alongside on the
   same observations, labels every step.
3. After the expert episodes and after each round, the policy's mean action is fitted to every
   label so far (mean squared error, Adam); at the end the value function is fitted to the
   episodes' discounted returns, so that PPO's first advantages are not noise.

The learner is PPO's actor-critic or SAC's actor and critics (:class:`_Learner`): for SAC the
mean action is the squashed Gaussian's (``tanh`` of its mean), the critics are fitted to the
discounted returns of the actions applied, and every transition of the episodes can go into its
replay buffer (:func:`prefill_replay_buffer`): off-policy learning seeded with the
demonstrations.

The env must expose the base env's observation (``env.unwrapped.raw_observation``, as
:class:`cropnav_gym.envs.tasks.row_follow.RowFollowEnv` does): the stack reads the full sensor
set, the policy the task's observation. Episodes are seeded ``seed + IMITATION_SEED_OFFSET + i``
and the noise, the drivers and the minibatches draw from generators seeded by ``seed``: the
same recipe gives the same policy.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from cropnav_gym import seeds
from cropnav_gym.config import ConfigError, check_range

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

logger = logging.getLogger(__name__)

#: Imitation episodes are seeded from ``seed + IMITATION_SEED_OFFSET``: apart from the training
#: envs' ``seed + i`` and the evaluation's ``seed + 250000``, inside the train split.
IMITATION_SEED_OFFSET = seeds.IMITATION_SEED_OFFSET


@dataclass(frozen=True)
class Imitation:
    """A recipe's ``imitation`` section: DART expert episodes, then DAgger rounds.

    ``expert`` is the stack's ablation that drives and labels: ``"no_recovery"`` by default,
    since a recovery reverses along the path driven, a hidden state that the task's
    observation cannot tell from row following (its labels would contradict the others').
    """

    expert: Literal["full", "no_recovery"] = "no_recovery"  # the stack's ablation
    episodes: int = 80  # expert episodes, the stack driving with noise
    action_noise: float = 0.15  # std of the noise on the stack's action [fraction of v_max]
    rounds: tuple[float, ...] = (0.5, 0.75, 1.0)  # per round: P(the policy drives an episode)
    round_episodes: int = 40  # episodes per DAgger round
    epochs: int = 30  # passes over the data after the expert episodes
    round_epochs: int = 15  # passes over all the data after each round
    value_epochs: int = 20  # passes fitting the value function to the returns
    learning_rate: float = 1.0e-3  # Adam step size
    batch_size: int = 256  # [samples] minibatch size
    # a Minari dataset id whose first ``episodes`` episodes are the expert phase, instead of
    # the stack driving them here (``cropnav dataset collect --driver row-follower --env-id
    # CropNav-RowFollow-v0 --split train --env-kwargs ...``): its env must be this recipe's
    # (id and kwargs) and its seeds from the train split. The labels are the recorded actions.
    dataset: str | None = None

    def __post_init__(self) -> None:
        if self.expert not in ("full", "no_recovery"):
            raise ValueError(f"expert: must be 'full' or 'no_recovery', got {self.expert!r}")
        for name in ("episodes", "epochs", "batch_size"):
            check_range(name, getattr(self, name), 1, math.inf)
        for name in ("round_episodes", "round_epochs", "value_epochs"):
            check_range(name, getattr(self, name), 0, math.inf)
        check_range("action_noise", self.action_noise, 0.0, 1.0)
        check_range("learning_rate", self.learning_rate, 0.0, 1.0, low_open=True)
        for k, beta in enumerate(self.rounds):
            check_range(f"rounds[{k}]", beta, 0.0, 1.0)
        if self.dataset is not None and (not isinstance(self.dataset, str) or not self.dataset):
            raise ValueError(f"dataset: must be a Minari dataset id, got {self.dataset!r}")

    @property
    def total_episodes(self) -> int:
        """Episodes over all phases, each with its own seed."""
        return self.episodes + self.round_episodes * len(self.rounds)


@dataclass(frozen=True)
class Episode:
    """One imitation episode's transitions, as a replay buffer takes them."""

    observations: np.ndarray  # every observation, the last one after the last step included
    actions: np.ndarray  # the actions applied (the noisy stack's, or the policy's)
    rewards: np.ndarray
    terminated: bool  # the last step ended the episode (not a time limit)


class _Learner:
    """What the imitation fits, for PPO's actor-critic or SAC's actor and critics."""

    def __init__(self, model: BaseAlgorithm) -> None:
        from stable_baselines3.sac.policies import SACPolicy

        self.model = model
        self.sac = isinstance(model.policy, SACPolicy)

    def mean_action(self, observations: Any) -> Any:
        """The policy's deterministic action (before clipping), differentiable."""
        policy = self.model.policy
        if self.sac:
            import torch

            actor = policy.actor
            features = actor.extract_features(observations, actor.features_extractor)
            return torch.tanh(actor.mu(actor.latent_pi(features)))
        latent, _ = policy.mlp_extractor(policy.extract_features(observations))
        return policy.action_net(latent)

    def actor_parameters(self) -> list[Any]:
        policy = self.model.policy
        if self.sac:
            return list(policy.actor.parameters())
        return [
            *policy.features_extractor.parameters(),
            *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters(),
        ]

    def value_error(self, observations: Any, actions: Any, returns: Any) -> Any:
        """Mean squared error of the value function (each critic's Q, for SAC) against the
        discounted returns, differentiable."""
        policy = self.model.policy
        if self.sac:
            values = policy.critic(observations, actions)
            return sum(((q.squeeze(1) - returns) ** 2).mean() for q in values) / len(values)
        _, latent = policy.mlp_extractor(policy.extract_features(observations))
        return ((policy.value_net(latent).squeeze(1) - returns) ** 2).mean()

    def value_parameters(self) -> list[Any]:
        policy = self.model.policy
        if self.sac:
            return list(policy.critic.parameters())
        return [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]

    def value_fitted(self) -> None:
        """After the value fit: SAC's target critics start as the fitted critics."""
        if self.sac:
            policy = self.model.policy
            policy.critic_target.load_state_dict(policy.critic.state_dict())


@dataclass
class _Data:
    """Observations, the stack's labels and the discounted returns, episode by episode."""

    observations: list[np.ndarray]
    labels: list[np.ndarray]
    returns: list[np.ndarray]
    actions: list[np.ndarray]  # the actions applied
    episodes: list[Episode] | None = None  # every episode's transitions, where they are kept

    def add(
        self,
        observations: np.ndarray,
        labels: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        gamma: float,
        terminated: bool,
    ) -> None:
        """One episode: ``observations`` holds the one after its last step too."""
        returns = np.empty(len(rewards))
        running = 0.0
        for i in range(len(rewards) - 1, -1, -1):
            running = rewards[i] + gamma * running
            returns[i] = running
        self.observations.append(observations[:-1])
        self.labels.append(labels)
        self.returns.append(returns)
        self.actions.append(actions)
        if self.episodes is not None:
            self.episodes.append(Episode(observations, actions, rewards, terminated))

    def tensors(self) -> tuple[Any, Any, Any, Any]:
        """Everything so far as float32 torch tensors (one copy, shared by a phase's fits)."""
        import torch

        return tuple(
            torch.as_tensor(np.concatenate(parts).astype(np.float32))
            for parts in (self.observations, self.labels, self.returns, self.actions)
        )


def imitate(
    model: BaseAlgorithm,
    env_id: str,
    env_kwargs: dict[str, Any],
    imitation: Imitation,
    seed: int,
    *,
    fit: bool = True,
    episodes: list[Episode] | None = None,
) -> dict[str, Any]:
    """Fit ``model``'s policy to the stack on ``env_id`` (see the module's description).

    Args:
        model: a PPO or SAC model, whose policy is fitted in place.
        env_id: the task's registered id.
        env_kwargs: its ``gym.make`` keywords, the recipe's.
        imitation: the recipe's imitation section.
        seed: the recipe's seed.
        fit: fit the policy and the value function; False collects the episodes alone (the
            DAgger rounds' policy is then the model's as it is).
        episodes: where given, every episode's transitions are appended to it.

    Returns:
        A JSON-ready report: each phase's episodes, steps, share of lanes completed, who drove,
        the policy's loss before and after each fit; the value function's loss before and
        after its fit; the samples and the wall time.

    Raises:
        ConfigError: the env does not expose the base env's observation for the stack.
    """
    import torch

    from cropnav_gym.stack.agent import CropNavAgent
    from cropnav_gym.stack.agent_config import AgentConfig

    env = gym.make(env_id, **env_kwargs)
    if not hasattr(env.unwrapped, "raw_observation"):
        env.close()
        raise ConfigError(
            f"imitation: {env_id} does not expose the base env's observation "
            "(env.unwrapped.raw_observation), which the stack needs; CropNav-RowFollow-v0 does"
        )
    expert = CropNavAgent(AgentConfig().ablation(imitation.expert))
    rng = np.random.default_rng([seed, IMITATION_SEED_OFFSET])
    generator = torch.Generator().manual_seed(seed)
    learner = _Learner(model)
    data = _Data([], [], [], [], episodes)
    phases = [("expert", 0.0, imitation.episodes, imitation.epochs)] + [
        (f"dagger {k + 1}", beta, imitation.round_episodes, imitation.round_epochs)
        for k, beta in enumerate(imitation.rounds)
    ]
    report: dict[str, Any] = {"phases": []}
    started = time.perf_counter()
    next_seed = seed + IMITATION_SEED_OFFSET
    try:
        for name, beta, n_episodes, epochs in phases:
            if n_episodes == 0:
                continue
            stats = []
            if name == "expert" and imitation.dataset is not None:
                stats = _dataset_episodes(imitation, env_id, env_kwargs, model, data)
                next_seed += n_episodes
            for _ in tqdm(
                range(n_episodes - len(stats)),
                desc=f"imitation, {name}",
                unit="ep",
                disable=None,
            ):
                policy_drives = bool(rng.random() < beta)
                stats.append(
                    _episode(env, next_seed, expert, model, policy_drives, imitation, rng, data)
                )
                next_seed += 1
            observations, labels, returns, actions = data.tensors()
            before = _policy_loss(learner, observations, labels)
            loss = (
                _fit_policy(learner, observations, labels, imitation, epochs, generator)
                if fit
                else before
            )
            phase = _phase_report(name, beta, stats, before, loss)
            report["phases"].append(phase)
            logger.info(
                "imitation, %s: %d episodes (%d by the policy), %.0f %% completed, "
                "loss %.4f → %.4f",
                name,
                phase["episodes"],
                phase["policy_episodes"],
                100 * phase["completed"],
                before,
                loss,
            )
        # the last phase's tensors hold all the data
        report["value_loss_before"], report["value_loss"] = _fit_value(
            learner, observations, actions, returns, imitation, generator, fit
        )
    finally:
        env.close()
    report["samples"] = int(sum(len(x) for x in data.observations))
    report["wall_time_s"] = time.perf_counter() - started
    return report


def _episode(
    env: gym.Env,
    seed: int,
    expert: Any,
    model: BaseAlgorithm,
    policy_drives: bool,
    imitation: Imitation,
    rng: np.random.Generator,
    data: _Data,
) -> dict[str, Any]:
    """One episode; the stack labels every step, the policy or the noisy stack drives."""
    observation, info = env.reset(seed=seed)
    expert.reset(info)
    gamma = float(model.gamma)
    observations, labels, actions, rewards = [], [], [], []
    done = terminated = False
    while not done:
        label = expert.act(env.unwrapped.raw_observation)
        if policy_drives:
            action, _ = model.predict(observation, deterministic=True)
        else:
            noise = imitation.action_noise * rng.standard_normal(label.shape)
            action = label + noise
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        expert.set_applied_action(action)
        observations.append(observation)
        labels.append(label)
        actions.append(action)
        observation, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        done = terminated or truncated
    observations.append(observation)
    data.add(
        np.asarray(observations),
        np.asarray(labels),
        np.asarray(actions),
        np.asarray(rewards),
        gamma,
        bool(terminated),
    )
    return {"steps": len(rewards), "completed": bool(info["is_success"]), "policy": policy_drives}


def _dataset_episodes(
    imitation: Imitation,
    env_id: str,
    env_kwargs: dict[str, Any],
    model: BaseAlgorithm,
    data: _Data,
) -> list[dict[str, Any]]:
    """The expert phase from a Minari dataset: its first ``imitation.episodes`` episodes, the
    recorded actions as the labels.

    Raises:
        ConfigError: Minari missing, no such dataset, fewer episodes than asked for, another
            env id or env kwargs than the recipe's, another observation shape than the
            policy's, or an episode seed outside the train split.
    """
    name = f"imitation.dataset {imitation.dataset!r}"
    try:
        import minari
    except ImportError:
        raise ConfigError(
            f"{name}: needs Minari, the datasets extra: pip install -c constraints.txt "
            '-e ".[datasets]"'
        ) from None
    assert imitation.dataset is not None
    if imitation.dataset not in minari.list_local_datasets():
        raise ConfigError(f"{name}: no such local dataset (cropnav dataset list shows them)")
    dataset = minari.load_dataset(imitation.dataset)
    spec = dataset.spec.env_spec
    # the episodes' length cap is the collection's business, not the observation's
    recorded = {} if spec is None else dict(spec.kwargs)
    recorded.pop("max_episode_steps", None)
    wanted = {key: value for key, value in env_kwargs.items() if key != "max_episode_steps"}
    if spec is None or spec.id != env_id or recorded != wanted:
        got = None if spec is None else f"{spec.id} with {recorded}"
        raise ConfigError(
            f"{name}: recorded on {got}, but the recipe trains {env_id} with {wanted}: its "
            "observations would not be the policy's"
        )
    if dataset.observation_space.shape != model.observation_space.shape:
        raise ConfigError(
            f"{name}: observations of shape {dataset.observation_space.shape}, the policy's are "
            f"{model.observation_space.shape}"
        )
    if dataset.total_episodes < imitation.episodes:
        raise ConfigError(
            f"{name}: {dataset.total_episodes} episodes, the recipe's expert phase takes "
            f"imitation.episodes = {imitation.episodes}"
        )
    indices = list(dataset.episode_indices)[: imitation.episodes]
    metadata = dataset.storage.get_episode_metadata(indices)
    train = seeds.SPLITS["train"]
    gamma = float(model.gamma)
    stats = []
    for episode, meta in zip(dataset.iterate_episodes(indices), metadata, strict=True):
        seed = meta.get("seed")
        if seed is None or int(seed) not in train:
            raise ConfigError(
                f"{name}: episode {episode.id} has seed {seed}, outside the train split "
                f"{train}: a learner must not train on evaluation episodes"
            )
        rewards = np.asarray(episode.rewards, dtype=float)
        actions = np.asarray(episode.actions)
        terminated = bool(np.asarray(episode.terminations)[-1])
        data.add(np.asarray(episode.observations), actions, actions, rewards, gamma, terminated)
        success = episode.infos.get("is_success") if isinstance(episode.infos, dict) else None
        completed = bool(np.asarray(success)[-1]) if success is not None else False
        stats.append({"steps": len(rewards), "completed": completed, "policy": False})
    logger.info("imitation, expert: %d episodes from %s", len(stats), imitation.dataset)
    return stats


def _phase_report(
    name: str, beta: float, stats: list[dict[str, Any]], before: float, loss: float
) -> dict[str, Any]:
    return {
        "phase": name,
        "policy_share": beta,
        "episodes": len(stats),
        "policy_episodes": sum(s["policy"] for s in stats),
        "steps": sum(s["steps"] for s in stats),
        "completed": float(np.mean([s["completed"] for s in stats])),
        "policy_completed": (
            float(np.mean([s["completed"] for s in stats if s["policy"]]))
            if any(s["policy"] for s in stats)
            else None
        ),
        "policy_loss_before": before,  # on all the data so far, before this phase's fit
        "policy_loss": loss,  # after it
    }


def _minibatches(n: int, batch_size: int, generator: Any) -> list[Any]:
    import torch

    return list(torch.randperm(n, generator=generator).split(batch_size))


def mean_action(model: BaseAlgorithm, observations: Any) -> Any:
    """The mean action of a PPO or SAC ``model``'s policy for a batch of observations (a torch
    tensor), differentiable: what the imitation fits."""
    return _Learner(model).mean_action(observations)


def _policy_loss(learner: _Learner, observations: Any, labels: Any) -> float:
    """Mean squared error of the policy's mean action against the labels."""
    import torch

    with torch.no_grad():
        return float(((learner.mean_action(observations) - labels) ** 2).sum(dim=1).mean())


def _fit_policy(
    learner: _Learner,
    observations: Any,
    labels: Any,
    imitation: Imitation,
    epochs: int,
    generator: Any,
) -> float:
    """Fit the policy's mean action to the labels; the mean squared error after the fit."""
    import torch

    optimizer = torch.optim.Adam(learner.actor_parameters(), lr=imitation.learning_rate)
    for _ in range(epochs):
        for batch in _minibatches(len(observations), imitation.batch_size, generator):
            error = learner.mean_action(observations[batch]) - labels[batch]
            loss = (error**2).sum(dim=1).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    return _policy_loss(learner, observations, labels)


def _value_loss(learner: _Learner, observations: Any, actions: Any, returns: Any) -> float:
    """Mean squared error of the value function against the discounted returns."""
    import torch

    with torch.no_grad():
        return float(learner.value_error(observations, actions, returns))


def _fit_value(
    learner: _Learner,
    observations: Any,
    actions: Any,
    returns: Any,
    imitation: Imitation,
    generator: Any,
    fit: bool = True,
) -> tuple[float, float]:
    """Fit the value function to the discounted returns; its error before and after."""
    import torch

    before = _value_loss(learner, observations, actions, returns)
    if not fit:
        return before, before
    optimizer = torch.optim.Adam(learner.value_parameters(), lr=imitation.learning_rate)
    for _ in range(imitation.value_epochs):
        for batch in _minibatches(len(observations), imitation.batch_size, generator):
            loss = learner.value_error(observations[batch], actions[batch], returns[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    learner.value_fitted()
    return before, _value_loss(learner, observations, actions, returns)


def prefill_replay_buffer(model: BaseAlgorithm, episodes: list[Episode]) -> dict[str, int]:
    """Every transition of ``episodes`` into ``model``'s replay buffer, before its first step.

    The buffer's rows hold one transition per env; the episodes' transitions fill the rows in
    order, one column after the other, and the last ``< n_envs`` transitions that do not fill a
    row are left out. A time limit is marked as one (``TimeLimit.truncated``), so that the
    target bootstraps there, as for the envs' own steps.

    Returns:
        The transitions put in and those left out.
    """
    buffer = model.replay_buffer
    n_envs = buffer.n_envs
    steps = []
    for episode in episodes:
        last = len(episode.rewards) - 1
        for t in range(len(episode.rewards)):
            done = t == last
            steps.append(
                (
                    episode.observations[t],
                    episode.observations[t + 1],
                    episode.actions[t],
                    episode.rewards[t],
                    done,
                    {"TimeLimit.truncated": done and not episode.terminated},
                )
            )
    rows = len(steps) // n_envs
    for row in range(rows):
        chunk = steps[row * n_envs : (row + 1) * n_envs]
        observations, next_observations, actions, rewards, dones, infos = zip(*chunk, strict=True)
        buffer.add(
            np.asarray(observations),
            np.asarray(next_observations),
            np.asarray(actions, dtype=np.float32),
            np.asarray(rewards, dtype=np.float32),
            np.asarray(dones),
            list(infos),
        )
    return {"transitions": rows * n_envs, "left_out": len(steps) - rows * n_envs}


__all__ = [
    "IMITATION_SEED_OFFSET",
    "Episode",
    "Imitation",
    "imitate",
    "mean_action",
    "prefill_replay_buffer",
]
