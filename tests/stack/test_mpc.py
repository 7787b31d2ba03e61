"""The unified MPC (Eq. (3)): lane tracking, a headland turn, its limits and its fallbacks."""

import math

import numpy as np
import pytest

from cropnav_gym.stack.control.mpc import Mpc, MpcConfig
from cropnav_gym.stack.model import Horizon, KinodynamicModel, SkidSteer
from cropnav_gym.stack.reference import ReferenceConfig, WaypointPath

MU, NU, L = 0.95, 0.85, 0.27
SKID = SkidSteer(track_width=L)
V_MAX = 1.2  # [m/s]
HORIZON = MpcConfig().prediction
SHORT = Horizon(10, 0.1)


def controller(config: MpcConfig | None = None) -> Mpc:
    return Mpc(config, skid=SKID, wheel_speed_max=V_MAX)


LANE_AND_TURN = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 0.76], [0.0, 0.76]])


def drive(mpc: Mpc, path: WaypointPath, x: np.ndarray, steps: int, mu_hat=MU, nu_hat=NU):
    """Closed loop on the true model of Eq. (1) with the robot's real μ, ν."""
    trace, wheels, solvers = [x.copy()], [], []
    for _ in range(steps):
        ref = path.reference(tuple(x))
        sol = mpc.solve(x, ref.states, ref.inputs, mu_hat, nu_hat)
        left, right = sol.wheels
        command = np.array([(left + right) / 2.0, (right - left) / L])
        x = KinodynamicModel.step(x, command, MU, NU, 0.1)
        trace.append(x.copy())
        wheels.append(sol.wheels)
        solvers.append(sol.solver)
    return np.array(trace), np.array(wheels), solvers


@pytest.fixture(scope="module")
def mpc() -> Mpc:
    return controller()


def test_tracks_a_lane_from_an_offset(mpc):
    mpc.reset()
    path = WaypointPath(LANE_AND_TURN, HORIZON)
    trace, wheels, solvers = drive(mpc, path, np.array([0.0, 0.15, 0.1]), 150)
    settled = trace[60:]  # after 6 s, 3.6 m
    assert np.abs(settled[:, 1]).max() < 0.01  # on the lane centre within 1 cm
    assert np.abs(settled[:, 2]).max() < math.radians(1.0)
    assert np.mean(np.diff(settled[:, 0])) == pytest.approx(0.06, rel=0.02)  # 0.6 m/s
    assert np.abs(wheels).max() <= 1.2 + 1e-9
    assert solvers.count("condensed") >= 0.95 * len(solvers)


def test_headland_turn_into_the_next_lane(mpc):
    mpc.reset()
    path = WaypointPath(LANE_AND_TURN, HORIZON)
    path.progress = 16.0
    trace, wheels, _ = drive(mpc, path, np.array([16.0, 0.0, 0.0]), 250)
    # from the end of one lane into the next, 0.76 m over, facing back
    assert trace[-1, 0] < 14.0
    assert abs(trace[-1, 1] - 0.76) < 0.02
    assert abs(math.remainder(trace[-1, 2] - math.pi, 2 * math.pi)) < math.radians(2.0)
    # it never leaves the headland corridor (x ≤ 20.3) or swings wide of the lanes
    assert trace[:, 0].max() < 20.3
    assert trace[:, 1].min() > -0.1 and trace[:, 1].max() < 0.9
    assert np.abs(wheels).max() <= 1.2 + 1e-9


def test_wheel_limits_hold_with_a_low_mu_estimate(mpc):
    mpc.reset()
    path = WaypointPath(LANE_AND_TURN, HORIZON)
    # μ̂ = 0.5: v/μ̂ doubles the wheel commands, which must still stay within ±v_max
    _, wheels, _ = drive(mpc, path, np.array([0.0, 0.3, 0.4]), 60, mu_hat=0.5)
    assert np.abs(wheels).max() <= 1.2 + 1e-9
    assert np.abs(wheels).max() > 1.1  # the limit is what binds


def test_non_finite_input_gives_a_safe_command(mpc):
    mpc.reset()
    path = WaypointPath(LANE_AND_TURN, HORIZON)
    ref = path.reference((0.0, 0.0, 0.0))
    sol = mpc.solve(np.array([np.nan, 0.0, 0.0]), ref.states, ref.inputs, MU, NU)
    assert sol.solver == "stop" and sol.wheels == (0.0, 0.0)
    good = mpc.solve(np.zeros(3), ref.states, ref.inputs, MU, NU)
    assert good.solver == "condensed"
    # after a good plan, a bad input replays the plan's next input
    again = mpc.solve(np.array([0.0, np.inf, 0.0]), ref.states, ref.inputs, MU, NU)
    assert again.solver == "previous" and np.all(np.isfinite(again.wheels))


def test_the_replayed_plan_keeps_the_mu_it_was_made_for(mpc):
    mpc.reset()
    path = WaypointPath(LANE_AND_TURN, HORIZON)
    ref = path.reference((0.0, 0.0, 0.0))
    good = mpc.solve(np.zeros(3), ref.states, ref.inputs, 0.6, NU)
    again = mpc.solve(np.array([0.0, np.nan, 0.0]), ref.states, ref.inputs, 0.6, NU)
    assert again.solver == "previous"
    # the plan's body speed v needs wheels v/μ̂ ∓ Lω/2 under the same μ̂ = 0.6, not the floor's
    left, right = again.wheels
    track = mpc.skid.track_width
    assert 0.5 * (left + right) == pytest.approx(again.v / 0.6, abs=1e-9)
    assert right - left == pytest.approx(track * again.omega, abs=1e-9)
    assert good.v > 0.0


def test_casadi_primary_failure_falls_back_to_ipopt(monkeypatch):
    mpc = controller(MpcConfig(horizon=10, solver="casadi"))
    path = WaypointPath(LANE_AND_TURN, SHORT)
    ref = path.reference((0.0, 0.1, 0.0))

    def failing() -> None:
        raise RuntimeError("qrqp: simulated failure")

    sqp = mpc.nlp.attempts[0]
    assert sqp.name == "sqp"
    monkeypatch.setattr(sqp.call, "_evaluate", failing)  # white-box: casadi's call crashes
    sol = mpc.solve(np.array([0.0, 0.1, 0.0]), ref.states, ref.inputs, MU, NU)
    assert sol.solver == "ipopt"
    assert sol.wheels[0] > 0.0 and abs(sol.wheels[0]) <= 1.2
    assert mpc.failures == 1 and mpc.nlp.stats["sqp"].raised == 1
    assert mpc.nlp.stats["ipopt"].accepted == 1
    mpc.reset()
    assert mpc.failures == 0


def test_a_condensed_solve_past_its_cap_is_retried_from_the_reference():
    mpc = controller(MpcConfig(horizon=10))
    path = WaypointPath(LANE_AND_TURN, SHORT)
    x = np.array([0.0, 0.1, 0.0])
    ref = path.reference(tuple(x))
    warm, cold = mpc.nlp.attempts
    assert (warm.name, cold.name) == ("condensed", "condensed-cold")
    warm.call.settings[4] = 0.0  # no iteration: the guess (the reference) is not the optimum
    sol = mpc.solve(x, ref.states, ref.inputs, MU, NU)
    assert sol.solver == "condensed-cold"
    assert warm.call.stats()["return_status"] == "max_iter"
    assert mpc.failures == 1 and mpc.nlp.stats["condensed-cold"].accepted == 1
    # the same answer a good primary gives
    good = controller(MpcConfig(horizon=10)).solve(x, ref.states, ref.inputs, MU, NU)
    assert (sol.v, sol.omega) == pytest.approx((good.v, good.omega), abs=1e-6)


def test_the_two_solvers_give_the_same_command():
    path = WaypointPath(LANE_AND_TURN, HORIZON)
    condensed, casadi = controller(), controller(MpcConfig(solver="casadi"))
    for x in ([0.0, 0.15, 0.1], [5.0, -0.2, -0.3], [18.5, 0.1, 0.8]):
        ref = path.reference(tuple(x))
        a = condensed.solve(np.array(x), ref.states, ref.inputs, MU, NU)
        b = casadi.solve(np.array(x), ref.states, ref.inputs, MU, NU)
        assert (a.solver, b.solver) == ("condensed", "sqp")
        assert (a.v, a.omega) == pytest.approx((b.v, b.omega), abs=1e-5)
        np.testing.assert_allclose(a.states, b.states, atol=1e-5)


def test_reference_of_the_wrong_horizon_is_refused(mpc):
    ref = WaypointPath(LANE_AND_TURN, Horizon(5, 0.1)).reference((0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="horizon"):
        mpc.solve(np.zeros(3), ref.states, ref.inputs, MU, NU)


@pytest.mark.parametrize(
    ("key", "value"),
    [("horizon", 0), ("r", (0.0, 1.0)), ("dt", 5.0), ("solver", "osqp"), ("tol", 0.0)],
)
def test_config_errors_name_the_field(key, value):
    with pytest.raises(ValueError, match=key):
        MpcConfig(**{key: value})


@pytest.mark.parametrize("solver", ["condensed", "casadi"])
def test_the_solvers_iteration_caps_are_applied(solver):
    # the headland turn from 2 m off at a reference speed that puts the wheel limits among
    # the active constraints: capped hard enough, every attempt fails and the controller stops
    path = WaypointPath(LANE_AND_TURN, SHORT, ReferenceConfig(speed=2.0))
    x = np.array([10.0, 2.0, 1.5])
    ref = path.reference(tuple(x))

    def solve(**caps) -> str:
        config = MpcConfig(horizon=10, mu_floor=0.3, solver=solver, **caps)
        return controller(config).solve(x, ref.states, ref.inputs, 0.3, NU).solver

    if solver == "casadi":
        # a QP that may take two active-set iterations: the SQP fails and IPOPT takes over
        assert solve() == "sqp"
        assert solve(qp_max_iter=2) == "ipopt"
        assert solve(qp_max_iter=2, ipopt_max_iter=1) == "stop"
    else:
        # it takes 10 SQP iterations from the reference (9 steps, most of them Gauss-Newton's,
        # the exact Hessian indefinite so far off, and one that finds nothing left to gain):
        # past the primary's 8, within the retry's 32
        assert solve() == "condensed-cold"
        assert solve(max_iter=10) == "condensed"
        assert solve(max_iter=2) == "stop"  # 2, then 8 from the reference
        assert solve(qp_max_iter=2) == "stop"


def test_the_mu_and_nu_floors_are_the_mpcs_alone(mpc):
    # one floor each (mpc.mu_floor 0.5, mpc.nu_floor 0.3): a μ̂ below it plans as the floor
    mpc.reset()
    ref = WaypointPath(LANE_AND_TURN, HORIZON).reference((0.0, 0.3, 0.4))
    low = mpc.solve(np.array([0.0, 0.3, 0.4]), ref.states, ref.inputs, 0.05, 0.1)
    mpc.reset()
    floor = mpc.solve(np.array([0.0, 0.3, 0.4]), ref.states, ref.inputs, 0.5, 0.3)
    assert (low.v, low.omega, low.wheels) == (floor.v, floor.omega, floor.wheels)
    assert mpc.config.mu_floor == 0.5 and mpc.config.nu_floor == 0.3


def test_the_robot_facts_come_from_the_caller():
    wide = Mpc(MpcConfig(horizon=10), skid=SkidSteer(track_width=0.5), wheel_speed_max=0.8)
    ref = WaypointPath(LANE_AND_TURN, SHORT).reference((0.0, 0.3, 0.4))
    sol = wide.solve(np.array([0.0, 0.3, 0.4]), ref.states, ref.inputs, MU, NU)
    assert max(abs(w) for w in sol.wheels) <= 0.8 + 1e-9
    left, right = sol.wheels
    assert right - left == pytest.approx(0.5 * sol.omega, abs=1e-9)
    with pytest.raises(ValueError, match="wheel_speed_max"):
        Mpc(skid=SKID, wheel_speed_max=0.0)
