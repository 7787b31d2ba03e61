"""The stack with tuned controller gains: the assist agent's second baseline.

The assist agent adds a residual to the MPC's wheel command and is trained on the base env's
reward. The simple hand-built alternative it has to beat is the same stack with its MPC gains
tuned for that same reward, on training seeds only: :func:`tune` runs a coordinate search over
the gains of :data:`GAINS` (each scaled by each factor, one at a time, from the paper stack's
values; then the best factor of every gain that helped, together), scoring a candidate by the
mean episode return over the learned suite's fields (:data:`~.protocols.LEARNED_FIELDS`) on
seeds from :data:`~cropnav_gym.seeds.TUNING_SEED_OFFSET` up, which no training run and no
evaluation uses. The winner is written as an ``AgentConfig`` YAML that the learned suite picks
up (:data:`~.protocols.TUNED_STACK` in the agents folder), beside a JSON record of every
candidate's score per seed.

``cropnav tune`` runs it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cropnav_gym.config import to_dict
from cropnav_gym.experiments.protocols import LEARNED_FIELDS, Protocol
from cropnav_gym.experiments.runner import Task, run_tasks
from cropnav_gym.fileio import write_json_atomic, write_text_atomic
from cropnav_gym.seeds import TRAIN, TUNING_SEED_OFFSET, check_seeds
from cropnav_gym.stack.agent_config import AgentConfig

logger = logging.getLogger(__name__)


def _scale_mpc(config: AgentConfig, factor: float, fields: dict[str, Sequence[int]]) -> AgentConfig:
    """``config`` with the named MPC weight vectors' given entries multiplied by ``factor``."""
    changes = {}
    for name, indices in fields.items():
        weights = list(getattr(config.mpc, name))
        for i in indices:
            weights[i] *= factor
        changes[name] = tuple(weights)
    return dataclasses.replace(config, mpc=dataclasses.replace(config.mpc, **changes))


@dataclass(frozen=True)
class Gain:
    """One gain of the search: how scaling it changes a config."""

    name: str
    doc: str
    scale: Callable[[AgentConfig, float], AgentConfig]


#: The MPC gains (Eq. 3's weights) the search scales, stage and terminal weights together.
GAINS: tuple[Gain, ...] = (
    Gain(
        "position",
        "Q, Q_N on x, y: how hard the plan pulls back onto the reference",
        lambda c, f: _scale_mpc(c, f, {"q": (0, 1), "q_terminal": (0, 1)}),
    ),
    Gain(
        "heading",
        "Q, Q_N on θ: how hard it turns to the reference heading",
        lambda c, f: _scale_mpc(c, f, {"q": (2,), "q_terminal": (2,)}),
    ),
    Gain(
        "yaw_rate",
        "R on ω: how much a turn away from the reference's yaw rate costs",
        lambda c, f: _scale_mpc(c, f, {"r": (1,)}),
    ),
)
GAIN_NAMES = tuple(gain.name for gain in GAINS)


@dataclass(frozen=True)
class Candidate:
    """A point of the search: a factor per gain (1 = the paper stack's value)."""

    factors: tuple[tuple[str, float], ...]

    @property
    def label(self) -> str:
        changed = [f"{name}×{factor:g}" for name, factor in self.factors if factor != 1.0]
        return ", ".join(changed) or "the paper's gains"

    def config(self, base: AgentConfig) -> AgentConfig:
        factors = dict(self.factors)
        for gain in GAINS:
            if factors.get(gain.name, 1.0) != 1.0:
                base = gain.scale(base, factors[gain.name])
        return base


def _candidate(**factors: float) -> Candidate:
    return Candidate(tuple((name, float(factors.get(name, 1.0))) for name in GAIN_NAMES))


@dataclass(frozen=True)
class TuningResult:
    """Every candidate's mean return and per-run returns, and the winner."""

    scores: dict[Candidate, float]
    returns: dict[Candidate, list[float]]
    best: Candidate
    seeds: tuple[int, ...]


def tuning_seeds(n: int) -> tuple[int, ...]:
    """The first ``n`` tuning seeds (train split, from :data:`TUNING_SEED_OFFSET`)."""
    if n < 1:
        raise ValueError(f"seeds: need at least one, got {n}")
    seeds = tuple(range(TUNING_SEED_OFFSET, TUNING_SEED_OFFSET + n))
    check_seeds(seeds, TRAIN, "tuning")
    return seeds


def tune(
    seeds: int = 4,
    factors: Sequence[float] = (0.5, 2.0),
    base: AgentConfig | None = None,
    workers: int | None = None,
    progress: bool | None = None,
) -> TuningResult:
    """Coordinate search over :data:`GAINS` on ``seeds`` tuning seeds of each learned field.

    Round one scores the base config and every gain at every factor alone; round two scores
    every gain that beat the base at its best factor, all together (skipped when fewer than
    two did). The best candidate of both rounds wins; ties keep the base.
    """
    if not factors or any(not math.isfinite(f) or f <= 0.0 or f == 1.0 for f in factors):
        raise ValueError(f"factors: need finite factors > 0 other than 1, got {list(factors)}")
    base = base or AgentConfig()
    episode_seeds = tuning_seeds(seeds)
    start = _candidate()
    first = [start] + [_candidate(**{g.name: f}) for g in GAINS for f in factors]
    with tempfile.TemporaryDirectory(prefix="cropnav-tune-") as folder:
        returns = _score(first, base, episode_seeds, Path(folder), workers, progress)
        scores = {c: float(np.mean(r)) for c, r in returns.items()}
        best_factor = {}
        for gain in GAINS:
            alone = [c for c in first[1:] if dict(c.factors)[gain.name] != 1.0]
            top = max(alone, key=scores.__getitem__)
            if scores[top] > scores[start]:
                best_factor[gain.name] = dict(top.factors)[gain.name]
        if len(best_factor) >= 2:
            combined = _candidate(**best_factor)
            returns.update(_score([combined], base, episode_seeds, Path(folder), workers, progress))
            scores[combined] = float(np.mean(returns[combined]))
    best = max(scores, key=lambda c: (scores[c], c == start))
    return TuningResult(scores, returns, best, episode_seeds)


def _score(
    candidates: list[Candidate],
    base: AgentConfig,
    seeds: tuple[int, ...],
    folder: Path,
    workers: int | None,
    progress: bool | None,
) -> dict[Candidate, list[float]]:
    """Each candidate's episode returns, field by field and seed by seed."""
    tasks, owners = [], []
    for index, candidate in enumerate(candidates):
        path = folder / f"candidate_{len(list(folder.iterdir()))}_{index}.yaml"
        path.write_text(yaml.safe_dump(to_dict(candidate.config(base)), sort_keys=False))
        for name, _, env_id in LEARNED_FIELDS:
            protocol = Protocol(f"tune/{name}", candidate.label, env_id, f"cropnav:{path}")
            for seed in seeds:
                tasks.append(Task(protocol, seed))
                owners.append(candidate)
    records = run_tasks(tasks, workers=workers, progress=progress)
    returns: dict[Candidate, list[float]] = {c: [] for c in candidates}
    for owner, record in zip(owners, records, strict=True):
        returns[owner].append(float(record["return"]))
    return returns


def sparse_override(config: AgentConfig, base: AgentConfig) -> dict[str, Any]:
    """The entries of ``config`` that differ from ``base``, nested as an AgentConfig YAML
    holds them (``agents/cropnav.yaml`` is such an override of the code's defaults)."""

    def diff(new: dict[str, Any], old: dict[str, Any]) -> dict[str, Any]:
        out = {}
        for key, value in new.items():
            if isinstance(value, dict):
                nested = diff(value, old[key])
                if nested:
                    out[key] = nested
            elif value != old[key]:
                out[key] = value
        return out

    return diff(to_dict(config), to_dict(base))


def search_path(path: str | Path) -> Path:
    """Where :func:`write_tuned` records the search beside the tuned YAML ``path``."""
    return Path(path).with_suffix(".json")


def write_tuned(result: TuningResult, path: str | Path, base: AgentConfig | None = None) -> Path:
    """The winner as an AgentConfig YAML at ``path``, and ``path`` with ``.json``: the search.

    Raises:
        ValueError: ``path`` ends in ``.json``, where the search would overwrite the YAML.
    """
    base = base or AgentConfig()
    path = Path(path)
    if search_path(path) == path:
        raise ValueError(f"--out: {path} is where the search's record goes; name a .yaml")
    ranked = sorted(result.scores, key=result.scores.__getitem__, reverse=True)
    header = [
        "# The CropNav stack with tuned MPC gains: the assist agent's second baseline.",
        "# Written by `cropnav tune` (cropnav_gym.experiments.tuning): a coordinate search of",
        f"# the gains {', '.join(GAIN_NAMES)} on tuning seeds {result.seeds[0]}–"
        f"{result.seeds[-1]} of each",
        f"# learned field (train split), scored by mean episode return. Winner: "
        f"{result.best.label}",
        f"# ({result.scores[result.best]:.1f}; the paper's gains: "
        f"{result.scores[_candidate()]:.1f}). Every candidate: {search_path(path).name}.",
    ]
    body = yaml.safe_dump(sparse_override(result.best.config(base), base), sort_keys=False)
    text = "\n".join(header) + "\n" + (body if body.strip() != "{}" else "")
    write_text_atomic(path, text)
    record: dict[str, Any] = {
        "seeds": list(result.seeds),
        "fields": [name for name, _, _ in LEARNED_FIELDS],
        "objective": "mean episode return over fields x seeds",
        "best": dict(result.best.factors),
        "candidates": [
            {
                "factors": dict(c.factors),
                "label": c.label,
                "mean_return": result.scores[c],
                "returns": result.returns[c],
            }
            for c in ranked
        ],
    }
    write_json_atomic(search_path(path), record)
    return path


def describe(result: TuningResult) -> str:
    """A Markdown table of the candidates, best first."""
    lines = ["| candidate | mean return | min | max |", "|---|---|---|---|"]
    for c in sorted(result.scores, key=result.scores.__getitem__, reverse=True):
        r = result.returns[c]
        mark = " (chosen)" if c == result.best else ""
        lines.append(f"| {c.label}{mark} | {result.scores[c]:.1f} | {min(r):.1f} | {max(r):.1f} |")
    return "\n".join(lines)


__all__ = [
    "GAINS",
    "Candidate",
    "Gain",
    "TuningResult",
    "describe",
    "sparse_override",
    "tune",
    "tuning_seeds",
    "write_tuned",
]
