"""The paper's experiment protocols (§III, Table I), the stress suite over ``envs/*.yaml``, and the
learned suite: each trained agent beside its baselines on the same seeds."""

from __future__ import annotations

import dataclasses
import importlib
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cropnav_gym.envs.tasks import EPISODE_KINDS, LEARNING_TASKS, LearningTask, tasks_of
from cropnav_gym.experiments.drivers import (
    INROW_HOLD,
    PPO_PREFIX,
    RLLIB_PREFIX,
    RLLIB_RUN_FILE,
    check_driver,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PaperResult:
    """One block of the paper's Table I (totals over its runs)."""

    runs: int
    recoveries: int | None  # None: the protocol has no recovery
    interventions: int
    m_per_intervention: float


@dataclass(frozen=True)
class Protocol:
    """One row of the table: a driver on an env, run over seeds."""

    name: str  # key in tables and file names
    title: str  # what the table and the figure call it
    env_id: str
    driver: str  # a key of DRIVERS, or "ppo:<path>" for a trained agent's zip or folder
    scenario: str | None = None  # scenario override (preset name or YAML path) for the env
    paper: PaperResult | None = None  # the paper's figures, where it has them
    options: tuple[tuple[str, Any], ...] = ()  # more gym.make keywords, e.g. ("preset", ...)
    baselines: tuple[str, ...] = ()  # names of the protocols it is compared with, seed by seed
    lane: bool = False  # its runs are single lanes (row following), reported lane by lane

    def __post_init__(self) -> None:
        check_driver(self.driver)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        kwargs = dict(self.options)
        if self.scenario is not None:
            kwargs["scenario"] = self.scenario
        return kwargs


SERPENTINE = "CropNav-Serpentine-v0"

#: Table I of the paper, in its order.
PAPER_PROTOCOLS: tuple[Protocol, ...] = (
    Protocol(
        "gnss_only",
        "GNSS-only navigation (w/ recovery)",
        SERPENTINE,
        "gnss-only",
        paper=PaperResult(runs=1, recoveries=17, interventions=2, m_per_intervention=120.0),
        baselines=("cropnav",),
    ),
    Protocol(
        "no_recovery",
        "CropNav w/o recovery",
        SERPENTINE,
        "no-recovery",
        paper=PaperResult(runs=5, recoveries=None, interventions=10, m_per_intervention=290.0),
        baselines=("cropnav",),
    ),
    Protocol(
        "cropnav",
        "CropNav w/ recovery",
        SERPENTINE,
        "cropnav",
        paper=PaperResult(runs=6, recoveries=17, interventions=4, m_per_intervention=885.0),
    ),
    Protocol(
        "cropnav_engineered",
        "CropNav w/ recovery, with the rules beyond the paper",
        SERPENTINE,
        "cropnav-engineered",
        baselines=("cropnav",),
    ),
    Protocol(
        "long_path",
        "Long path, 1.2 km (CropNav w/ recovery)",
        "CropNav-LongPath-v0",
        "cropnav",
        paper=PaperResult(runs=2, recoveries=16, interventions=1, m_per_intervention=2400.0),
        baselines=("cropnav",),  # per km: a longer serpentine against the serpentine
    ),
)


def _shipped_folder(path: str | Path) -> Path:
    """``path``, or outside a checkout the wheel's copy of a folder it ships (``envs``)."""
    from cropnav_gym import shipped

    path = Path(path)
    if not path.is_dir() and path.as_posix() in shipped.FOLDERS:
        return shipped.folder(path.as_posix())
    return path


def stress_protocols(folder: str | Path = "envs") -> tuple[Protocol, ...]:
    """The three serpentine protocols on every scenario YAML in ``folder``, file by file."""
    folder = _shipped_folder(folder)
    files = sorted(folder.glob("*.yaml")) if folder.is_dir() else []
    if not files:
        raise FileNotFoundError(
            f"no scenario files (*.yaml) in {str(folder)!r}: the stress suite runs the repo's "
            "envs/ folder (run from the repo root) or the folder given"
        )
    protocols = []
    for path in files:
        for base in PAPER_PROTOCOLS[:3]:  # the paper's three serpentine protocols
            protocols.append(
                Protocol(
                    f"{path.stem}/{base.name}",
                    f"{path.stem}: {base.title}",
                    base.env_id,
                    base.driver,
                    scenario=str(path),
                )
            )
    return tuple(protocols)


#: The fields a learned agent is compared on: (name, preset, base env id).
LEARNED_FIELDS = (
    ("serpentine", "serpentine", SERPENTINE),
    ("random", "random_field", "CropNav-RandomField-v0"),
)
#: The stack with tuned gains, the assist agent's second baseline: this file in the agents
#: folder (an AgentConfig YAML), when it is there. Its tuning must use training seeds only.
TUNED_STACK = "cropnav_tuned.yaml"


@dataclass(frozen=True)
class Baseline:
    """A hand-built driver a learned agent is compared with."""

    key: str  # its protocol is "<field>/<key>"
    title: str
    driver: str


#: The paper's stack: every learned agent's first baseline.
PAPER_STACK = Baseline("cropnav", "CropNav stack (the paper's)", "cropnav")


def supervisor_baselines(agents: Path) -> tuple[Baseline, ...]:
    """Which mode: the stack that holds in-row through a short loss of row points (driver
    ``cropnav-hold``, ``supervisor.inrow_hold`` fixed a priori)."""
    title = f"CropNav stack, in-row held {INROW_HOLD:g} s"
    return (PAPER_STACK, Baseline("cropnav-hold", title, "cropnav-hold"))


def assist_baselines(agents: Path) -> tuple[Baseline, ...]:
    """A correction of the wheel commands: the stack with tuned gains, :data:`TUNED_STACK` in
    the agents folder; without that file the paper's stack alone (and a warning)."""
    tuned = agents / TUNED_STACK
    if tuned.is_file():
        return (PAPER_STACK, Baseline("cropnav-tuned", "CropNav stack, tuned", f"cropnav:{tuned}"))
    logger.warning(
        "the assist agents have one baseline, the paper's stack: no tuned stack at %s", tuned
    )
    return (PAPER_STACK,)


_SUPERVISOR_ORACLE = Baseline(
    "oracle-supervisor",
    "privileged oracle: CropNav stack, its mode from the truth",
    "oracle-supervisor",
)

#: Each learning task's privileged oracle (:mod:`cropnav_gym.experiments.oracles`): the task's
#: decision taken from the simulator's truth. The learned suite runs it beside the task's
#: baselines on the same fields and seeds, paired with the paper's stack (the row follower's
#: with the stack as a row follower): how far the stack is from what the decision could reach.
TASK_ORACLES: dict[str, Baseline] = {
    # the two versions choose the same mode on other features: one oracle, run once
    **dict.fromkeys(("CropNav-Supervisor-v0", "CropNav-Supervisor-v1"), _SUPERVISOR_ORACLE),
    "CropNav-RowFollow-v0": Baseline(
        "oracle-row-follow",
        "privileged oracle: the stack's MPC on the true lane",
        "oracle-row-follow",
    ),
    "CropNav-Assist-v0": Baseline(
        "oracle-assist",
        "privileged oracle: CropNav stack, its residual from the truth",
        "oracle-assist",
    ),
}


def task_baselines(task: LearningTask, agents: Path) -> tuple[Baseline, ...]:
    """A mission task's baselines: its declared hook (``LearningTask.baselines``, e.g.
    :func:`supervisor_baselines`) called with the agents folder — the paper's stack first, then
    the strongest simple hand-built rule for the same decision — or the paper's stack alone."""
    if task.baselines is None:
        return (PAPER_STACK,)
    module, _, name = task.baselines.partition(":")
    hook: Callable[[Path], tuple[Baseline, ...]] = getattr(importlib.import_module(module), name)
    return hook(agents)


def learned_protocols(agents: str | Path = "agents") -> tuple[Protocol, ...]:
    """Every trained agent in ``agents`` (a folder with ``model.zip`` and ``config.yml``, or an
    RLlib run folder with ``rllib.json``, as ``cropnav train --engine rllib`` writes; several
    per task, one folder per task, algorithm and training seed, named
    ``<algo>_<task>_seed<seed>`` as ``sac_assist_seed1``, each titled with its algorithm) on
    the paper's serpentine and on randomised fields, each beside its baselines
    (:func:`task_baselines`) on the same fields and seeds (an agent's env passes the seed to the
    base env it wraps), and the row followers on single lanes (:func:`lane_protocols`). After
    a field's agents comes the privileged oracle of each of their tasks (:data:`TASK_ORACLES`),
    paired with the paper's stack: the task's headroom."""
    import cropnav_gym

    folder = Path(agents)
    trained = _trained_agents(folder)
    env_ids = {path: _trained_env_id(path) for path in trained}
    missions = {task.id: task for task in tasks_of("missions")}
    on_missions = [path for path in trained if env_ids[path] in missions]
    baselines = {
        env_id: task_baselines(missions[env_id], folder)
        for env_id in sorted(set(env_ids.values()))
        if env_id in missions
    }
    protocols: list[Protocol] = []
    for name, preset, base_id in LEARNED_FIELDS:
        needed = {PAPER_STACK.key: PAPER_STACK}
        for path in on_missions:
            needed.update({b.key: b for b in baselines[env_ids[path]]})
        for baseline in needed.values():
            protocols.append(
                Protocol(
                    f"{name}/{baseline.key}", f"{name}: {baseline.title}", base_id, baseline.driver
                )
            )
        limit = cropnav_gym.ENV_IDS[base_id][1]
        for path in on_missions:
            task = missions[env_ids[path]]
            protocols.append(
                Protocol(
                    f"{name}/{path.name}",
                    f"{name}: {path.name} ({_agent_kind(path)})",
                    task.id,
                    _agent_driver(path),
                    options=(
                        ("preset", preset),
                        ("intervention", "place"),
                        # as long as the field's own episodes: a task step is decision_steps
                        ("max_episode_steps", limit // task.decision_steps),
                        *_carried_kwargs(task, path),
                    ),
                    baselines=tuple(f"{name}/{b.key}" for b in baselines[task.id]),
                )
            )
        oracles = {
            TASK_ORACLES[env_id].key: TASK_ORACLES[env_id]
            for env_id in missions
            if env_id in baselines and env_id in TASK_ORACLES
        }
        for oracle in oracles.values():
            protocols.append(
                Protocol(
                    f"{name}/{oracle.key}",
                    f"{name}: {oracle.title}",
                    base_id,
                    oracle.driver,
                    baselines=(f"{name}/{PAPER_STACK.key}",),
                )
            )
    lane_ids = {task.id for task in tasks_of("lanes")}
    followers = [path for path in trained if env_ids[path] in lane_ids]
    if followers:
        protocols.extend(lane_protocols(followers))
    if not on_missions and not followers:
        known = [task.id for kind in EPISODE_KINDS for task in tasks_of(kind)]
        raise FileNotFoundError(
            f"no trained agent of {', '.join(known)} in {str(folder)!r} "
            "(a folder with model.zip and config.yml, or an RLlib run's with rllib.json, as "
            "cropnav train writes)"
        )
    return tuple(protocols)


#: The lanes' baseline: the stack as a row follower only.
ROW_FOLLOWER = "lanes/row-follower"
#: The learning task whose episodes are the lanes of episode kind "lanes": the row-following
#: scenario's single lanes, on which the agents of every "lanes" task are compared.
ROW_FOLLOW = "CropNav-RowFollow-v0"


def lane_protocols(followers: list[Path]) -> list[Protocol]:
    """Single lanes of randomised fields (``CropNav-RowFollow-v0``'s episodes): the stack as a
    row follower only (driver ``row-follower``: in-row mode throughout, the perception path and
    the MPC, no GNSS approach, no recovery) beside each trained row follower. Both run the same
    base env (the row-following scenario, an episode ending at the first intervention) from the
    same start, so a seed gives both the same field, lane and start. ``followers`` are trained
    agents of tasks whose episodes are "lanes", each run with its carried env kwargs. Last,
    the row follower's privileged oracle (:data:`TASK_ORACLES`) on the same lanes, paired with
    the stack as a row follower."""
    from cropnav_gym.envs.tasks.row_follow import ROW_FOLLOW_SCENARIOS

    lanes = LEARNING_TASKS[ROW_FOLLOW]
    stack = Protocol(
        ROW_FOLLOWER,
        "lanes: CropNav stack as a row follower (in-row mode throughout)",
        lanes.base_id,
        "row-follower",
        options=(
            ("scenario", ROW_FOLLOW_SCENARIOS[True]),
            ("intervention", "terminate"),
            ("max_episode_steps", lanes.record.max_episode_steps),
        ),
        lane=True,
    )
    tasks = [LEARNING_TASKS[_trained_env_id(path)] for path in followers]
    learned = [
        Protocol(
            f"lanes/{path.name}",
            f"lanes: {path.name} ({_agent_kind(path)})",
            task.id,
            _agent_driver(path),
            options=_carried_kwargs(task, path),
            baselines=(ROW_FOLLOWER,),
            lane=True,
        )
        for path, task in zip(followers, tasks, strict=True)
    ]
    oracle = TASK_ORACLES[ROW_FOLLOW]
    headroom = dataclasses.replace(
        stack,
        name=f"lanes/{oracle.key}",
        title=f"lanes: {oracle.title}",
        driver=oracle.driver,
        baselines=(ROW_FOLLOWER,),
    )
    return [stack, *learned, headroom]


def _carried_kwargs(task: LearningTask, path: Path) -> tuple[tuple[str, Any], ...]:
    """The env kwargs of the agent in ``path`` that its evaluation keeps
    (``task.carried_kwargs``, in their order): those it was trained with."""
    if not task.carried_kwargs:
        return ()
    if _is_rllib_run(path):
        env_kwargs = _rllib_run(path)["env_kwargs"]
    else:
        from cropnav_gym.config import load_yaml

        recipe = load_yaml(path / "config.yml")[task.id]
        env_kwargs = recipe.get("env_kwargs") or {}
    return tuple((key, env_kwargs[key]) for key in task.carried_kwargs if key in env_kwargs)


def _trained_agents(folder: Path) -> list[Path]:
    """The trained agents' folders in ``folder``: stable-baselines3's and RLlib's runs."""
    if not folder.is_dir():
        return []
    sb3 = {p.parent for p in folder.glob("*/model.zip")}
    rllib = {p.parent for p in folder.glob(f"*/{RLLIB_RUN_FILE}")}
    return sorted(sb3 | rllib)


def _is_rllib_run(path: Path) -> bool:
    return (path / RLLIB_RUN_FILE).is_file() and not (path / "model.zip").is_file()


def _rllib_run(path: Path) -> dict[str, Any]:
    import json

    return json.loads((path / RLLIB_RUN_FILE).read_text())


def _agent_driver(path: Path) -> str:
    """``rllib:<path>`` for an RLlib run, else ``ppo:<path>``."""
    return f"{RLLIB_PREFIX if _is_rllib_run(path) else PPO_PREFIX}{path}"


#: How a trained agent's protocol title names its algorithm (its recipe's ``algo``).
ALGORITHM_TITLES = {"ppo": "PPO", "sac": "SAC", "qrdqn": "QR-DQN"}


def _agent_kind(path: Path) -> str:
    """The agent's algorithm, as its title names it: its ``config.yml``'s ``algo`` (PPO where
    it names none), or RLlib's PPO."""
    if _is_rllib_run(path):
        return "RLlib PPO"
    from cropnav_gym.config import load_yaml

    recipe = next(iter(load_yaml(path / "config.yml").values())) or {}
    algo = str(recipe.get("algo", "ppo"))
    return ALGORITHM_TITLES.get(algo, algo)


def _trained_env_id(path: Path) -> str:
    """The env id a trained agent's config.yml (a one-recipe file) or rllib.json was written
    for."""
    if _is_rllib_run(path):
        return str(_rllib_run(path)["env_id"])
    from cropnav_gym.config import load_yaml

    config = load_yaml(path / "config.yml")
    if len(config) != 1:
        raise ValueError(f"{path / 'config.yml'}: expected one recipe, got {list(config)}")
    return next(iter(config))


#: Suite names for ``cropnav experiment``.
#: The realism parameters of the sensitivity suite: (scenario section, key, what it is). Each
#: is run at half and at twice its default, one at a time (docs/realism.md).
SENSITIVITY_PARAMETERS: tuple[tuple[str, str, str], ...] = (
    ("sensors.lidar", "occlusion_rate", "leaves on the LiDAR window, per second"),
    ("sensors.lidar", "leaf_return_prob", "leaf returns per beam"),
    ("sensors.gnss", "bias_std", "GNSS multipath bias under the canopy"),
    ("field", "long_gap_rate", "long gaps in the rows, per metre"),
    ("robot", "yaw_disturbance", "rough-ground yaw disturbance"),
    ("robot", "side_slip_gain", "side slip in turns"),
    ("robot", "nu_speed_gain", "yaw efficiency lost with speed"),
)
SENSITIVITY_FACTORS = (0.5, 2.0)


def _default(section: str, key: str) -> float:
    from cropnav_gym.envs.scenario_loader import load_scenario

    config: Any = load_scenario("serpentine")
    for part in section.split("."):
        config = getattr(config, part)
    return float(getattr(config, key))


def _nested(section: str, key: str, value: float) -> dict[str, Any]:
    override: dict[str, Any] = {key: value}
    for part in reversed(section.split(".")):
        override = {part: override}
    return override


def sensitivity_protocols() -> tuple[Protocol, ...]:
    """The full stack on the serpentine with each realism parameter of
    :data:`SENSITIVITY_PARAMETERS` halved and doubled, one at a time, beside the defaults."""
    protocols = [Protocol("default", "defaults", SERPENTINE, "cropnav")]
    for section, key, _ in SENSITIVITY_PARAMETERS:
        default = _default(section, key)
        for factor in SENSITIVITY_FACTORS:
            value = factor * default
            protocols.append(
                Protocol(
                    f"{key}/x{factor:g}",
                    f"{section}.{key} = {value:g} ({factor:g} × {default:g})",
                    SERPENTINE,
                    "cropnav",
                    options=(("scenario", _nested(section, key, value)),),
                    baselines=("default",),
                )
            )
    return tuple(protocols)


def rules_protocols(folder: str | Path = "agents/rules") -> tuple[Protocol, ...]:
    """The paper's stack, then each rule beyond the paper (a sparse stack config in ``folder``)
    switched on alone, then all of them (``AgentConfig.engineered``), on the serpentine."""
    files = sorted(_shipped_folder(folder).glob("*.yaml"))
    if not files:
        raise FileNotFoundError(f"no stack configs (*.yaml) in {str(folder)!r}")
    return (
        Protocol("paper", "the paper's stack", SERPENTINE, "cropnav"),
        *(
            Protocol(
                f"rule/{path.stem}",
                f"+ {path.stem}",
                SERPENTINE,
                f"cropnav:{path}",
                baselines=("paper",),
            )
            for path in files
        ),
        Protocol(
            "engineered",
            "+ every rule",
            SERPENTINE,
            "cropnav-engineered",
            baselines=("paper",),
        ),
    )


SUITES = ("paper", "stress", "learned", "sensitivity", "rules")


def suite_protocols(
    suite: str, scenarios: str | Path = "envs", agents: str | Path = "agents"
) -> tuple[Protocol, ...]:
    """The protocols of ``suite`` (one of :data:`SUITES`)."""
    if suite == "paper":
        return PAPER_PROTOCOLS
    if suite == "stress":
        return stress_protocols(scenarios)
    if suite == "learned":
        return learned_protocols(agents)
    if suite == "sensitivity":
        return sensitivity_protocols()
    if suite == "rules":
        return rules_protocols()
    raise ValueError(f"suite: unknown {suite!r}; known: {', '.join(SUITES)}")
