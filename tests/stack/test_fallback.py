"""The stack's one solver policy: attempts in order, the first acceptable result wins."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from cropnav_gym.stack.solvers.casadi_call import BufferedCall
from cropnav_gym.stack.solvers.fallback import Attempt, FallbackNlp, reported_success

QUIET = {"print_time": False, "error_on_fail": False}


def problem() -> dict:
    """min (x₀ − p₀)² + (x₁ − p₁)⁴ s.t. x₀ + x₁ ≤ 10: the minimiser is p when p allows."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    return {"x": x, "p": p, "f": (x[0] - p[0]) ** 2 + (x[1] - p[1]) ** 4, "g": x[0] + x[1]}


def sqp(max_iter: int = 50) -> BufferedCall:
    options = {
        **QUIET,
        "qpsol": "qrqp",
        "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "max_iter": max_iter,
    }
    return BufferedCall(ca.nlpsol("test_sqp", "sqpmethod", problem(), options))


def ipopt() -> BufferedCall:
    options = {**QUIET, "ipopt": {"print_level": 0, "sb": "yes"}}
    return BufferedCall(ca.nlpsol("test_ipopt", "ipopt", problem(), options))


def anything(call: BufferedCall) -> bool:
    return True


def chain(*attempts: Attempt, valid=anything) -> FallbackNlp:
    nlp = FallbackNlp("test", attempts, valid)
    nlp.args["p"][:] = (1.0, 2.0)
    nlp.args["x0"][:] = (0.0, 0.0)
    nlp.args["lbx"][:] = -np.inf
    nlp.args["ubx"][:] = np.inf
    nlp.args["lbg"][:] = -np.inf
    nlp.args["ubg"][:] = 10.0
    return nlp


class Recorded:
    """A solver call that notes its attempt's name in ``order`` when it runs, and raises
    ``error`` in place of solving when given one (a solver that crashes inside)."""

    def __init__(self, call: BufferedCall, name: str, order: list[str], error=None) -> None:
        self.call, self.name, self.order, self.error = call, name, order, error
        self.args, self.res = call.args, call.res

    def __call__(self) -> None:
        self.order.append(self.name)
        if self.error is not None:
            raise self.error
        self.call()

    def stats(self) -> dict:
        return self.call.stats()


def recorded(attempts: list[Attempt], order: list[str], raises=None) -> list[Attempt]:
    """``attempts`` whose calls record the order they run in; those named in ``raises`` raise
    instead."""
    raises = raises or {}
    return [
        dataclasses.replace(
            attempt, call=Recorded(attempt.call, attempt.name, order, raises.get(attempt.name))
        )
        for attempt in attempts
    ]


def test_the_first_acceptable_attempt_wins_and_the_rest_do_not_run():
    order: list[str] = []
    attempts = recorded([Attempt("sqp", sqp()), Attempt("ipopt", ipopt())], order)
    nlp = chain(*attempts)
    outcome = nlp.solve()
    assert order == ["sqp"]
    assert outcome.solver == "sqp" and outcome.call is attempts[0].call and outcome.failed == ()
    assert outcome.call.res["x"] == pytest.approx([1.0, 2.0], abs=1e-2)
    assert outcome.solve_time > 0.0
    assert (nlp.stats["sqp"].calls, nlp.stats["sqp"].accepted) == (1, 1)
    assert nlp.stats["ipopt"].calls == 0


def test_a_result_the_predicate_rejects_goes_to_the_next_attempt_in_order():
    order: list[str] = []
    attempts = recorded([Attempt("a", ipopt()), Attempt("b", sqp()), Attempt("c", ipopt())], order)
    nlp = chain(*attempts, valid=lambda call: call is attempts[2].call)
    outcome = nlp.solve()
    assert order == ["a", "b", "c"]
    assert outcome.solver == "c" and outcome.failed == ("a", "b")
    assert nlp.stats["a"].invalid == 1 and nlp.stats["b"].invalid == 1
    assert nlp.stats["c"].accepted == 1 and nlp.stats["a"].failures == 1


def test_a_solver_that_raises_is_a_failed_attempt():
    order: list[str] = []
    attempts = recorded(
        [Attempt("sqp", sqp()), Attempt("ipopt", ipopt())],
        order,
        raises={"sqp": RuntimeError("qrqp crashed")},
    )
    nlp = chain(*attempts)
    outcome = nlp.solve()
    assert order == ["sqp", "ipopt"] and outcome.solver == "ipopt"
    assert nlp.stats["sqp"].raised == 1 and nlp.stats["sqp"].failures == 1
    assert outcome.call.res["x"] == pytest.approx([1.0, 2.0], abs=1e-2)


def test_an_exception_that_is_not_casadis_is_a_bug_and_propagates():
    attempts = [Attempt("sqp", sqp()), Attempt("ipopt", ipopt())]
    nlp = chain(*recorded(attempts, [], raises={"sqp": TypeError("wrong buffer")}))
    with pytest.raises(TypeError, match="wrong buffer"):
        nlp.solve()


def test_when_every_attempt_fails_the_owner_gets_no_result():
    nlp = chain(
        Attempt("sqp", sqp(), converged=lambda stats: False),
        Attempt("ipopt", ipopt()),
        valid=lambda call: False,
    )
    outcome = nlp.solve()
    assert outcome.solver is None and outcome.call is None
    assert outcome.failed == ("sqp", "ipopt")
    assert nlp.stats["sqp"].not_converged == 1 and nlp.stats["ipopt"].invalid == 1
    nlp.solve()
    assert [nlp.stats[name].failures for name in ("sqp", "ipopt")] == [2, 2]
    nlp.reset_stats()
    assert nlp.stats["sqp"].calls == 0 and nlp.stats["ipopt"].failures == 0


def test_a_non_finite_result_is_rejected_before_the_predicate_sees_it():
    seen = []
    nlp = chain(Attempt("sqp", sqp()), valid=lambda call: seen.append(call) or True)
    nlp.args["p"][0] = np.nan  # nothing finite comes out of a NaN parameter
    outcome = nlp.solve()
    assert outcome.solver is None and seen == []
    assert nlp.stats["sqp"].failures == 1


def test_the_acceptance_rule_is_the_attempts_own():
    """One SQP iteration cannot reach the quartic's minimum: casadi reports no success, which
    a rule that accepts the iteration cap takes anyway."""
    strict = chain(Attempt("sqp", sqp(max_iter=1)))
    assert strict.solve().solver is None
    capped = {"Maximum_Iterations_Exceeded"}

    def lenient(stats: dict) -> bool:
        return reported_success(stats) or stats.get("return_status") in capped

    assert chain(Attempt("sqp", sqp(max_iter=1), converged=lenient)).solve().solver == "sqp"


def test_later_attempts_start_from_a_copy_that_prepare_may_change():
    first, cold = sqp(), sqp()
    starts = []

    def cold_start(args: dict[str, np.ndarray]) -> None:
        args["x0"][:] = (5.0, 5.0)

    nlp = chain(
        Attempt("sqp", first, converged=lambda stats: False),
        Attempt("sqp-cold", cold, prepare=lambda args: (cold_start(args), starts.append(1))),
    )
    nlp.args["p"][:] = (3.0, -1.0)
    outcome = nlp.solve()
    assert outcome.solver == "sqp-cold" and starts == [1]
    assert cold.args["p"] == pytest.approx([3.0, -1.0])  # copied from the problem's arguments
    assert cold.args["x0"] == pytest.approx([5.0, 5.0])
    assert nlp.args["x0"] == pytest.approx([0.0, 0.0])  # the problem's own are untouched
    assert nlp.args is first.args


def test_the_chain_is_checked_when_built():
    call = sqp()
    with pytest.raises(ValueError, match="at least one"):
        FallbackNlp("test", [], anything)
    with pytest.raises(ValueError, match="unique"):
        FallbackNlp("test", [Attempt("sqp", call), Attempt("sqp", sqp())], anything)
    with pytest.raises(ValueError, match="own call"):
        FallbackNlp("test", [Attempt("sqp", call), Attempt("again", call)], anything)
