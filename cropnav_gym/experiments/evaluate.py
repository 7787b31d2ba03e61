"""``cropnav evaluate DRIVER``: the benchmark's protocol in one command.

DRIVER is any driver ``cropnav experiment`` takes (the stack and its ablations, ``oracle``,
``cropnav:<config.yaml>``, ``ppo:<path>``, ``rllib:<run>``) or a user's own policy,
``module:factory`` or ``path/to/file.py:factory`` (:mod:`cropnav_gym.experiments.user_policy`).
It runs the standard protocol of the driver's task on the standard evaluation seeds
(:data:`STANDARD_FIRST_SEED`, :data:`STANDARD_SEED_COUNT`):

- a driver of the benchmark's envs (the stack, the oracle, an agent trained on a benchmark id,
  a policy without ``--task``) on Table I's missions, the serpentine and the long path (the
  ``paper`` suite's envs);
- an agent of a learning task (its ``config.yml`` or ``rllib.json`` says which; a policy says
  so with ``--task``) on its task's protocols of the ``learned`` suite (the serpentine and
  random fields for a mission task, the single lanes for a row follower).

Each mission's driver is set beside the committed reference results of that mission
(:mod:`cropnav_gym.experiments.references`) on the seeds both ran, and paired with its
baselines there, the paper's stack first, by the project's paired bootstrap
(:func:`~cropnav_gym.experiments.report.compare`). The references are not rerun; a run whose
env or seeds they do not match is refused before it starts. It writes::

    results/evaluate/
      results.json  per-seed metrics, the protocols and their envs, the seeds, the driver's
                    digest, the references paired with, provenance
      table.md      per mission: the driver beside the references, then the paired comparisons
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cropnav_gym
from cropnav_gym.errors import UsageError, non_negative_int, positive_int
from cropnav_gym.experiments.drivers import (
    DRIVERS,
    PATH_DRIVERS,
    POLICY_PREFIX,
    PPO_PREFIX,
    RLLIB_PREFIX,
    RLLIB_RUN_FILE,
    check_driver,
)
from cropnav_gym.experiments.protocols import Protocol
from cropnav_gym.experiments.references import (
    PAPER_MISSIONS,
    Reference,
    ReferenceError,
    check_reference,
    driver_digest,
    env_record,
    read_references,
    run_provenance,
)
from cropnav_gym.experiments.report import (
    BOOTSTRAP,
    COVERAGE,
    MIN_EVENTS,
    Comparison,
    LaneComparison,
    compare,
    compare_lanes,
    json_ready,
    markdown_comparisons,
    markdown_lanes,
    markdown_table,
    summarise,
    verdict,
)
from cropnav_gym.experiments.runner import ENGINES, Task, run_tasks
from cropnav_gym.experiments.user_policy import (
    SPEC_FORM,
    absolute_spec,
    is_policy_spec,
    load_policy,
)
from cropnav_gym.fileio import write_json_atomic, write_text_atomic
from cropnav_gym.seeds import EVAL, check_seeds

logger = logging.getLogger(__name__)

#: The standard evaluation seeds: the first :data:`STANDARD_SEED_COUNT` of the evaluation split.
STANDARD_FIRST_SEED = EVAL.start
STANDARD_SEED_COUNT = 100
#: What the driver's protocols are called in its tables: ``<mission>/evaluated``.
EVALUATED = "evaluated"
#: The paper suite's mission -> the reference protocol that is the paper's stack there.
PAPER_STACK_REFERENCES = {"serpentine": "cropnav", "long_path": "long_path"}

HELP = (
    "evaluate a driver or your own policy (module:factory) on its task's standard protocol "
    "and seeds, beside the committed reference results"
)


def standard_seeds(count: int | None = None, first: int | None = None) -> tuple[int, ...]:
    """The first ``count`` standard seeds (default all), or ``count`` seeds from ``first``.

    Raises:
        UsageError: more seeds than the standard ones, or seeds outside the evaluation split.
    """
    count = STANDARD_SEED_COUNT if count is None else count
    if first is None and count > STANDARD_SEED_COUNT:
        raise UsageError(
            f"--seeds: the standard evaluation seeds are {STANDARD_SEED_COUNT} "
            f"({STANDARD_FIRST_SEED}–{STANDARD_FIRST_SEED + STANDARD_SEED_COUNT - 1}), got "
            f"{count}; more need --first-seed, and pair only where the references have them"
        )
    start = STANDARD_FIRST_SEED if first is None else first
    seeds = tuple(range(start, start + count))
    try:
        check_seeds(seeds, EVAL, "--first-seed")
    except ValueError as error:
        raise UsageError(str(error)) from None
    return seeds


def driver_name(text: str) -> str:
    """The runner's name of DRIVER: a driver of ``cropnav experiment`` as it is, a policy spec
    as ``policy:<spec>`` (a file's path made absolute).

    Raises:
        UsageError: neither.
    """
    if text.startswith(POLICY_PREFIX):
        text = text[len(POLICY_PREFIX) :]
    else:
        try:
            check_driver(text)
            return text
        except ValueError:
            pass
    if is_policy_spec(text):
        return POLICY_PREFIX + absolute_spec(text)
    known = ", ".join([*DRIVERS, *(p + "<path>" for p in PATH_DRIVERS if p != POLICY_PREFIX)])
    raise UsageError(f"DRIVER: unknown {text!r}; known: {known}, or a policy's {SPEC_FORM}")


def _trained_task(driver: str) -> str | None:
    """The env id a trained agent's run folder says it was trained on (None: it does not say)."""
    from cropnav_gym.config import load_yaml

    prefix = PPO_PREFIX if driver.startswith(PPO_PREFIX) else RLLIB_PREFIX
    path = Path(driver[len(prefix) :])
    folder = path if path.is_dir() else path.parent
    if not path.exists():
        raise UsageError(f"DRIVER: no trained agent at {path}")
    if (folder / RLLIB_RUN_FILE).is_file() and prefix == RLLIB_PREFIX:
        return str(json.loads((folder / RLLIB_RUN_FILE).read_text())["env_id"])
    if (folder / "config.yml").is_file():
        config = load_yaml(folder / "config.yml")
        if len(config) == 1:
            return str(next(iter(config)))
    return None


def driver_task(driver: str, task: str | None) -> str | None:
    """The learning task whose protocol a driver runs (None: the benchmark's missions).

    Raises:
        UsageError: ``task`` contradicts the driver, or a trained agent's task is unknown.
    """
    from cropnav_gym.envs.tasks import LEARNING_TASKS

    if driver.startswith((PPO_PREFIX, RLLIB_PREFIX)):
        trained = _trained_task(driver)
        if trained is None and task is None:
            raise UsageError(
                f"DRIVER: {driver} has no config.yml (or rllib.json) naming its env id: give "
                "--task ENV_ID"
            )
        if trained is not None and task is not None and trained != task:
            raise UsageError(f"--task: {driver} was trained on {trained}, not {task}")
        task = trained or task
    elif not driver.startswith(POLICY_PREFIX) and task in LEARNING_TASKS:
        raise UsageError(
            f"--task: {driver} drives the benchmark's envs, not the learning task {task}"
        )
    return task if task in LEARNING_TASKS else None


def _evaluated(protocol: Protocol, mission: str, title: str) -> Protocol:
    return dataclasses.replace(protocol, name=f"{mission}/{EVALUATED}", title=title)


def driver_protocols(
    driver: str, task: str | None, references: list[Reference], label: str | None = None
) -> tuple[Protocol, ...]:
    """The driver's protocols, one per mission, their baselines naming reference protocols.

    A benchmark driver runs each env of Table I's missions, paired with the paper's stack there.
    A trained agent of a learning task runs its protocols of the learned suite (as
    ``cropnav experiment learned`` builds them, its carried env keywords kept); a policy for a
    learning task runs the protocols of the committed agent of that task, without that agent's
    carried keywords (the task's own observation).

    ``label`` is what the titles call the driver (None: its name).

    Raises:
        ReferenceError: the references have no protocol of the task.
    """
    from cropnav_gym.envs.tasks import LEARNING_TASKS
    from cropnav_gym.experiments.protocols import learned_protocols

    label = driver.removeprefix(POLICY_PREFIX) if label is None else label
    if task is None:
        return tuple(
            Protocol(
                f"{mission}/{EVALUATED}",
                f"{mission}: {label} (evaluated)",
                env_id,
                driver,
                baselines=(PAPER_STACK_REFERENCES[mission],),
            )
            for env_id, mission in PAPER_MISSIONS.items()
        )
    if driver.startswith((PPO_PREFIX, RLLIB_PREFIX)):
        prefix = PPO_PREFIX if driver.startswith(PPO_PREFIX) else RLLIB_PREFIX
        path = Path(driver[len(prefix) :])
        folder = path if path.is_dir() else path.parent
        try:
            suite = learned_protocols(folder.parent)
        except FileNotFoundError as error:
            raise UsageError(str(error)) from None
        own = [
            p
            for p in suite
            if p.driver.startswith(prefix)
            and Path(p.driver[len(prefix) :]).resolve() == folder.resolve()
        ]
        return tuple(_evaluated(p, p.name.split("/")[0], f"{p.title} (evaluated)") for p in own)
    carried = set(LEARNING_TASKS[task].carried_kwargs)
    templates = [r.protocol for r in references if r.protocol.env_id == task]
    if not templates:
        raise ReferenceError(
            f"--task {task}: the references hold no protocol of an agent of {task} to run the "
            "policy on"
        )
    first = {t.name.split("/")[0]: t for t in reversed(templates)}  # one per mission
    return tuple(
        _evaluated(
            dataclasses.replace(
                template,
                driver=driver,
                options=tuple((k, v) for k, v in template.options if k not in carried),
            ),
            mission,
            f"{mission}: {label} (evaluated)",
        )
        for mission, template in sorted(first.items())
    )


@dataclass(frozen=True)
class Evaluation:
    """What ``cropnav evaluate`` produced."""

    folder: Path
    protocols: tuple[Protocol, ...]
    runs: list[dict[str, Any]]
    comparisons: list[Comparison]
    lanes: list[LaneComparison]
    table: str


def _mission(protocol: Protocol) -> str:
    return protocol.name.split("/")[0]


def _checked_references(
    protocols: tuple[Protocol, ...],
    references: list[Reference],
    seeds: tuple[int, ...],
    max_steps: int | None,
    every_seed: bool,
) -> dict[str, tuple[list[Reference], tuple[int, ...]]]:
    """Per mission: its references (each checked) and the seeds the driver pairs on."""
    envs: dict[tuple[str, str, int], dict[str, Any]] = {}
    chosen: dict[str, tuple[list[Reference], tuple[int, ...]]] = {}
    for protocol in protocols:
        mission = _mission(protocol)
        present = [r for r in references if r.mission == mission]
        names = {r.protocol.name for r in present}
        for baseline in protocol.baselines:
            if baseline not in names:
                suite = references[0].suite
                raise ReferenceError(
                    f"no reference result of {suite} protocol {baseline!r} (the baseline of "
                    f"{protocol.title}) in {references[0].path.parent}: "
                    f"'cropnav experiment {suite} --reference-out ...' writes it"
                )
        common = seeds
        for reference in present:
            key = (
                reference.protocol.env_id,
                repr(sorted(reference.protocol.env_kwargs.items())),
                reference.env["digest_seed"],
            )
            if key not in envs:
                envs[key] = env_record(reference.protocol, reference.env["digest_seed"])
            held = check_reference(
                reference, seeds, max_steps, every_seed=every_seed, env=envs[key]
            )
            common = tuple(seed for seed in common if seed in held)
        if not common:
            raise ReferenceError(f"{mission}: no seed of this run is held by all of its references")
        chosen[mission] = (present, common)
    return chosen


def evaluate(
    driver: str,
    out: str | Path,
    *,
    task: str | None = None,
    seeds: tuple[int, ...] = tuple(range(STANDARD_FIRST_SEED, STANDARD_FIRST_SEED + 10)),
    every_seed: bool = True,
    max_steps: int | None = None,
    references: str | Path | None = None,
    workers: int | None = None,
    engine: str = "local",
    progress: bool | None = None,
) -> Evaluation:
    """Run ``driver`` on its standard protocols over ``seeds`` and write ``results.json`` and
    ``table.md`` into ``out``.

    Args:
        driver: DRIVER as the command takes it (:func:`driver_name`).
        out: The results folder.
        task: The learning task a policy is for (None: the benchmark's missions).
        seeds: The seeds (:func:`standard_seeds`).
        every_seed: Refuse references without every seed (the standard seeds); else pair on
            the seeds they have.
        max_steps: Cut every run at this many steps (the references must have the same).
        references: The folder of reference results (None: the committed ones).
        workers: Worker processes (None: one per CPU).
        engine: A key of :data:`~cropnav_gym.experiments.runner.ENGINES`.
        progress: The runs' progress bar: True, False, or None for "on a terminal".

    Raises:
        UsageError: a bad driver or task; ReferenceError: references missing or mismatched.
    """
    from cropnav_gym import shipped
    from cropnav_gym.experiments.experiment import driver_provenance

    name = driver_name(driver)
    own_task = driver_task(name, task)
    suite = "paper" if own_task is None else "learned"
    folder = Path(references) if references is not None else shipped.folder("references")
    available = read_references(folder, suite)
    protocols = driver_protocols(name, own_task, available, label=driver)
    if not protocols:
        raise UsageError(f"DRIVER: no protocol of the {suite} suite runs {driver}")
    chosen = _checked_references(protocols, available, seeds, max_steps, every_seed)
    try:  # a policy that does not load, or a file that is not there, fails before the runs
        if name.startswith(POLICY_PREFIX):
            load_policy(name[len(POLICY_PREFIX) :])
        digest = driver_digest(name)
    except (ValueError, OSError) as error:
        raise UsageError(str(error)) from None

    tasks = [Task(p, seed, max_steps) for p in protocols for seed in seeds]
    logger.info(
        "evaluate %s: %d protocols x %d seeds (%d–%d) = %d runs",
        name,
        len(protocols),
        len(seeds),
        seeds[0],
        seeds[-1],
        len(tasks),
    )
    runs = run_tasks(tasks, workers, progress=progress, engine=engine)
    for run in runs:
        run.pop("trajectory", None)  # a results file of metrics; the paths are the figures'

    comparisons: list[Comparison] = []
    lanes: list[LaneComparison] = []
    sections = []
    for protocol in protocols:
        present, common = chosen[_mission(protocol)]
        mine = [r for r in runs if r["protocol"] == protocol.name and r["seed"] in common]
        by_name = {r.protocol.name: r for r in present}
        # the baselines first, the paper's stack leading, then the other references
        shown = sorted(present, key=lambda r: r.protocol.name not in protocol.baselines)
        summaries = [summarise(protocol, mine)] + [
            summarise(r.protocol, r.runs_on(common)) for r in shown
        ]
        paired = [
            compare(
                protocol,
                by_name[b].protocol,
                mine,
                by_name[b].runs_on(common),
                both_complete_only=protocol.lane,
            )
            for b in protocol.baselines
        ]
        laned = [
            compare_lanes(protocol, by_name[b].protocol, mine, by_name[b].runs_on(common))
            for b in protocol.baselines
            if protocol.lane
        ]
        comparisons += paired
        lanes += laned
        section = (
            f"## {_mission(protocol)}\n\n{len(common)} seeds, {common[0]}–{common[-1]}: the "
            "driver beside the reference results on the same seeds.\n\n"
            + markdown_table(summaries)
            + f"\nPaired with {', '.join(by_name[b].protocol.title for b in protocol.baselines)}"
            f"{' (the paper’s stack first)' if len(protocol.baselines) > 1 else ''}, per seed, "
            "on the primary metric first: mean of "
            f"driver − reference, bootstrap {100 * COVERAGE:.0f} % interval over the seeds "
            f'({BOOTSTRAP} resamples); "too few events": under {MIN_EVENTS} on both sides.\n\n'
            + markdown_comparisons(paired)
        )
        if laned:
            section += "\n" + markdown_lanes(laned)
        sections.append(section)
    head = (
        f"# cropnav evaluate {driver}\n\n{len(seeds)} seeds, {seeds[0]}–{seeds[-1]} (the standard"
        f" evaluation seeds: {STANDARD_SEED_COUNT} from {STANDARD_FIRST_SEED}); references: "
        f"{folder.name}/ (package {available[0].version}); driver digest sha256 {digest[:16]}…"
        "\n\n"
    )
    table = head + "\n".join(sections)
    out = Path(out)
    write_text_atomic(out / "table.md", table)
    record = {
        "driver": driver,
        "driver_name": name,
        "driver_digest": digest,
        "task": own_task,
        "suite": suite,
        "version": cropnav_gym.__version__,
        "seeds": list(seeds),
        "max_steps": max_steps,
        "protocols": [
            {
                "name": p.name,
                "title": p.title,
                "env_id": p.env_id,
                "env_kwargs": p.env_kwargs,
                "baselines": list(p.baselines),
                "env": env_record(p, seeds[0]),
            }
            for p in protocols
        ],
        "references": {
            mission: {"files": [r.path.name for r in present], "paired_seeds": list(common)}
            for mission, (present, common) in chosen.items()
        },
        "comparisons": [
            {**dataclasses.asdict(c), "verdicts": {d.metric: verdict(d) for d in c.differences}}
            for c in comparisons
        ],
        "lanes": [dataclasses.asdict(c) for c in lanes],
        "provenance": {**run_provenance(), "drivers": driver_provenance(protocols)},
        "runs": runs,
    }
    write_json_atomic(out / "results.json", json_ready(record))
    return Evaluation(out, protocols, runs, comparisons, lanes, table)


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cropnav evaluate`` options."""
    from cropnav_gym.envs.tasks import LEARNING_TASKS

    parser.add_argument(
        "driver",
        metavar="DRIVER",
        help="a driver of cropnav experiment (cropnav, no-recovery, gnss-only, "
        "cropnav-engineered, oracle, cropnav:CONFIG.yaml, ppo:PATH, rllib:RUN) or your policy "
        f"as {SPEC_FORM} (a callable returning an object with predict(obs), optionally "
        "reset(info))",
    )
    parser.add_argument(
        "--task",
        choices=(*cropnav_gym.ENV_IDS, *LEARNING_TASKS),
        default=None,
        metavar="ENV_ID",
        help="the env id a policy acts in: a learning task's id runs that task's protocol; "
        "default: the benchmark's (Table I's missions). Trained agents' folders say it",
    )
    parser.add_argument(
        "--seeds",
        type=positive_int,
        default=None,
        help=f"the first N of the {STANDARD_SEED_COUNT} standard evaluation seeds (from "
        f"{STANDARD_FIRST_SEED}; default all)",
    )
    parser.add_argument(
        "--first-seed",
        type=non_negative_int,
        default=None,
        help="seeds start here instead (pairs only on the seeds the references hold)",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="cut every run at this many steps (the references must have been run so)",
    )
    parser.add_argument(
        "--references",
        default=None,
        metavar="DIR",
        help="the reference results (default: the committed references/)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes (default: one per CPU; 1 runs in this process)",
    )
    parser.add_argument(
        "--engine",
        choices=tuple(ENGINES),
        default="local",
        help="local: this machine's process pool (default); ray: each run a Ray task on a Ray "
        "started here (needs the ray extra)",
    )
    parser.add_argument(
        "--out", default="results/evaluate", help="results folder (default: results/evaluate)"
    )


def run_evaluate(args: argparse.Namespace) -> int:
    """``cropnav evaluate``: check the arguments, run, print the table."""
    import importlib.util

    if not str(args.out).strip():
        raise UsageError("--out: must be a folder path, got an empty one")
    if args.engine == "ray" and importlib.util.find_spec("ray") is None:
        raise UsageError("--engine ray needs the ray extra: pip install 'cropnav-gym[ray]'")
    seeds = standard_seeds(args.seeds, args.first_seed)
    evaluation = evaluate(
        args.driver,
        args.out,
        task=args.task,
        seeds=seeds,
        every_seed=args.first_seed is None,
        max_steps=args.max_steps,
        references=args.references,
        workers=args.workers,
        engine=args.engine,
        progress=False if getattr(args, "quiet", False) else None,
    )
    sys.stdout.write(evaluation.table)
    sys.stdout.write(f"\nwritten to {evaluation.folder}/: table.md, results.json\n")
    return 0
