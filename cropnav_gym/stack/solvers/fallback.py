"""One solver policy for the stack's NLPs: solvers tried in order, the first acceptable wins.

The MPC (Eq. (3)) and the MHE (Eq. (2)) each solve their problem through a :class:`FallbackNlp`
over a list of attempts. By default the MPC's are its own SQP
(:mod:`~cropnav_gym.stack.control.mpc_sqp`) warm-started, then the same from the reference
inputs with more iterations; the MHE's are its own Newton method
(:mod:`~cropnav_gym.stack.estimation.mhe_newton`), then IPOPT. With ``solver="casadi"`` either
runs casadi's ``sqpmethod`` over ``qrqp`` first, then IPOPT. The policy is the same for all::

    nlp = FallbackNlp("mpc", [Attempt("sqp", sqp_call), Attempt("ipopt", ipopt_call)], valid)
    nlp.args["x0"][:] = guess          # the problem's arguments: the first attempt's buffers
    outcome = nlp.solve()
    if outcome.call is None:           # every attempt failed: the owner's safe result
        ...

An attempt's result is accepted when the solver reports convergence (:attr:`Attempt.converged`,
by default casadi's ``success``), its decision vector is finite and the owner's ``valid``
predicate holds (bounds, limits, dynamics: what the problem itself must satisfy). A solver that
raises (casadi reports its internal errors as ``RuntimeError``) is a failed attempt; any other
exception is a bug and propagates. What to do when every attempt failed stays with the owner
(the MPC replays its previous plan or stops, the MHE predicts), as do the names it reports then.

Adding an attempt (another solver, or a retry from another start) is one more :class:`Attempt`,
with its own call (a :class:`SolverCall`: a BufferedCall of the same casadi Function, say) and a
:attr:`Attempt.prepare` that changes its copy of the arguments; changing what counts as
converged for one solver is its :attr:`Attempt.converged`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np

__all__ = [
    "Attempt",
    "AttemptStats",
    "FallbackNlp",
    "NlpOutcome",
    "SolverCall",
    "all_finite",
    "reported_success",
]


class SolverCall(Protocol):
    """What an attempt runs: a solver reading ``args`` and writing ``res`` in place.

    :class:`~cropnav_gym.stack.solvers.casadi_call.BufferedCall` (a casadi solver),
    :class:`~cropnav_gym.stack.control.mpc_sqp.MpcSqpCall` (the MPC's own) and
    :class:`~cropnav_gym.stack.estimation.mhe_newton.MheNewtonCall` (the MHE's own) are three.
    """

    args: dict[str, np.ndarray]  # the inputs by casadi's names (x0, p, lbx, …): fill in place
    res: dict[str, np.ndarray]  # the outputs (x, f, …), overwritten by each call

    def __call__(self) -> None: ...

    def stats(self) -> dict:
        """The latest call's statistics (at least ``success``)."""
        ...


logger = logging.getLogger(__name__)


@numba.njit(cache=True, nogil=True)
def all_finite(values: np.ndarray) -> bool:
    """Whether every value is finite (``np.isfinite(values).all()`` in one compiled call: it
    runs on every solve)."""
    for value in values.ravel():  # noqa: SIM110 (a plain loop compiles to a tight one)
        if not math.isfinite(value):
            return False
    return True


def reported_success(stats: dict) -> bool:
    """The solver's own verdict on a solve: casadi's ``success`` statistic."""
    return bool(stats.get("success", False))


@dataclass(frozen=True)
class Attempt:
    """One solver of the chain."""

    name: str  # what the owner reports when this attempt's result is used ("sqp", "ipopt")
    call: SolverCall  # its own buffers: no two attempts share one
    # whether the solver's statistics say it converged (e.g. a return status to accept too)
    converged: Callable[[dict], bool] = reported_success
    # changes this attempt's copy of the arguments before it runs (a cold start); None: as given
    prepare: Callable[[dict[str, np.ndarray]], None] | None = None


@dataclass
class AttemptStats:
    """Counts of one attempt since the last :meth:`FallbackNlp.reset_stats`."""

    calls: int = 0  # [-] times it ran
    accepted: int = 0  # [-] its result was used
    raised: int = 0  # [-] the solver raised
    not_converged: int = 0  # [-] the solver said it did not converge
    invalid: int = 0  # [-] converged, but non-finite or rejected by the validity predicate

    @property
    def failures(self) -> int:
        """[-] times it ran and its result was not used."""
        return self.calls - self.accepted


@dataclass(frozen=True)
class NlpOutcome:
    """Which attempt's result a solve accepted, and what it cost."""

    solver: str | None  # the accepted attempt's name; None when every attempt failed
    call: SolverCall | None  # its buffers (``res["x"]``, ``res["lam_g"]`` …); None likewise
    solve_time: float  # [s] wall time of every attempt of this solve
    failed: tuple[str, ...]  # names of the attempts that ran and failed, in order


class FallbackNlp:
    """Solvers of one NLP tried in order until one's result is acceptable.

    Args:
        name: The problem's name, for the log.
        attempts: The solvers in the order they are tried (at least one).
        valid: The owner's check of a converged, finite result (given the attempt's buffers:
            ``call.res`` and the arguments it ran with, ``call.args``).
    """

    def __init__(
        self, name: str, attempts: Sequence[Attempt], valid: Callable[[SolverCall], bool]
    ) -> None:
        if not attempts:
            raise ValueError(f"{name}: needs at least one attempt")
        names = [attempt.name for attempt in attempts]
        if len(set(names)) != len(names):
            raise ValueError(f"{name}: attempt names must be unique, got {names}")
        calls = [id(attempt.call) for attempt in attempts]
        if len(set(calls)) != len(calls):
            raise ValueError(f"{name}: every attempt needs its own call (buffers)")
        self.name = name
        self.attempts = tuple(attempts)
        self.valid = valid
        #: The problem's arguments (x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0), which the owner
        #: fills before :meth:`solve`: the first attempt's own buffers, so the primary runs
        #: without a copy; each later attempt starts from a copy of them.
        self.args = self.attempts[0].call.args
        self.stats = {attempt.name: AttemptStats() for attempt in self.attempts}

    def reset_stats(self) -> None:
        """Zero every attempt's counts."""
        self.stats = {attempt.name: AttemptStats() for attempt in self.attempts}

    def solve(self) -> NlpOutcome:
        """Run the attempts in order from :attr:`args`; the first acceptable result wins."""
        began = time.perf_counter()
        failed: list[str] = []
        for attempt in self.attempts:
            call = attempt.call
            if call.args is not self.args:
                for key, value in self.args.items():
                    call.args[key][:] = value
            if attempt.prepare is not None:
                attempt.prepare(call.args)
            if self._run(attempt):
                return NlpOutcome(attempt.name, call, time.perf_counter() - began, tuple(failed))
            failed.append(attempt.name)
        return NlpOutcome(None, None, time.perf_counter() - began, tuple(failed))

    def _run(self, attempt: Attempt) -> bool:
        """One attempt, counted; whether its result is acceptable."""
        stats = self.stats[attempt.name]
        stats.calls += 1
        call = attempt.call
        try:
            call()
            converged = attempt.converged(call.stats())
        except RuntimeError as err:  # casadi raises on internal errors: a failed solve
            logger.debug("%s %s raised: %s", self.name, attempt.name, err)
            stats.raised += 1
            return False
        if not converged:
            stats.not_converged += 1
            return False
        if not (all_finite(call.res["x"]) and self.valid(call)):
            stats.invalid += 1
            return False
        stats.accepted += 1
        return True
