"""The seed split: which episode seeds training may see and which are kept for evaluation.

A seed fixes a whole episode (the field, the noise, the leaves), so a learned agent evaluated on
a seed it was trained on is graded on a field it has seen. Within the episode every random
process draws from a stream of its own, keyed by its name under one root drawn from the seed
(:mod:`cropnav_gym.streams`, whose ``STREAMS`` names each stream and what it drives: the field's
planting and terrain, the mission's lanes and start, the robot's traction drift, motors and
rough-ground yaw, each sensor's errors, the GNSS bias apart from its fix, the LiDAR's leaves
on the window apart from its noise), so two drivers on one seed meet the same disturbances. The
seeds are split once, here:

- **train** ``[0, 1 000 000)``: training and validation — a PPO run's envs, its periodic
  evaluation episodes (``seed + VALIDATION_SEED_OFFSET``), the imitation's episodes
  (``seed + IMITATION_SEED_OFFSET + i``), the episodes the learning tasks draw themselves, and
  the tuning of the stack's gains (``TUNING_SEED_OFFSET + i``,
  :mod:`cropnav_gym.experiments.tuning`).
- **eval** ``[1 000 000, 2**31)``: the experiments' headline rows (``cropnav experiment``
  starts there by default).

:func:`check_training_seeds` is what training calls; it refuses a recipe whose seed would put
any of those episodes in the evaluation split.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class SeedSplit:
    """A named half-open range of episode seeds."""

    name: str
    start: int  # first seed of the split
    stop: int  # one past the last

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.start <= seed < self.stop

    def __str__(self) -> str:
        return f"{self.name} split [{self.start}, {self.stop})"


TRAIN = SeedSplit("train", 0, 1_000_000)
EVAL = SeedSplit("eval", 1_000_000, 2**31)
#: Split names (``cropnav experiment --split``) -> splits.
SPLITS = {split.name: split for split in (TRAIN, EVAL)}

#: A PPO run's periodic evaluation (validation) episodes are seeded from its recipe's
#: ``seed + VALIDATION_SEED_OFFSET``, away from its training envs' ``seed + i``.
VALIDATION_SEED_OFFSET = 250_000
#: The imitation's episodes are seeded ``seed + IMITATION_SEED_OFFSET + i``, apart from both.
IMITATION_SEED_OFFSET = 500_000
#: The tuning of the stack's gains (``cropnav tune``) drives episodes ``TUNING_SEED_OFFSET + i``.
TUNING_SEED_OFFSET = 750_000


def split_named(name: str) -> SeedSplit:
    """The split called ``name`` (``"train"`` or ``"eval"``); ValueError names the known ones."""
    if name not in SPLITS:
        raise ValueError(f"split: unknown {name!r}; known: {', '.join(SPLITS)}")
    return SPLITS[name]


def split_of(seeds: int | Iterable[int]) -> SeedSplit:
    """The split holding ``seeds`` (one seed or several); ValueError if they span both."""
    values = [seeds] if isinstance(seeds, int) else list(seeds)
    if not values:
        raise ValueError("seeds: need at least one seed")
    for split in SPLITS.values():
        if all(seed in split for seed in values):
            return split
    low, high = min(values), max(values)
    raise ValueError(
        f"seeds {low}–{high} are not all in one split: {TRAIN} for training and validation, "
        f"{EVAL} for evaluation"
    )


def check_seeds(seeds: Iterable[int], split: SeedSplit, what: str) -> None:
    """Raise ValueError naming ``what`` and ``split`` unless every seed lies in it."""
    outside = [seed for seed in seeds if seed not in split]
    if outside:
        low, high = min(outside), max(outside)
        shown = str(low) if low == high else f"{low}–{high}"
        raise ValueError(f"{what}: seed(s) {shown} outside the {split}")


def training_seeds(seed: int, n_envs: int = 1, imitation_episodes: int = 0) -> dict[str, range]:
    """Every episode seed a training run with recipe seed ``seed`` sets explicitly, by use.

    Args:
        seed: The recipe's seed.
        n_envs: Parallel training envs, seeded ``seed + i``.
        imitation_episodes: Episodes of the imitation before PPO (0 without one).
    """
    validation = seed + VALIDATION_SEED_OFFSET
    imitation = seed + IMITATION_SEED_OFFSET
    return {
        "training envs": range(seed, seed + n_envs),
        "validation episodes": range(validation, validation + 1),  # the eval env's first reset
        "imitation episodes": range(imitation, imitation + imitation_episodes),
    }


def check_training_seeds(
    seed: int, n_envs: int = 1, imitation_episodes: int = 0, key: str = "seed"
) -> None:
    """Refuse a training seed that would put any of its episodes outside the train split.

    Raises:
        ValueError: names ``key``, the use (training envs, validation or imitation episodes)
            and the split, e.g. ``seed: 999999 puts the training envs (seeds 999999–1000000)
            in the eval split [1000000, 2147483648)``; a recipe reports it as a
            :class:`~cropnav_gym.config.ConfigError` with the recipe's key, as it does a value
            out of range.
    """
    for use, seeds in training_seeds(seed, n_envs, imitation_episodes).items():
        if not seeds:
            continue
        first, last = seeds[0], seeds[-1]
        if first in TRAIN and last in TRAIN:
            continue
        shown = str(first) if first == last else f"{first}–{last}"
        where = f"the {EVAL}" if last in EVAL else f"no split (seeds end at {EVAL.stop - 1})"
        raise ValueError(
            f"{key}: {seed} puts the {use} (seeds {shown}) in {where}; training seeds must lie "
            f"in the {TRAIN}, with room for the offsets (validation + {VALIDATION_SEED_OFFSET}, "
            f"imitation + {IMITATION_SEED_OFFSET})"
        )


__all__ = [
    "EVAL",
    "IMITATION_SEED_OFFSET",
    "SPLITS",
    "TRAIN",
    "TUNING_SEED_OFFSET",
    "VALIDATION_SEED_OFFSET",
    "SeedSplit",
    "check_seeds",
    "check_training_seeds",
    "split_named",
    "split_of",
    "training_seeds",
]
