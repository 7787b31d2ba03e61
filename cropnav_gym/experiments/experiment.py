"""``cropnav experiment``: run a suite of protocols over seeds and write Table I, the figures
and a video into one results folder.

The folder::

    results/paper/
      table.md        the summary table (ours beside the paper's), the paired comparisons and
                      the lanes (learned suite), and every run
      paired.md       the paired comparisons and the lanes alone (learned suite): quotable
      table.csv       the summary, one row per protocol
      summary.json    the summary, comparisons and seed split, with the settings it ran with
      provenance.json the stack config its stack drivers ran with (resolved: every key, the
                      file's overrides applied), its sha256, the dependency versions, and
                      per trained agent or stack config driving a protocol what identifies
                      it (model sha256, recipe hash, seed, steps; config digest)
      runs.json       every run's metrics, events and driven path
      runs/           each run as it finished, with its protocol's behaviour key: a suite
                      interrupted, or run again into the same folder, reuses the runs whose
                      key holds (run_store.py; --fresh discards them)
      figures/        one paths figure per protocol (Figs. 3-6), comparison.png; beside
                      each, for a field with a geodetic origin (a planting map, a waypoint
                      file, mission.origin), the same runs on a map: <protocol>.geojson
      video.mp4       one episode of the first CropNav protocol, top-down, with its mode
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import importlib.metadata
import json
import logging
import platform
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import cropnav_gym
from cropnav_gym.config import ConfigError, to_dict
from cropnav_gym.errors import UsageError, require_extra
from cropnav_gym.experiments.drivers import make_driver
from cropnav_gym.experiments.episode import run_episode
from cropnav_gym.experiments.figures import comparison_figure, protocol_figures
from cropnav_gym.experiments.protocols import Protocol, suite_protocols
from cropnav_gym.experiments.references import check_suite, run_provenance, write_references
from cropnav_gym.experiments.report import (
    BOOTSTRAP,
    COVERAGE,
    Comparison,
    LaneComparison,
    Summary,
    compare,
    compare_lanes,
    csv_table,
    json_ready,
    markdown_comparisons,
    markdown_lanes,
    markdown_runs,
    markdown_table,
    summarise,
    verdict,
)
from cropnav_gym.experiments.results_page import results_page
from cropnav_gym.experiments.run_store import RUNS, RunStore, normalised
from cropnav_gym.experiments.runner import Task, run_tasks
from cropnav_gym.experiments.video import write_mp4
from cropnav_gym.fileio import write_json_atomic, write_text_atomic
from cropnav_gym.seeds import EVAL, SeedSplit, split_named, split_of

logger = logging.getLogger(__name__)

#: What a ``--quick`` run's table says first: its numbers are not results.
QUICK_BANNER = (
    "QUICK RUN: one seed, 300 steps per run. A pipeline check, not results: its numbers "
    "(distances, interventions, completion) say nothing about the drivers."
)


#: Seeds per protocol when none are given: the headline suites (Table I, the learned suite) at
#: the standard 100 evaluation seeds, on which the references (references/) are recorded and
#: at which their cells have the counts a verdict needs (docs/experiments.md, power).
DEFAULT_SEEDS = {"paper": 100, "stress": 10, "learned": 100, "sensitivity": 5, "rules": 10}


def suite_seeds(
    suite: str, count: int | None = None, split: str | None = None, first: int | None = None
) -> tuple[int, ...]:
    """The seeds of a suite: ``count`` seeds (:data:`DEFAULT_SEEDS`) from ``first``, by default
    the start of ``split`` (by default the evaluation split).

    Raises:
        ValueError: the seeds leave the split named (or, without ``split``, span two splits).
    """
    count = DEFAULT_SEEDS.get(suite, 10) if count is None else count
    if count < 1:
        raise ValueError(f"seeds: need at least one seed, got {count}")
    named = None if split is None else split_named(split)
    start = (named or EVAL).start if first is None else first
    seeds = tuple(range(start, start + count))
    if named is None:
        split_of(seeds)
    elif not all(seed in named for seed in seeds):
        raise ValueError(
            f"seeds {seeds[0]}–{seeds[-1]} are not all in the {named}: pick --first-seed inside "
            "it, or the split the seeds come from"
        )
    return seeds


@dataclass(frozen=True)
class Settings:
    """How a suite is run (recorded in summary.json)."""

    suite: str = "paper"
    seeds: tuple[int, ...] = tuple(range(EVAL.start, EVAL.start + 10))  # the evaluation split
    workers: int | None = None  # None: one per CPU
    engine: str = "local"  # runner.ENGINES: local, this machine's process pool, or ray
    ray_address: str | None = None  # a running Ray cluster's (None: Ray on this machine)
    ray_ship_package: bool = False  # upload this cropnav_gym to Ray's workers
    max_steps: int | None = None  # None: the env's own limit (whole missions)
    video: bool = True
    video_every: int = 10  # [steps] one frame per simulated second
    video_fps: float = 20.0
    video_max_steps: int | None = None  # None: the whole episode
    scenarios: str = "envs"  # the stress suite's folder
    agents: str = "agents"  # the learned suite's folder of trained agents
    pipeline_check: bool = False  # a --quick run: its table carries QUICK_BANNER
    # fnmatch patterns of the protocols to run (empty: all); their baselines come along
    only: tuple[str, ...] = ()
    # the stack drivers' config YAML, a sparse override of AgentConfig's defaults (None: the
    # defaults); see drivers.STACK_DRIVERS
    agent: str | None = None
    # a folder to write each protocol's runs into as a reference result (the paper and learned
    # suites; experiments/references.py), None: none
    reference_out: str | None = None
    # discard the runs stored in the results folder (run_store.py) instead of reusing them
    fresh: bool = False
    # a folder of reference results (references.py) whose runs the suite adopts for the
    # protocols they match (run_store.RunStore.adopt), None: none
    reuse_references: str | None = None
    # a Markdown page to write the summary and comparisons to, with where they came from
    # (results_page.py; e.g. docs/results/paper.md), None: none
    results_page: str | None = None

    @classmethod
    def quick(cls, suite: str = "paper") -> Settings:
        """A few hundred steps of one seed per protocol: checks the pipeline, not the stack."""
        return cls(
            suite=suite,
            seeds=(EVAL.start,),
            max_steps=300,
            video_every=5,
            video_max_steps=100,
            pipeline_check=True,
        )

    @property
    def split(self) -> SeedSplit:
        """The seed split the seeds come from (ValueError if they span two)."""
        return split_of(self.seeds)


def select(protocols: tuple[Protocol, ...], patterns: tuple[str, ...]) -> tuple[Protocol, ...]:
    """The protocols whose names match one of the fnmatch ``patterns`` (all when there are
    none), with the baselines they are compared with, in the suite's order."""
    if not patterns:
        return protocols
    chosen = {p.name for p in protocols if any(fnmatch.fnmatchcase(p.name, q) for q in patterns)}
    if not chosen:
        names = ", ".join(p.name for p in protocols)
        raise UsageError(
            f"--only: no protocol matches {', '.join(patterns)}; the suite has {names}"
        )
    for protocol in protocols:
        if protocol.name in chosen:
            chosen.update(protocol.baselines)
    return tuple(p for p in protocols if p.name in chosen)


@dataclass(frozen=True)
class Results:
    """What an experiment produced: per-protocol summaries, every run, and the comparisons."""

    summaries: list[Summary]
    runs: list[dict[str, Any]]
    folder: Path
    comparisons: list[Comparison] = dataclasses.field(default_factory=list)
    lanes: list[LaneComparison] = dataclasses.field(default_factory=list)


def comparisons_of(
    protocols: tuple[Protocol, ...], by_protocol: dict[str, list[dict[str, Any]]]
) -> tuple[list[Comparison], list[LaneComparison]]:
    """Every protocol against each of its baselines, paired on seeds; lanes also lane by lane."""
    named = {p.name: p for p in protocols}
    paired: list[Comparison] = []
    lanes: list[LaneComparison] = []
    for protocol in protocols:
        for name in protocol.baselines:
            if name not in named:
                raise ValueError(f"{protocol.name}: baseline {name!r} is not in the suite")
            baseline = named[name]
            mine, theirs = by_protocol[protocol.name], by_protocol[name]
            paired.append(
                compare(protocol, baseline, mine, theirs, both_complete_only=protocol.lane)
            )
            if protocol.lane:
                lanes.append(compare_lanes(protocol, baseline, mine, theirs))
    return paired, lanes


def _file_name(protocol: Protocol) -> str:
    return protocol.name.replace("/", "__")


#: The files every suite writes at the top of its results folder.
OUTPUT_FILES = (
    "table.md",
    "paired.md",
    "table.csv",
    "summary.json",
    "provenance.json",
    "runs.json",
)
#: The folder of the figures, inside the results folder.
FIGURES = "figures"


def output_names(settings: Settings) -> list[str]:
    """Every file and folder :func:`run_experiment` writes, relative to its results folder (a
    folder's name ends in ``/``): checked before the first run, so that a name taken by a
    folder or a file does not lose the runs at the end."""
    protocols = select(
        suite_protocols(settings.suite, settings.scenarios, settings.agents), settings.only
    )
    names = [*OUTPUT_FILES, f"{FIGURES}/", f"{FIGURES}/comparison.png", f"{RUNS}/"]
    for protocol in protocols:
        stem = f"{FIGURES}/{_file_name(protocol)}"
        names += [f"{stem}.png", f"{stem}.geojson"]
    if settings.video:
        names.append("video.mp4")
    return names


def _run_or_reuse(tasks: list[Task], settings: Settings, out: Path) -> list[dict[str, Any]]:
    """Every task's record, in task order: the runs stored in ``out`` whose protocol still
    behaves as when they ran (run_store.py), and the others run now, each stored as it ends."""
    if settings.fresh:
        shutil.rmtree(out / RUNS, ignore_errors=True)
    protocols = {task.protocol.name: task.protocol for task in tasks}
    store = RunStore(out, protocols, settings.max_steps, settings.agent)
    if settings.reuse_references is not None and settings.agent is None:
        from cropnav_gym.experiments.references import read_references

        adopted = store.adopt(read_references(settings.reuse_references, settings.suite))
        logger.info("adopted %d runs of the references in %s", adopted, settings.reuse_references)
    records: dict[tuple[str, int], dict[str, Any]] = {}
    for name in protocols:
        seeds = [t.seed for t in tasks if t.protocol.name == name]
        for seed, run in store.reusable(name, seeds).items():
            records[name, seed] = run
    todo = [t for t in tasks if (t.protocol.name, t.seed) not in records]
    if records:
        logger.info(
            "reusing %d stored runs of %d from %s (--fresh runs them again)",
            len(records),
            len(tasks),
            out / RUNS,
        )
    if todo:
        fresh = run_tasks(
            todo,
            settings.workers,
            engine=settings.engine,
            address=settings.ray_address,
            ship_package=settings.ray_ship_package,
            on_result=store.save,
        )
        for task, record in zip(todo, fresh, strict=True):
            records[task.protocol.name, task.seed] = normalised(record)
    return [records[t.protocol.name, t.seed] for t in tasks]


def run_experiment(settings: Settings, out: str | Path) -> Results:
    """Run the suite and write every output into ``out``."""
    out = Path(out)
    if not settings.seeds:
        raise ValueError("seeds: need at least one seed")
    split = settings.split
    protocols = select(
        suite_protocols(settings.suite, settings.scenarios, settings.agents), settings.only
    )
    if settings.suite == "learned" and split is not EVAL:
        logger.warning("learned suite on the %s: not held out from training", split)
    if settings.reference_out is not None:
        check_suite(settings.suite)
    provenance = stack_provenance(settings.agent)  # a bad config fails before any run
    # the checkout's state before this run writes anything (a results page inside it)
    page_provenance = run_provenance() if settings.results_page is not None else {}
    provenance["drivers"] = driver_provenance(protocols)
    # the figures and the video come after every run: a missing extra fails before the first
    require_extra("matplotlib", "the experiment's figures")
    if settings.video:
        require_extra("pygame", "the experiment's video (its frames)")
        require_extra("imageio_ffmpeg", "the experiment's video")
    started = time.perf_counter()
    tasks = [
        Task(p, seed, settings.max_steps, settings.agent)
        for p in protocols
        for seed in settings.seeds
    ]
    logger.info(
        "%s suite: %d protocols x %d seeds (%s) = %d runs",
        settings.suite,
        len(protocols),
        len(settings.seeds),
        split,
        len(tasks),
    )
    runs = _run_or_reuse(tasks, settings, out)
    by_protocol = {p.name: [r for r in runs if r["protocol"] == p.name] for p in protocols}
    summaries = [summarise(p, by_protocol[p.name]) for p in protocols]
    comparisons, lanes = comparisons_of(protocols, by_protocol)

    seeds = settings.seeds
    head = (
        f"# {settings.suite} suite: {len(seeds)} seeds per protocol, {seeds[0]}–{seeds[-1]} "
        f"from the {split}\n\n"
    )
    banner = f"**{QUICK_BANNER}**\n\n" if settings.pipeline_check else ""
    paired = _paired_markdown(comparisons, lanes)
    verdicts = []
    if settings.suite == "learned":
        from cropnav_gym.experiments.by_task import markdown_task_verdicts, task_verdicts

        verdicts = task_verdicts(protocols, by_protocol, comparisons)
        paired += markdown_task_verdicts(verdicts)
    write_text_atomic(
        out / "table.md",
        head
        + banner
        + markdown_table(summaries)
        + paired
        + "\n## Every run\n\n"
        + markdown_runs(runs),
    )
    if paired:
        write_text_atomic(out / "paired.md", head + paired.lstrip("\n"))
    else:  # a previous suite's comparisons are not this one's
        (out / "paired.md").unlink(missing_ok=True)
    write_text_atomic(out / "table.csv", csv_table(summaries))
    meta = {
        "version": cropnav_gym.__version__,
        "settings": asdict(settings),
        "seed_split": {"name": split.name, "start": split.start, "stop": split.stop},
        "wall_time_s": time.perf_counter() - started,
        "summaries": [asdict(s) for s in summaries],
        "comparisons": [
            {**asdict(c), "verdicts": {d.metric: verdict(d) for d in c.differences}}
            for c in comparisons
        ],
        "lanes": [asdict(c) for c in lanes],
        "by_task": [asdict(v) for v in verdicts],
    }
    write_json_atomic(out / "summary.json", json_ready(meta))
    write_json_atomic(out / "provenance.json", json_ready(provenance))
    write_json_atomic(out / "runs.json", json_ready({"runs": runs}))
    if settings.results_page is not None:
        body = markdown_table(summaries) + paired
        page = results_page(
            settings.suite,
            seeds,
            str(split),
            body,
            page_provenance,
            provenance["agent"]["sha256"],
        )
        write_text_atomic(Path(settings.results_page), page)
    if settings.reference_out is not None:
        written = write_references(
            settings.suite,
            protocols,
            by_protocol,
            settings.seeds,
            settings.max_steps,
            settings.reference_out,
        )
        logger.info("wrote %d reference results to %s", len(written), settings.reference_out)

    for protocol in protocols:
        summary = next(s for s in summaries if s.protocol == protocol.name)
        target = out / "figures" / f"{_file_name(protocol)}.png"
        protocol_figures(
            protocol.env_id, protocol.env_kwargs, by_protocol[protocol.name], summary, target
        )
    if any(s.paper_m_per_intervention is not None for s in summaries):
        comparison_figure(summaries, out / "figures" / "comparison.png")
    if settings.video:
        _video(protocols, settings, out / "video.mp4")
    logger.info("wrote %s in %.0f s", out, time.perf_counter() - started)
    return Results(summaries, runs, out, comparisons, lanes)


#: The packages whose versions a results folder records (those installed).
DEPENDENCIES = ("numpy", "casadi", "pymunk", "gymnasium", "torch", "stable-baselines3")


def dependency_versions() -> dict[str, str]:
    """Python's and each installed package of :data:`DEPENDENCIES`'s version (read from the
    installed metadata: nothing is imported)."""
    versions = {"python": platform.python_version(), "cropnav_gym": cropnav_gym.__version__}
    for name in DEPENDENCIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue  # an optional one (torch, stable-baselines3) not installed
    return versions


def config_digest(config: dict[str, Any]) -> str:
    """sha256 (hex) of a config's canonical JSON: equal configs, equal digests."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def stack_provenance(agent: str | None) -> dict[str, Any]:
    """What a results folder records of the stack it ran: the config YAML given (or None),
    the config resolved from it (every key), its digest, and the dependency versions."""
    from cropnav_gym.stack.agent_config import AgentConfig

    config = AgentConfig() if agent is None else AgentConfig.from_yaml(agent)
    resolved = to_dict(config)
    return {
        "agent": {
            "path": agent,
            "config": resolved,
            "sha256": config_digest(resolved),
        },
        "versions": dependency_versions(),
    }


def _file_digest(path: Path) -> str | None:
    """sha256 (hex) of a file's bytes; None when it is not there."""
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def driver_provenance(protocols: Sequence[Protocol]) -> dict[str, dict[str, Any]]:
    """Per protocol whose driver is a file (a trained agent, a stack config), what identifies
    it: a trained agent's folder, its model's sha256 and its run's recipe hash, seed and steps
    (``state.json``); a stack config's path and resolved digest."""
    from cropnav_gym.experiments.drivers import PPO_PREFIX, STACK_PREFIX
    from cropnav_gym.rl.artifacts import read_json
    from cropnav_gym.stack.agent_config import AgentConfig

    records: dict[str, dict[str, Any]] = {}
    for protocol in protocols:
        driver = protocol.driver
        if driver.startswith(PPO_PREFIX):
            path = Path(driver[len(PPO_PREFIX) :])
            folder = path if path.is_dir() else path.parent
            state = read_json(folder / "state.json") or {}  # damaged: a ConfigError naming it
            if not isinstance(state, dict):
                raise ConfigError(f"{folder / 'state.json'}: not a JSON object")
            records[protocol.name] = {
                "driver": driver,
                "model_sha256": _file_digest(folder / "model.zip" if path.is_dir() else path),
                **{key: state.get(key) for key in ("env_id", "recipe_hash", "seed")},
                "timesteps": state.get("num_timesteps"),
            }
        elif driver.startswith(STACK_PREFIX):
            path = driver[len(STACK_PREFIX) :]
            records[protocol.name] = {
                "driver": driver,
                "sha256": config_digest(to_dict(AgentConfig.from_yaml(path))),
            }
    return records


def _paired_markdown(comparisons: list[Comparison], lanes: list[LaneComparison]) -> str:
    """The comparisons' sections of table.md (empty without any)."""
    text = ""
    if comparisons:
        text += (
            f"\n## Paired with the baselines\n\n"
            "Per seed, agent − baseline; mean over the seeds both runs define the metric, with a "
            f"bootstrap {100 * COVERAGE:.0f} % interval over those seeds ({BOOTSTRAP} resamples). "
            '"beats": the whole interval favours the agent (lower is better for every metric).'
            "\n\n" + markdown_comparisons(comparisons)
        )
    if lanes:
        text += (
            "\n## Lanes\n\nThe stack as a row follower beside each learned row follower, on the "
            "same lanes.\n\n" + markdown_lanes(lanes)
        )
    return text


def _video(protocols: tuple[Protocol, ...], settings: Settings, path: Path) -> Path:
    """One episode of the first protocol the full stack drives (else the first), recorded."""
    protocol = next((p for p in protocols if p.driver == "cropnav"), protocols[0])
    seed = settings.seeds[0]
    env = gym.make(protocol.env_id, render_mode="rgb_array", **protocol.env_kwargs)
    frames: list[np.ndarray] = []

    def grab(step: int, env: gym.Env, driver: Any) -> None:
        if step % settings.video_every == 0:
            env.unwrapped.set_render_overlay(**driver.render_overlay())
            frames.append(env.render()[::2, ::2].copy())  # 320 px square: small files

    limits = [v for v in (settings.max_steps, settings.video_max_steps) if v is not None]
    logger.info("recording %s seed %d", protocol.name, seed)
    try:
        run_episode(
            env,
            seed,
            make_driver(protocol.driver, settings.agent),
            min(limits) if limits else None,
            progress=False,
            on_step=grab,
        )
    finally:
        env.close()
    return write_mp4(path, frames, settings.video_fps)
