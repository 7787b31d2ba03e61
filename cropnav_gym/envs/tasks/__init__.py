"""The learning tasks: envs around the CropNav stack, and their table.

Each task is an env of its own module (:mod:`~cropnav_gym.envs.tasks.supervisor`,
:mod:`~cropnav_gym.envs.tasks.row_follow`, :mod:`~cropnav_gym.envs.tasks.assist`, on
:mod:`~cropnav_gym.envs.tasks.stack_task` and :mod:`~cropnav_gym.envs.tasks.features`), registered
by its :class:`~cropnav_gym.envs.registration.EnvRecord` (id, entry point, step limit, purpose)
and declared here once as a :class:`LearningTask`: what the learned experiment suite
(:mod:`cropnav_gym.experiments.protocols`) and the tasks' own defaults read. Adding a task is its
env class, its record, its :class:`LearningTask` and a recipe (docs/architecture.md, "Adding a
learning task").

This module imports only the records, not the envs: importing the table (as registration's
readers do) loads no env, and baseline hooks are ``"module:function"`` strings, resolved only
when a suite is built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from cropnav_gym.envs.registration import RL_ENV_IDS, EnvRecord

#: How a task's trained agents are evaluated: on the stack's whole missions over the learned
#: suite's fields, beside the stack, or on single lanes beside the stack as a row follower.
EpisodeKind = Literal["missions", "lanes"]
EPISODE_KINDS: tuple[EpisodeKind, ...] = ("missions", "lanes")


@dataclass(frozen=True)
class LearningTask:
    """One learning task: a registered env id around the base env :class:`CropNavEnv`."""

    id: str  # the Gymnasium id (its record's), also the recipe files' key
    base_id: str  # the base env id whose episode one of the task's episodes spans
    decision_steps: int  # [control steps] per task step: an agent's step is this many base steps
    episodes: EpisodeKind  # how the learned suite runs its agents
    carried_kwargs: tuple[str, ...] = ()  # env kwargs an evaluation takes from the agent's recipe
    baselines: str | None = None  # "module:function" (agents folder -> baselines); None: the stack

    def __post_init__(self) -> None:
        if self.episodes not in EPISODE_KINDS:
            raise ValueError(f"episodes: must be one of {EPISODE_KINDS}, got {self.episodes!r}")
        value = self.decision_steps
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"decision_steps: must be a positive integer, got {value!r}")

    @property
    def record(self) -> EnvRecord:
        """The task's registered id: its entry point, step limit, purpose and commands.

        Raises:
            KeyError: the id has no record in :data:`~cropnav_gym.envs.registration.TASK_ENVS`.
        """
        if self.id not in RL_ENV_IDS:
            raise KeyError(f"{self.id}: no record in cropnav_gym.envs.registration.TASK_ENVS")
        return RL_ENV_IDS[self.id]


#: Every learning task, in the order of their records.
LEARNING_TASKS: dict[str, LearningTask] = {
    task.id: task
    for task in (
        LearningTask(
            id="CropNav-Supervisor-v0",
            base_id="CropNav-RandomField-v0",
            decision_steps=5,  # 0.5 s at the 0.1 s control step
            episodes="missions",
            baselines="cropnav_gym.experiments.protocols:supervisor_baselines",
        ),
        LearningTask(
            id="CropNav-Supervisor-v1",
            base_id="CropNav-RandomField-v0",
            decision_steps=5,
            episodes="missions",
            baselines="cropnav_gym.experiments.protocols:supervisor_baselines",
        ),
        LearningTask(
            id="CropNav-RowFollow-v0",
            base_id="CropNav-v0",
            decision_steps=1,
            episodes="lanes",
            # what shapes its observation: an agent is run with the values it was trained with;
            # its other env_kwargs (a training scenario) are left out, so that every agent meets
            # the same task
            carried_kwargs=("n_beams", "history", "scan_range", "observation"),
        ),
        LearningTask(
            id="CropNav-Assist-v0",
            base_id="CropNav-RandomField-v0",
            decision_steps=1,
            episodes="missions",
            baselines="cropnav_gym.experiments.protocols:assist_baselines",
        ),
    )
}


def tasks_of(kind: EpisodeKind) -> tuple[LearningTask, ...]:
    """The learning tasks whose agents the learned suite runs on ``kind`` episodes."""
    return tuple(task for task in LEARNING_TASKS.values() if task.episodes == kind)


def decision_steps(env_id: str) -> int:
    """[control steps] per step of ``env_id``: a learning task's, else 1 (a base env)."""
    task = LEARNING_TASKS.get(env_id)
    return 1 if task is None else task.decision_steps
