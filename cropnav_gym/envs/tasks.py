"""The learning tasks of :mod:`cropnav_gym.rl`, each declared once.

Gymnasium registration (:mod:`cropnav_gym.envs.registration`), the learned experiment suite
(:mod:`cropnav_gym.experiments.protocols`) and the tasks' own defaults read this table, so that
adding a task is its env class, one :class:`LearningTask` here (its purpose line is what
``cropnav envs`` shows) and a recipe (docs/architecture.md, "Adding a learning task").

The table lives in ``envs``, below ``rl``, because registration needs it and must not import
the learning layer: entry points and baseline hooks are ``"module:attribute"`` strings,
resolved only when an env is made or a suite is built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

#: How a task's trained agents are evaluated: on the stack's whole missions over the learned
#: suite's fields, beside the stack, or on single lanes beside the stack as a row follower.
EpisodeKind = Literal["missions", "lanes"]
EPISODE_KINDS: tuple[EpisodeKind, ...] = ("missions", "lanes")


@dataclass(frozen=True)
class LearningTask:
    """One learning task: a registered env id around the base env :class:`CropNavEnv`."""

    id: str  # the Gymnasium id, also the recipe files' key
    purpose: str  # one line: what the agent does (``cropnav envs`` shows it)
    entry_point: str  # "module:Class", imported by gym.make only
    max_episode_steps: int  # [task steps] the registered step limit
    base_id: str  # the base env id whose episode one of the task's episodes spans
    decision_steps: int  # [control steps] per task step: an agent's step is this many base steps
    episodes: EpisodeKind  # how the learned suite runs its agents
    carried_kwargs: tuple[str, ...] = ()  # env kwargs an evaluation takes from the agent's recipe
    baselines: str | None = None  # "module:function" (agents folder -> baselines); None: the stack

    def __post_init__(self) -> None:
        if self.episodes not in EPISODE_KINDS:
            raise ValueError(f"episodes: must be one of {EPISODE_KINDS}, got {self.episodes!r}")
        for name in ("max_episode_steps", "decision_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        if not self.purpose.strip():
            raise ValueError(f"purpose: {self.id} needs a one-line purpose for cropnav envs")
        if ":" not in self.entry_point:
            raise ValueError(f"entry_point: must be 'module:Class', got {self.entry_point!r}")


#: Every learning task, in the order ``cropnav envs`` lists them. The mission tasks' limits
#: make an episode as long as their base env's (8000 control steps: 1600 decisions of 5 for the
#: supervisor); the row follower's lanes are at most 61 m long.
LEARNING_TASKS: dict[str, LearningTask] = {
    task.id: task
    for task in (
        LearningTask(
            id="CropNav-Supervisor-v0",
            purpose="learning task: pick the stack's mode every 0.5 s",
            entry_point="cropnav_gym.rl.supervisor_env:SupervisorEnv",
            max_episode_steps=1_600,
            base_id="CropNav-RandomField-v0",
            decision_steps=5,  # 0.5 s at the 0.1 s control step
            episodes="missions",
            baselines="cropnav_gym.experiments.protocols:supervisor_baselines",
        ),
        LearningTask(
            id="CropNav-RowFollow-v0",
            purpose="learning task: end to end in one lane, scan to wheels",
            entry_point="cropnav_gym.rl.row_follow_env:RowFollowEnv",
            max_episode_steps=2_500,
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
            purpose="learning task: a residual on the stack's wheel command",
            entry_point="cropnav_gym.rl.assist_env:AssistEnv",
            max_episode_steps=8_000,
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
