"""Every registered environment id, one :class:`EnvRecord` each, and their registration.

:data:`ENVS` is the one table of ids: Gymnasium registration reads it, and so can every listing
of ids (:func:`id_table` renders it as markdown). The learning tasks' own facts (their base env,
decision period, how the learned suite runs them) are in :mod:`cropnav_gym.envs.tasks`, keyed by
the same ids.

This module imports nothing of the package: entry points are ``"module:Class"`` strings,
imported by ``gym.make`` only, so that registering the ids loads no env.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

#: The base env, which the benchmark's ids make with their presets.
ENTRY_POINT = "cropnav_gym.envs.cropnav_env:CropNavEnv"


@dataclass(frozen=True)
class EnvRecord:
    """One registered id: what Gymnasium registers, and what a listing of the ids shows."""

    id: str  # the Gymnasium id
    entry_point: str  # "module:Class", imported by gym.make only
    max_episode_steps: int  # [env steps] the registered step limit (Gymnasium's TimeLimit)
    purpose: str  # one line: what the id is for (cropnav envs shows it)
    commands: tuple[str, ...]  # the cropnav commands that take the id, as typed after cropnav
    preset: str | None = None  # the scenario preset it is registered with; None: no kwargs

    def __post_init__(self) -> None:
        if ":" not in self.entry_point:
            raise ValueError(
                f"entry_point: {self.id} needs 'module:Class', got {self.entry_point!r}"
            )
        steps = self.max_episode_steps
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ValueError(
                f"max_episode_steps: {self.id} needs a positive integer, got {steps!r}"
            )
        if not self.purpose.strip() or "\n" in self.purpose:
            raise ValueError(f"purpose: {self.id} needs one line for cropnav envs")
        if not isinstance(self.commands, tuple) or not all(
            isinstance(command, str) and command.strip() for command in self.commands
        ):
            raise ValueError(
                f"commands: {self.id} needs a tuple of command names, got {self.commands!r}"
            )

    @property
    def kwargs(self) -> dict[str, str]:
        """The keyword arguments the id is registered with (``gym.spec(id).kwargs``)."""
        return {} if self.preset is None else {"preset": self.preset}


#: What a benchmark id is driven by: the stack's drivers, through these commands.
_DRIVEN = ("serpentine", "render", "dataset collect", "experiment")
#: A learning task's id: its agents are trained, evaluated, collected (a trained agent's driver,
#: and the stack's on the row follower, which exposes the base env's observation) and compared.
_LEARNED = ("train", "evaluate --task", "dataset collect", "experiment learned")

#: The benchmark's ids, each a preset of the base env. Step limits allow about twice the time a
#: robot at 0.5 m/s needs for the mission, so that recoveries and interventions still fit.
BENCHMARK_ENVS: tuple[EnvRecord, ...] = (
    EnvRecord(
        id="CropNav-v0",
        entry_point=ENTRY_POINT,
        max_episode_steps=4_000,
        purpose="5 lanes of 40 m, a random 2-lane mission: the quick benchmark",
        # training/ppo.yaml has its recipe
        commands=("serpentine", "render", "train", "dataset collect", "experiment"),
        preset="default",
    ),
    EnvRecord(
        id="CropNav-Serpentine-v0",
        entry_point=ENTRY_POINT,
        max_episode_steps=24_000,
        purpose="the paper's serpentine run: 12 waypoints, 6 lanes of 90 m",
        commands=_DRIVEN,
        preset="serpentine",
    ),
    EnvRecord(
        id="CropNav-LongPath-v0",
        entry_point=ENTRY_POINT,
        max_episode_steps=50_000,
        purpose="the paper's long run: 28 waypoints in two plots, about 1.2 km",
        commands=_DRIVEN,
        preset="long_path",
    ),
    EnvRecord(
        id="CropNav-RandomField-v0",
        entry_point=ENTRY_POINT,
        max_episode_steps=8_000,
        purpose="a domain-randomised field, robot and GNSS at every reset",
        commands=_DRIVEN,
        preset="random_field",
    ),
)

#: The learning tasks' ids (:mod:`cropnav_gym.envs.tasks`). The mission tasks' limits make an
#: episode as long as their base env's (8000 control steps: 1600 decisions of 5 for the
#: supervisor); the row follower's lanes are at most 61 m long.
TASK_ENVS: tuple[EnvRecord, ...] = (
    EnvRecord(
        id="CropNav-Supervisor-v0",
        entry_point="cropnav_gym.envs.tasks.supervisor:SupervisorEnv",
        max_episode_steps=1_600,
        purpose="learning task: pick the stack's mode every 0.5 s",
        commands=_LEARNED,
    ),
    EnvRecord(
        id="CropNav-Supervisor-v1",
        entry_point="cropnav_gym.envs.tasks.supervisor_v1:SupervisorV1Env",
        max_episode_steps=1_600,
        purpose="learning task: pick the stack's mode every 0.5 s, on what it just sensed",
        commands=_LEARNED,
    ),
    EnvRecord(
        id="CropNav-RowFollow-v0",
        entry_point="cropnav_gym.envs.tasks.row_follow:RowFollowEnv",
        max_episode_steps=2_500,
        purpose="learning task: end to end in one lane, scan to wheels",
        commands=_LEARNED,
    ),
    EnvRecord(
        id="CropNav-Assist-v0",
        entry_point="cropnav_gym.envs.tasks.assist:AssistEnv",
        max_episode_steps=8_000,
        purpose="learning task: a residual on the stack's wheel command",
        commands=_LEARNED,
    ),
)

#: Every registered id, in the order the listings show them: the one table registration reads.
ENVS: tuple[EnvRecord, ...] = (*BENCHMARK_ENVS, *TASK_ENVS)
#: The records by id.
ENV_RECORDS: dict[str, EnvRecord] = {record.id: record for record in ENVS}
#: The benchmark's ids -> (preset, max_episode_steps).
ENV_IDS: dict[str, tuple[str, int]] = {
    record.id: (str(record.preset), record.max_episode_steps) for record in BENCHMARK_ENVS
}
#: The learning tasks' ids -> their records.
RL_ENV_IDS: dict[str, EnvRecord] = {record.id: record for record in TASK_ENVS}


def register_envs() -> None:
    """Register every id of :data:`ENVS` with Gymnasium; safe to call more than once."""
    for record in ENVS:
        if record.id not in gym.registry:
            gym.register(
                id=record.id,
                entry_point=record.entry_point,
                max_episode_steps=record.max_episode_steps,
                kwargs=record.kwargs,
            )


def id_table(records: tuple[EnvRecord, ...] = ENVS) -> str:
    """``records`` as a markdown table: id, purpose, step limit and commands, one row each."""
    rows = [
        "| id | purpose | step limit | commands |",
        "|---|---|---|---|",
    ]
    for record in records:
        purpose = record.purpose.replace("|", "\\|")
        commands = ", ".join(f"`cropnav {command}`" for command in record.commands)
        rows.append(f"| `{record.id}` | {purpose} | {record.max_episode_steps:,} | {commands} |")
    return "\n".join(rows) + "\n"
