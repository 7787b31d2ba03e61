"""The argument types and the options that several commands share.

An argument type checks what argparse reads; the message of its
:class:`argparse.ArgumentTypeError` becomes the parser's one-line error (exit code 2). The
integer types (``positive_int``, ``non_negative_int``) are :mod:`cropnav_gym.errors`'s, which
the library's own parsers use too.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

from cropnav_gym.envs.registration import RL_ENV_IDS
from cropnav_gym.errors import integer
from cropnav_gym.experiments.drivers import DRIVERS
from cropnav_gym.seeds import EVAL


def accepted_env_id(command: str, accepted: Sequence[str]) -> Callable[[str], str]:
    """An argparse type: ``text`` if it is one of ``accepted``, else a message that says which
    ids ``command`` accepts and, for a registered id it cannot run, why."""

    def check(text: str) -> str:
        if text in accepted:
            return text
        listed = ", ".join(accepted)
        if text in RL_ENV_IDS:
            raise argparse.ArgumentTypeError(
                f"{text} is a learning task: its observations and actions are a learned "
                f"agent's, which the drivers ({', '.join(DRIVERS)}) cannot drive; {command} "
                f"accepts {listed}; train an agent on it with 'cropnav train ppo --env-id "
                f"{text}' and compare it with 'cropnav experiment learned'"
            )
        raise argparse.ArgumentTypeError(f"unknown env id {text!r}; {command} accepts {listed}")

    check.__name__ = "env id"  # argparse names the type in some of its messages
    return check


def out_path(text: str) -> str:
    """An argparse type: a non-empty output path (its meaning is
    :func:`cropnav_gym.cli.output.output_base`'s)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a file or folder path, got an empty one")
    return text


def folder_path(text: str) -> str:
    """An argparse type: a non-empty folder path."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a folder path, got an empty one")
    return text


def seed(text: str) -> int:
    """An argparse type: a seed Gymnasium's ``reset`` takes, 0 to 2**32 - 1."""
    value = integer(text)
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**32 - 1], got {text}")
    return value


def add_seed_argument(parser: argparse.ArgumentParser) -> None:
    """``--seed``: one episode's seed, by default the first of the evaluation split."""
    parser.add_argument(
        "--seed",
        type=seed,
        default=EVAL.start,
        help=f"episode seed (default: {EVAL.start}, the first of the evaluation split)",
    )


def add_agent_argument(parser: argparse.ArgumentParser, what: str = "the stack") -> None:
    """``--agent``: a stack config YAML for ``what``."""
    parser.add_argument(
        "--agent",
        default=None,
        metavar="PATH",
        help=f"a stack config YAML for {what}: a sparse override of the defaults, e.g. a "
        "copy of agents/cropnav.yaml with a value changed (default: the defaults)",
    )
