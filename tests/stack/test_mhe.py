"""The MHE of Eq. (2): parameter recovery on synthetic data, in the simulator, and robustness.

Tolerances (stated here, checked below):

- Synthetic data from Eq. (1) itself (RTK-like 2 cm GNSS, 1° compass, 5 Hz, turns), after 10 s:
  |μ̂ − μ| < 0.05, |ν̂ − ν| < 0.1, |Δθ̂ − Δθ| < 2°, position within 5 cm — also with the compass
  offset and the heading crossing the ±π seam.
- Simulator, open headland (4–9 s into ``CropNav-Serpentine-v0``, RTK): |Δθ̂ − Δθ| < 2°,
  |μ̂ − μ| < 0.06 against the true μ averaged over the 2 s window. Through the first headland
  turn (≈ 170 s, while the commanded |ω| averages > 0.5 rad/s over the window): |ν̂ − ν| median
  < 0.05 and max < 0.15, |μ̂ − μ| median < 0.05 and max < 0.12, |Δθ̂ − Δθ| < 2°. (Measured over
  seeds 0–5: headland Δθ error ≤ 1.1°, μ ≤ 0.04; turn ν median ≤ 0.016, max ≤ 0.11.)
- Simulator, robot pushed into a row (1.5 m into the first lane, RTK/float): μ̂ > 0.8 while
  driving, μ̂ < 0.2 within 2 s of the robot stopping against the stalks (measured: 1.1–1.4 s
  for seeds 0–2, 1.1–1.7 s over seeds 0–5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import cropnav_gym  # noqa: F401  (registers the env ids)
from cropnav_gym.oracle import OraclePursuit
from cropnav_gym.stack.estimation import Mhe, MheConfig, MheEstimate
from cropnav_gym.stack.estimation import mhe_newton as newton_kernel
from cropnav_gym.stack.estimation.mhe import SOLVERS
from cropnav_gym.stack.model import KinodynamicModel, SkidSteer, wrap_angle

GNSS_PERIOD = 0.2  # [s] 5 Hz
WHEEL_MAX = 1.2  # [m/s] the env's action scale
SKID = SkidSteer(track_width=0.27)


@dataclass
class Epoch:
    gnss: np.ndarray | None
    std: float
    compass: float
    u: tuple[float, float]  # mean command over the interval before this epoch
    truth: np.ndarray


def synthetic_drive(
    mu: float, nu: float, offset: float, duration: float, seed: int = 0, theta0: float = 2.5
) -> list[Epoch]:
    """Epochs of Eq. (1) itself: commands constant over each GNSS interval, noisy fixes."""
    rng = np.random.default_rng(seed)
    x = np.array([10.0, -4.0, theta0])
    epochs = []
    for k in range(round(duration / GNSS_PERIOD) + 1):
        t = k * GNSS_PERIOD
        u = (0.6 + 0.2 * math.sin(0.3 * t), 0.5 + 0.9 * math.sin(0.7 * t)) if k else (0.0, 0.0)
        if k:
            x = KinodynamicModel.step(x, u, mu, nu, GNSS_PERIOD)
        gnss = x[:2] + 0.02 * rng.standard_normal(2)
        compass = wrap_angle(float(x[2] - offset + math.radians(1.0) * rng.standard_normal()))
        epochs.append(Epoch(gnss, 0.02, compass, u, x.copy()))
    return epochs


def run(mhe: Mhe, epochs: list[Epoch]) -> list[MheEstimate]:
    return [
        mhe.update(
            e.gnss, e.std, e.compass, e.u, GNSS_PERIOD, gnss_fix=3 if e.gnss is not None else 0
        )
        for e in epochs
    ]


def angle_error(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


def check_bounds(estimate: MheEstimate) -> None:
    assert np.all(np.isfinite(estimate.state))
    assert 0.0 <= estimate.mu <= 1.0
    assert 0.0 <= estimate.nu <= 1.0
    assert -math.pi <= estimate.heading_offset < math.pi
    assert -math.pi <= estimate.state[2] < math.pi


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("offset_deg", [12.0, 175.0, -179.5])
def test_recovers_parameters_from_synthetic_data(offset_deg: float, solver: str) -> None:
    mu, nu, offset = 0.8, 0.6, math.radians(offset_deg)
    epochs = synthetic_drive(mu, nu, offset, duration=15.0)
    wrapped = np.array([wrap_angle(float(e.truth[2])) for e in epochs])
    assert np.any(np.abs(np.diff(wrapped)) > math.pi)  # the heading crosses the ±π seam
    mhe = Mhe(MheConfig(offset_init=0.0, init_offset_std=math.pi, solver=solver))
    primary = mhe.nlp.attempts[0].name
    estimates = run(mhe, epochs)
    assert all(e.success for e in estimates)
    # the one solve that jumps to the course-over-ground basin may need the IPOPT fallback
    assert sum(e.solver != primary for e in estimates) <= 1
    for estimate, epoch in list(zip(estimates, epochs, strict=True))[50:]:  # after 10 s
        check_bounds(estimate)
        assert abs(estimate.mu - mu) < 0.05
        assert abs(estimate.nu - nu) < 0.1
        assert math.degrees(angle_error(estimate.heading_offset, offset)) < 2.0
        assert np.hypot(*(estimate.state[:2] - epoch.truth[:2])) < 0.05
        assert math.degrees(angle_error(estimate.state[2], epoch.truth[2])) < 2.0


def test_single_and_multiple_shooting_give_the_same_estimates() -> None:
    epochs = synthetic_drive(0.9, 0.7, 0.2, duration=6.0, seed=4)
    single = run(Mhe(MheConfig(transcription="single")), epochs)
    multiple = run(Mhe(MheConfig(transcription="multiple", solver="casadi")), epochs)
    for a, b in zip(single, multiple, strict=True):
        assert a.state == pytest.approx(b.state, abs=1e-4)
        assert (a.mu, a.nu, a.heading_offset) == pytest.approx(
            (b.mu, b.nu, b.heading_offset), abs=1e-4
        )


@pytest.mark.parametrize(
    ("mu", "nu", "offset", "seed"), [(0.8, 0.6, 0.2, 0), (0.9, 0.7, 3.0, 1), (0.0, 0.7, 0.3, 2)]
)
def test_condensed_solver_finds_the_minimiser_casadi_converges_to(
    mu: float, nu: float, offset: float, seed: int
) -> None:
    """Every window the condensed solver solves, casadi's exact-Hessian SQP solves too, from
    the same arguments and to a tight tolerance: the same minimiser to 2e-5, a cost no higher
    (beyond rounding), and the condensed solver accepted on every window (no fallback), also
    on a stuck robot (μ = 0 on its bound) and a compass off by 172° (large residuals while the
    window fills: the exact Hessian's case, where Gauss–Newton alone needed the fallback)."""
    mhe = Mhe(MheConfig(offset_init=0.0, init_offset_std=math.pi))
    reference = Mhe(MheConfig(solver="casadi", sqp_tol=1e-10, sqp_max_iter=100))
    condensed, sqp = mhe.nlp.attempts[0].call, reference.nlp.attempts[0].call
    compared = 0
    for epoch in synthetic_drive(mu, nu, offset, duration=12.0, seed=seed):
        estimate = mhe.update(epoch.gnss, epoch.std, epoch.compass, epoch.u, GNSS_PERIOD)
        assert estimate.solver == "condensed"
        for key in ("x0", "p", "lbx", "ubx"):
            sqp.args[key][:] = condensed.args[key]
        sqp()
        if not sqp.stats()["success"]:
            continue  # the tight reference did not converge on this window
        assert condensed.res["x"] == pytest.approx(sqp.res["x"], abs=2e-5)
        assert condensed.res["f"][0] <= sqp.res["f"][0] * (1.0 + 1e-9) + 1e-15
        compared += 1
    assert compared >= 55  # of 61 windows


def test_window_fills_from_the_first_fix() -> None:
    epochs = synthetic_drive(0.9, 0.7, 0.3, duration=3.0)
    mhe = Mhe(MheConfig(horizon=10))
    first = mhe.update(epochs[0].gnss, 0.02, epochs[0].compass, (0.0, 0.0), math.nan)
    # first fix + compass with the prior offset: the only information there is
    assert first.state[:2] == pytest.approx(epochs[0].gnss, abs=1e-6)
    assert first.state[2] == pytest.approx(epochs[0].compass, abs=1e-6)
    assert first.epochs == 1 and first.window.shape == (1, 3)
    counts = [e.epochs for e in run(mhe, epochs[1:])]
    assert counts == [min(k + 2, 11) for k in range(len(epochs) - 1)]


def test_no_estimate_before_the_first_fix_and_known_initial_pose() -> None:
    mhe = Mhe()
    estimate = mhe.update(None, 0.02, 0.1, (0.5, 0.0), 0.2, gnss_fix=0)
    assert not estimate.success and estimate.solver == "none" and not mhe.initialised
    mhe.reset(x0=(1.0, 2.0, 4.0))
    assert mhe.initialised
    estimate = mhe.update(None, 0.02, None, (0.0, 0.0), 0.2, gnss_fix=0)
    assert estimate.success
    assert estimate.state == pytest.approx([1.0, 2.0, 4.0 - 2 * math.pi], abs=1e-6)


def test_gnss_dropouts_keep_the_epoch_grid() -> None:
    mu, nu, offset = 0.85, 0.65, -0.3
    epochs = synthetic_drive(mu, nu, offset, duration=16.0, seed=2)
    for epoch in epochs[55:62]:  # 1.4 s without fixes: the MHE predicts through Eq. (1)
        epoch.gnss = None
    estimates = run(Mhe(), epochs)
    assert all(e.success for e in estimates)
    for estimate, epoch in list(zip(estimates, epochs, strict=True))[55:]:
        assert np.hypot(*(estimate.state[:2] - epoch.truth[:2])) < 0.1
        assert abs(estimate.mu - mu) < 0.05
        assert math.degrees(angle_error(estimate.heading_offset, offset)) < 2.0


def test_invalid_measurements_are_dropped_and_never_raise() -> None:
    epochs = synthetic_drive(0.9, 0.7, 0.1, duration=8.0, seed=5)
    mhe = Mhe()
    rng = np.random.default_rng(0)
    garbage = [np.nan, np.inf, -np.inf]
    for k, epoch in enumerate(epochs):
        gnss, std, compass = epoch.gnss, epoch.std, epoch.compass
        if k > 3 and rng.random() < 0.3:
            gnss = np.array([rng.choice(garbage), 1.0])
        if k > 3 and rng.random() < 0.3:
            compass = rng.choice(garbage)
        if k > 3 and rng.random() < 0.2:
            std = np.nan
        estimate = mhe.update(gnss, std, compass, epoch.u, GNSS_PERIOD, gnss_fix=3)
        check_bounds(estimate)
        assert estimate.success
    assert np.hypot(*(estimate.state[:2] - epochs[-1].truth[:2])) < 0.1


def test_bad_inputs_raise_value_errors_naming_them() -> None:
    mhe = Mhe()
    mhe.update((0.0, 0.0), 0.02, 0.0, (0.0, 0.0), 0.2)
    with pytest.raises(ValueError, match="dt"):
        mhe.update((0.0, 0.0), 0.02, 0.0, (0.5, 0.0), 0.0)
    with pytest.raises(ValueError, match="u_mean"):
        mhe.update((0.0, 0.0), 0.02, 0.0, (math.nan, 0.0), 0.2)
    with pytest.raises(ValueError, match="x0"):
        mhe.reset(x0=(0.0, math.inf, 0.0))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("horizon", 0),
        ("horizon", 2.5),
        ("transcription", "collocation"),
        ("transcription", "multiple"),  # with the condensed solver (single shooting only)
        ("solver", "ipopt"),
        ("condensed_tol", 0.0),
        ("mu_init", 1.5),
        ("offset_init", math.pi),
        ("arrival_mu_std", 0.0),
        ("compass_std", -1.0),
        ("gnss_std_min", math.nan),
        ("sqp_max_iter", 0),
    ],
)
def test_config_errors_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        MheConfig(**{field: value})


@pytest.mark.parametrize("solver", SOLVERS)
def test_primary_failure_falls_back_to_ipopt(solver: str) -> None:
    """One iteration with a tiny tolerance cannot converge: the primary reports failure."""
    epochs = synthetic_drive(0.8, 0.6, 0.2, duration=12.0, seed=1)
    reference = run(Mhe(MheConfig(solver=solver)), epochs)
    caps = {"sqp_max_iter": 1, "sqp_tol": 1e-12, "condensed_tol": 1e-14}
    forced = run(Mhe(MheConfig(solver=solver, **caps)), epochs)
    used = {e.solver for e in forced}
    assert "ipopt" in used
    for a, b in zip(forced, reference, strict=True):
        assert a.success
        check_bounds(a)
        assert a.state == pytest.approx(b.state, abs=1e-3)
        assert a.mu == pytest.approx(b.mu, abs=1e-3)


@pytest.mark.parametrize("solver", SOLVERS)
def test_both_solvers_failing_gives_the_prediction_and_recovers(monkeypatch, solver: str) -> None:
    epochs = synthetic_drive(0.8, 0.6, 0.2, duration=14.0, seed=3)
    mhe = Mhe(MheConfig(solver=solver))
    primary = mhe.nlp.attempts[0].name
    estimates = run(mhe, epochs[:40])
    previous = estimates[-1]

    def broken(*args: object) -> None:
        raise RuntimeError("solver crashed")

    # white-box fault injection: casadi's evaluation and the Newton kernel are where a solver
    # crashes or fails from inside, under the fallback chain this test is about
    first, ipopt = (attempt.call for attempt in mhe.nlp.attempts)
    if solver == "casadi":
        monkeypatch.setattr(first, "_evaluate", broken)
    else:
        monkeypatch.setattr(newton_kernel, "_solve", broken)
    monkeypatch.setattr(ipopt, "_evaluate", lambda: None)  # returns, but stats say no
    failed = run(mhe, epochs[40:43])
    assert all(e.solver == "prediction" and not e.success for e in failed)
    expected = previous.state
    for epoch, estimate in zip(epochs[40:43], failed, strict=True):
        check_bounds(estimate)
        expected = KinodynamicModel.step(expected, epoch.u, previous.mu, previous.nu, GNSS_PERIOD)
        assert estimate.state[:2] == pytest.approx(expected[:2], abs=1e-9)
        assert (estimate.mu, estimate.nu) == (previous.mu, previous.nu)
    monkeypatch.undo()
    recovered = run(mhe, epochs[43:])
    assert all(e.solver == primary for e in recovered)
    assert np.hypot(*(recovered[-1].state[:2] - epochs[-1].truth[:2])) < 0.05


def test_nan_parameters_reaching_the_solver_are_a_failed_solve(monkeypatch) -> None:
    """Even if a non-finite number got into the problem, the call must not raise."""
    epochs = synthetic_drive(0.8, 0.6, 0.2, duration=4.0)
    mhe = Mhe()
    run(mhe, epochs[:10])
    solve = mhe.nlp.solve

    def poisoned():
        mhe.nlp.args["p"][:3] = np.nan  # the problem's parameters, as the MHE filled them
        return solve()

    monkeypatch.setattr(mhe.nlp, "solve", poisoned)
    estimate = mhe.update(epochs[10].gnss, 0.02, epochs[10].compass, epochs[10].u, GNSS_PERIOD)
    assert estimate.solver == "prediction" and not estimate.success
    check_bounds(estimate)


# --- in the simulator ------------------------------------------------------------------------


class SimDriver:
    """Steps the env, feeds the MHE at each new GNSS epoch with the mean commanded input."""

    def __init__(self, seed: int) -> None:
        # no crop wall beside the headland: these tests take the headland for open sky (RTK)
        self.env = gym.make("CropNav-Serpentine-v0", scenario={"field": {"canopy_height": 0.0}})
        self.obs, self.info = self.env.reset(seed=seed)
        self.oracle = OraclePursuit()
        self.oracle.reset(self.info)
        self.mhe = Mhe()
        self.commands: list[tuple[float, float]] = []
        self.truth_mu: list[tuple[float, float]] = []  # true (μ, ν) per step since the start
        self.yaw_commands: list[float] = []  # commanded ω per step since the start [rad/s]
        self.last_epoch = 0.0
        self.estimate: MheEstimate | None = None

    def step(self, action: np.ndarray) -> MheEstimate | None:
        """One env step; the new MHE estimate if a GNSS epoch arrived, else None."""
        self.obs, _, _, _, self.info = self.env.step(action)
        left, right = (float(a) * WHEEL_MAX for a in action)
        self.commands.append(SKID.command(left, right))
        self.yaw_commands.append(self.commands[-1][1])
        self.truth_mu.append((self.info["mu"], self.info["nu"]))
        gnss = self.obs["gnss"]
        now = self.info["time"]
        # a fresh fix has age 0; a dropout epoch (fix 0) is still an epoch on the 5 Hz grid
        fresh = gnss[4] < 0.05 and gnss[3] > 0
        dropout = gnss[3] == 0 and now - self.last_epoch > GNSS_PERIOD - 0.05
        if not (fresh or dropout):
            return None
        u = np.mean(self.commands, axis=0)
        self.commands = []
        self.estimate = self.mhe.update(
            gnss[:2] if fresh else None,
            float(gnss[2]),
            float(self.obs["compass"][0]),
            u,
            now - self.last_epoch,
            gnss_fix=int(gnss[3]),
        )
        self.last_epoch = now
        return self.estimate

    def window_truth(self, seconds: float = 2.0) -> tuple[float, float]:
        """True (μ, ν) averaged over the last ``seconds`` (what a window of constant m sees)."""
        steps = round(seconds / 0.1)
        mu, nu = np.mean(self.truth_mu[-steps:], axis=0)
        return float(mu), float(nu)


@pytest.mark.parametrize("seed", [0, 1])
def test_simulator_headland_offset_and_traction(seed: int) -> None:
    driver = SimDriver(seed)
    offset = driver.info["compass_offset"]
    turn_nu, turn_mu, turn_offset = [], [], []
    while driver.info["time"] < 190.0:
        estimate = driver.step(driver.oracle.act(driver.info))
        if estimate is None:
            continue
        check_bounds(estimate)
        assert estimate.success
        now = driver.info["time"]
        if 4.0 < now < 9.0:  # straight through the open start headland, RTK
            assert driver.info["in_row"] is False
            assert math.degrees(angle_error(estimate.heading_offset, offset)) < 2.0
            assert abs(estimate.mu - driver.window_truth()[0]) < 0.06
        # the first headland turn: open sky, past the first lane, turning hard over the window
        turning = np.mean(np.abs(driver.yaw_commands[-20:])) > 0.5
        if now > 100.0 and not driver.info["in_row"] and turning:
            mu, nu = driver.window_truth()
            turn_nu.append(abs(estimate.nu - nu))
            turn_mu.append(abs(estimate.mu - mu))
            turn_offset.append(math.degrees(angle_error(estimate.heading_offset, offset)))
    assert len(turn_nu) > 10, "the drive must reach the first headland turn"
    assert np.median(turn_nu) < 0.05 and max(turn_nu) < 0.15
    assert np.median(turn_mu) < 0.05 and max(turn_mu) < 0.12
    assert max(turn_offset) < 2.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_simulator_push_into_row_drops_mu(seed: int) -> None:
    driver = SimDriver(seed)
    phase = "drive"
    stopped_at = None
    detected_at = None
    driving_mu, driving_truth = [], []
    while driver.info["time"] < 40.0 and detected_at is None:
        x, _, theta = driver.info["pose"]
        if phase == "drive" and x > 1.5:  # 1.5 m into the first lane: still a good fix
            phase = "turn"
        if phase == "turn" and theta > math.radians(80.0):
            phase = "push"
        if phase == "drive":
            action = driver.oracle.act(driver.info)
        elif phase == "turn":  # on the spot, towards the left row
            action = np.array([-0.4, 0.4], np.float32)
        else:  # straight into the stalks, wheels at 0.6 m/s
            action = np.array([0.5, 0.5], np.float32)
        estimate = driver.step(action)
        speed = driver.info["velocity"][0]
        if phase == "push" and stopped_at is None and abs(speed) < 0.02 and driver.info["touching"]:
            stopped_at = driver.info["time"]
        if estimate is None:
            continue
        check_bounds(estimate)
        if phase == "drive" and driver.info["time"] > 5.0:
            driving_mu.append(estimate.mu)
            driving_truth.append(driver.window_truth()[0])
        if stopped_at is not None and estimate.mu < 0.2:
            detected_at = driver.info["time"]
    # driving, μ is the ground's (0.8-0.9 on the headland's grass at speed, as the seed's
    # traction drift has it): never far below it, and far above the push's 0.2
    shortfall = np.array(driving_truth) - np.array(driving_mu)
    assert driving_mu and shortfall.max() < 0.06
    assert min(driving_mu) > 0.6
    assert stopped_at is not None, "the robot must stop against the row"
    assert detected_at is not None and detected_at - stopped_at < 2.0


@pytest.mark.parametrize("solver", SOLVERS)
def test_the_solvers_iteration_caps_are_applied(solver: str) -> None:
    # a stuck robot (μ = 0 on its bound): a QP that may take one active-set iteration cannot
    # solve the window, and IPOPT takes over; with IPOPT capped too, the estimate is the
    # prediction
    epochs = synthetic_drive(0.0, 0.7, 0.3, duration=3.0)

    def solvers(**caps) -> list[str]:
        return [e.solver for e in run(Mhe(MheConfig(solver=solver, **caps)), epochs)[3:]]

    # the condensed box QP solves this window in one active-set step: cap its Newton steps
    primary_cap: dict[str, float] = {"qp_max_iter": 1}
    if solver == "condensed":
        primary_cap = {"sqp_max_iter": 1, "condensed_tol": 1e-14}
    assert set(solvers()) == {"condensed" if solver == "condensed" else "sqp"}
    assert set(solvers(**primary_cap)) == {"ipopt"}
    assert solvers(**primary_cap, ipopt_max_iter=1)[0] == "prediction"
