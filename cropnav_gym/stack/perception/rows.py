"""LiDAR lane estimation under the canopy, with an EKF on (d_lane, φ) (paper §II.C).

Each update rotates the scan by the last lane-heading estimate φ so that the rows lie along x,
keeps a region of interest ahead of and beside the robot, centres a left and a right box on the
highest y-histogram peak near where the last d_lane puts each row, fits a least-squares line
y = a + b·x to the points of each box, validates each line (point count, length along the row,
continuity of its offset and angle with the prediction) and the pair (lane-width consistency),
and corrects an EKF whose prediction is the kinodynamic model of Eq. (1) in lane coordinates.
One valid side is enough; with none the update only predicts.

Conventions. The lane frame has its x axis along the lane, in the direction of the two lane
directions nearer the robot's heading (a LiDAR cannot tell the rows' direction), and its origin
on the lane centre line. ``d_lane`` is the robot's signed offset from the centre line, positive
when the robot is LEFT of it; ``phi`` is the robot's heading relative to the lane direction,
counter-clockwise positive, kept in [-π/2, π/2). For a field whose rows run along +x and a robot
driving along +x, ``d_lane`` is the simulator's ``info["lane_offset"]`` and ``phi`` is
``info["pose"][2]`` minus the lane heading; driving along −x, both change sign.

With the rows along x in the rotated frame, the left row lies at y = s/2 − d_lane and the right
row at y = −s/2 − d_lane (s the row spacing), so each line gives d_lane on its own. d_lane is
kept in [−s/2, s/2): the lane is always the one the robot is in.

Beyond the paper: each line's measurement noise comes from its least-squares covariance
(scaled, with floors), so a sparse line weighs less than a dense one; and after a blind spell
(a headland turn, both rows gone) the lane is re-acquired from scratch by a heading sweep
rather than from a prediction that may have drifted by tens of degrees in the turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from cropnav_gym.config import check_range
from cropnav_gym.stack.perception.kernels import LINE_FIELDS, scan_lines, sharpest
from cropnav_gym.stack.perception.lane_filter import (
    correct_terms,
    fuse,
    mahalanobis,
    predict_lane,
    predict_terms,
    wrap_lane,
    wrap_terms,
)
from cropnav_gym.stack.perception.row_lines import (
    RejectReason,
    RowLine,
    judged,
    lane_from_line,
    measurement_terms,
    perpendicular,
    reject,
    row_line,
)

__all__ = ["LaneEstimate", "RowPerception", "RowPerceptionConfig"]


@dataclass(frozen=True)
class RowPerceptionConfig:
    """Parameters of the row perception and its EKF.

    The region of interest and the boxes are in the scan rotated by the lane-heading estimate
    (x along the lane, y to the left, origin at the body centre).
    """

    row_spacing: float = 0.76  # [m] known distance between neighbouring rows (the lane width)
    roi_x_min: float = 0.0  # [m] nearest x of the region of interest (body centre = 0)
    roi_x_max: float = 3.0  # [m] farthest x of the region of interest
    roi_half_width: float = 1.5  # [row spacings] the region keeps |y| below this
    histogram_bin: float = 0.04  # [m] width of a y-histogram bin
    peak_search: float = 0.2  # [m] a row's peak is sought within this of its predicted y
    box_half_width: float = 0.15  # [m] half width (in y) of a side's box around its peak
    outlier_distance: float = 0.06  # [m] points this far from the first fit are dropped
    min_points: int = 15  # [-] points a valid line needs after outlier removal
    min_length: float = 1.0  # [m] x-extent a valid line needs
    max_residual_std: float = 0.05  # [m] scatter of the points about a valid line
    max_offset_jump: float = 0.10  # [m] continuity gate on d_lane, widened by gate_sigmas·std
    max_heading_jump: float = math.radians(8.0)  # [rad] continuity gate on φ, widened likewise
    gate_sigmas: float = 3.0  # [-] predicted standard deviations added to the two gates
    lane_width_tolerance: float = 0.12  # [m] |left − right − row_spacing| of a consistent pair
    reacquire_after: float = 2.0  # [s] this long without a correction, the lane is re-acquired
    reacquire_heading_step: float = math.radians(3.0)  # [rad] coarse step of the heading sweep
    offset_process_std: float = 0.03  # [m/√s] random walk of d_lane beyond Eq. (1)
    heading_process_std: float = 0.05  # [rad/√s] random walk of φ (curvature, ν error)
    fit_std_scale: float = 3.0  # [-] factor on a line's fitted std (beams on a stalk correlate)
    offset_meas_std_min: float = 0.015  # [m] floor of a line's d_lane noise (stalk jitter)
    heading_meas_std_min: float = math.radians(0.5)  # [rad] floor of a line's φ noise
    initial_offset_std: float = 0.1  # [m] d_lane std after reset
    initial_heading_std: float = 0.1  # [rad] φ std after reset

    def __post_init__(self) -> None:
        check_range("row_spacing", self.row_spacing, 0.2, 5.0)
        check_range("roi_x_min", self.roi_x_min, -10.0, 10.0)
        check_range("roi_x_max", self.roi_x_max, self.roi_x_min, 10.0, low_open=True)
        check_range("roi_half_width", self.roi_half_width, 0.5, 5.0)
        check_range("histogram_bin", self.histogram_bin, 0.005, 0.25 * self.row_spacing)
        check_range("peak_search", self.peak_search, 0.0, 0.5 * self.row_spacing, low_open=True)
        check_range(
            "box_half_width", self.box_half_width, 0.0, 0.5 * self.row_spacing, low_open=True
        )
        check_range("outlier_distance", self.outlier_distance, 0.0, 1.0, low_open=True)
        if isinstance(self.min_points, bool) or not isinstance(self.min_points, int):
            raise ValueError(f"min_points: must be an integer, got {self.min_points!r}")
        check_range("min_points", self.min_points, 3, 10_000)
        check_range("min_length", self.min_length, 0.0, self.roi_x_max - self.roi_x_min)
        check_range("max_residual_std", self.max_residual_std, 0.0, 1.0, low_open=True)
        check_range("max_offset_jump", self.max_offset_jump, 0.0, 5.0, low_open=True)
        check_range("max_heading_jump", self.max_heading_jump, 0.0, 0.5 * math.pi, low_open=True)
        check_range("gate_sigmas", self.gate_sigmas, 0.0, 10.0)
        check_range("lane_width_tolerance", self.lane_width_tolerance, 0.0, self.row_spacing)
        check_range("reacquire_after", self.reacquire_after, 0.0, 3600.0, low_open=True)
        check_range("reacquire_heading_step", self.reacquire_heading_step, 0.0, 0.5, low_open=True)
        check_range("offset_process_std", self.offset_process_std, 0.0, 10.0)
        check_range("heading_process_std", self.heading_process_std, 0.0, 10.0)
        check_range("fit_std_scale", self.fit_std_scale, 0.0, 100.0, low_open=True)
        check_range("offset_meas_std_min", self.offset_meas_std_min, 0.0, 1.0, low_open=True)
        check_range("heading_meas_std_min", self.heading_meas_std_min, 0.0, 1.0, low_open=True)
        check_range("initial_offset_std", self.initial_offset_std, 0.0, 10.0, low_open=True)
        check_range("initial_heading_std", self.initial_heading_std, 0.0, 10.0, low_open=True)


@dataclass(frozen=True)
class LaneEstimate:
    """The row perception's output for one update."""

    d_lane: float  # [m] offset from the lane centre, positive left (filtered)
    phi: float  # [rad] heading relative to the lane, counter-clockwise positive (filtered)
    d_lane_std: float  # [m]
    phi_std: float  # [rad]
    left: RowLine | None  # the left row's line, None when no box could be placed
    right: RowLine | None  # the right row's line
    n_roi: int  # [-] scan points in the region of interest
    rotation: float  # [rad] the angle the scan was rotated by (the predicted φ)
    updated: bool  # a line corrected the filter in this update
    tracking: bool  # False while the lane is being re-acquired (no correction for a while)

    @property
    def valid_left(self) -> bool:
        return self.left is not None and self.left.valid

    @property
    def valid_right(self) -> bool:
        return self.right is not None and self.right.valid

    @property
    def n_left(self) -> int:
        return 0 if self.left is None else self.left.n_points

    @property
    def n_right(self) -> int:
        return 0 if self.right is None else self.right.n_points


#: Why a side's line was rejected, indexed by the verdict :func:`_track` writes
#: (``_NO_LINE``: no line; 0: valid).
REASONS: tuple[RejectReason, ...] = (
    "", "few_points", "short", "residual", "offset_jump", "heading_jump", "lane_width",
)  # fmt: skip
_NO_LINE, _VALID, _FEW, _SHORT, _RESIDUAL, _OFFSET_JUMP, _HEADING_JUMP, _LANE_WIDTH = range(-1, 7)
# where _track reads each parameter (RowPerception._params)
_SPACING, _SEARCH, _Q_OFFSET, _Q_HEADING, _FIT_SCALE, _MIN_POINTS, _MIN_LENGTH = range(7)
_MAX_RESIDUAL, _MAX_OFFSET_JUMP, _MAX_HEADING_JUMP, _GATE_SIGMAS, _WIDTH_TOLERANCE = range(7, 12)

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _track(
    points: np.ndarray,
    state: np.ndarray,
    cov: np.ndarray,
    command: tuple[float, float, float, float, float],
    params: np.ndarray,
    floors: tuple[float, float],
    roi: np.ndarray,
    expected: np.ndarray,
    lines: np.ndarray,
    work: np.ndarray,
    counts: np.ndarray,
    mask: np.ndarray,
    measurements: np.ndarray,
    verdicts: np.ndarray,
) -> tuple[int, float, bool]:
    """One tracking update of :meth:`RowPerception.update` in one compiled call, in place on
    ``state`` and ``cov``: the prediction, the scan's lines (:func:`scan_lines`), each side's
    measurement (``measurements``, :func:`measurement_terms`) and verdict (``verdicts``, an
    index of :data:`REASONS` or ``_NO_LINE``), and the corrections by the valid sides.

    ``command`` is ``(v, ω, μ, ν, dt)``. Returns the points in the region of interest, the
    scan's rotation (the predicted φ) and whether the pair's lane width is off: then the state
    is the prediction, and the caller picks the side to keep and corrects (:func:`_correct`).
    """
    v, omega, mu, nu, dt = command
    spacing = params[_SPACING]
    d_lane, phi, p00, cross, p11 = predict_terms(
        state[0], state[1], cov[0, 0], cov[0, 1], cov[1, 1], v, omega, mu, nu, dt,
        params[_Q_OFFSET], params[_Q_HEADING],
    )  # fmt: skip
    state[0], state[1] = wrap_terms(d_lane, phi, spacing)
    cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1] = p00, cross, cross, p11
    rotation = state[1]
    expected_left = 0.5 * spacing - state[0]
    expected[0], expected[1] = expected_left, expected_left - spacing
    n_roi = scan_lines(points, rotation, roi, expected, params[_SEARCH], lines, work, counts, mask)
    offset_gate = params[_MAX_OFFSET_JUMP] + params[_GATE_SIGMAS] * math.sqrt(cov[0, 0])
    heading_gate = params[_MAX_HEADING_JUMP] + params[_GATE_SIGMAS] * math.sqrt(cov[1, 1])
    for side in range(2):
        row, z = lines[side], measurements[side]
        if row[0] != 2.0:
            verdicts[side] = _NO_LINE
            continue
        measurement_terms(row, 1.0 - 2.0 * side, spacing, rotation, floors, params[_FIT_SCALE], z)
        if row[3] < params[_MIN_POINTS]:
            verdicts[side] = _FEW
        elif row[5] - row[4] < params[_MIN_LENGTH]:
            verdicts[side] = _SHORT
        elif row[6] > params[_MAX_RESIDUAL]:
            verdicts[side] = _RESIDUAL
        elif abs(z[0] - state[0]) > offset_gate:
            verdicts[side] = _OFFSET_JUMP
        elif abs(z[1] - state[1]) > heading_gate:
            verdicts[side] = _HEADING_JUMP
        else:
            verdicts[side] = _VALID
    if verdicts[0] == _VALID and verdicts[1] == _VALID:
        left, right = lines[0], lines[1]
        width = left[1] / math.sqrt(1.0 + left[2] * left[2])
        width -= right[1] / math.sqrt(1.0 + right[2] * right[2])
        if abs(width - spacing) > params[_WIDTH_TOLERANCE]:
            return n_roi, rotation, True
    _correct(state, cov, measurements, verdicts, spacing)
    return n_roi, rotation, False


@_jit
def _correct(
    state: np.ndarray,
    cov: np.ndarray,
    measurements: np.ndarray,
    verdicts: np.ndarray,
    spacing: float,
) -> None:
    """The EKF corrected by each valid side's measurement in turn (left, then right), in
    place, and the state wrapped into the lane."""
    corrected = False
    for side in range(2):
        if verdicts[side] == _VALID:
            correct_terms(state, cov, measurements[side])
            corrected = True
    if corrected:
        state[0], state[1] = wrap_terms(state[0], state[1], spacing)


class RowPerception:
    """LiDAR lane estimation with an EKF on (d_lane, φ) (paper §II.C).

    Call :meth:`reset` at the start of an episode and :meth:`update` once per scan; between
    scans :meth:`predict` may be called at any rate.

    While corrections come, the boxes are placed around the rows where the prediction puts them
    and each line must agree with the prediction (continuity). After ``reacquire_after``
    seconds without a correction (both sides failed: a headland, a turn, a gap in both rows)
    the prediction is no longer trusted: the scan rotation is the one, over a sweep of every
    lane direction, with the sharpest y-histogram; the rows are sought within half a lane on
    either side of the robot, must lie along the rotated x axis, and only a pair consistent
    with the lane width re-initialises the filter.

    Attributes:
        config: The parameters.
        state: ``(2,)`` current (d_lane [m], φ [rad]).
        cov: ``(2, 2)`` its covariance.
    """

    def __init__(self, config: RowPerceptionConfig | None = None) -> None:
        """Builds the perception.

        Args:
            config: The parameters; the defaults when None.
        """
        self.config = config or RowPerceptionConfig()
        cfg = self.config
        self._half_width = cfg.roi_half_width * cfg.row_spacing
        self._n_bins = math.ceil(2.0 * self._half_width / cfg.histogram_bin)
        step = cfg.reacquire_heading_step
        # the re-acquisition sweep: every lane direction (a half turn) coarsely, then finely
        # around the best coarse one
        self._coarse_offsets = np.arange(-0.5 * math.pi, 0.5 * math.pi, step)
        self._fine_offsets = np.linspace(-step, step, 9)
        self._sweep_radius = math.hypot(max(abs(cfg.roi_x_min), cfg.roi_x_max), self._half_width)
        # the compiled kernels' inputs and work space (kernels.py), grown with the scan
        self._roi = np.array(
            [
                cfg.roi_x_min,
                cfg.roi_x_max,
                self._half_width,
                cfg.histogram_bin,
                cfg.box_half_width,
                cfg.outlier_distance,
            ]
        )
        self._lines = np.zeros((2, len(LINE_FIELDS)))
        self._expected = np.zeros(2)
        self._counts = np.zeros((2, self._n_bins))
        self._sweep_counts = np.zeros(math.ceil(2.0 * self._sweep_radius / cfg.histogram_bin) + 1)
        self._work = np.zeros((4, 0))
        self._mask = np.zeros(0, dtype=np.bool_)
        # the tracking kernel's parameters (indexed _SPACING …), the measurement floors as
        # variances, and its outputs: each side's (d_lane, φ, R) and verdict
        params = np.empty(12)
        params[_SPACING], params[_SEARCH] = cfg.row_spacing, cfg.peak_search
        params[_Q_OFFSET] = cfg.offset_process_std**2
        params[_Q_HEADING] = cfg.heading_process_std**2
        params[_FIT_SCALE], params[_MIN_POINTS] = cfg.fit_std_scale, cfg.min_points
        params[_MIN_LENGTH], params[_MAX_RESIDUAL] = cfg.min_length, cfg.max_residual_std
        params[_MAX_OFFSET_JUMP] = cfg.max_offset_jump
        params[_MAX_HEADING_JUMP] = cfg.max_heading_jump
        params[_GATE_SIGMAS] = cfg.gate_sigmas
        params[_WIDTH_TOLERANCE] = cfg.lane_width_tolerance
        self._params = params
        self._floors = (cfg.offset_meas_std_min**2, cfg.heading_meas_std_min**2)
        self._measurements = np.zeros((2, 6))
        self._verdicts = np.zeros(2, dtype=np.int64)
        self.reset()

    def reset(self, d_lane: float = 0.0, phi: float = 0.0) -> None:
        """Starts an episode, tracking from (d_lane, φ) with the configured initial std.

        Args:
            d_lane: Initial offset from the lane centre [m] (the paper starts at 0).
            phi: Initial heading relative to the lane [rad] (the paper starts at 0).
        """
        cfg = self.config
        self.state = wrap_lane(np.array([float(d_lane), float(phi)]), cfg.row_spacing)
        self.cov = np.diag([cfg.initial_offset_std**2, cfg.initial_heading_std**2])
        self._blind_time = 0.0

    @property
    def tracking(self) -> bool:
        """Whether a correction came within the last ``reacquire_after`` seconds."""
        return self._blind_time < self.config.reacquire_after

    def predict(self, u: tuple[float, float], mu: float, nu: float, dt: float) -> None:
        """Advances the filter by dt with the commanded inputs (Eq. (1)), without a scan.

        Args:
            u: Commanded (v [m/s], ω [rad/s]).
            mu: Linear traction coefficient μ [-] (e.g. the MHE's estimate).
            nu: Angular traction coefficient ν [-].
            dt: Time since the last prediction [s], >= 0.
        """
        if not dt >= 0.0:
            raise ValueError(f"dt: must be >= 0 s, got {dt!r}")
        cfg = self.config
        state, self.cov = predict_lane(
            self.state,
            self.cov,
            u,
            mu,
            nu,
            dt,
            (cfg.offset_process_std, cfg.heading_process_std),
        )
        self.state = wrap_lane(state, cfg.row_spacing)
        self._blind_time += dt

    def update(
        self, points_body: np.ndarray, u: tuple[float, float], mu: float, nu: float, dt: float
    ) -> LaneEstimate:
        """Predicts by dt, then corrects with the lines fitted to one scan.

        Args:
            points_body: ``(k, 2)`` scan returns in the body frame [m] (x forward, y left), as
                from :meth:`cropnav_gym.geometry.LidarGeometry.points`; no-return beams excluded.
            u: Commanded (v [m/s], ω [rad/s]) over the last dt.
            mu: Linear traction coefficient μ [-].
            nu: Angular traction coefficient ν [-].
            dt: Time since the last update or prediction [s].

        Returns:
            The lane estimate after this scan.
        """
        points_body = np.asarray(points_body, dtype=np.float64)
        if points_body.ndim != 2 or points_body.shape[1] != 2:
            raise ValueError(f"points_body: expected shape (k, 2), got {points_body.shape}")
        if not dt >= 0.0:
            raise ValueError(f"dt: must be >= 0 s, got {dt!r}")
        if self._blind_time + dt >= self.config.reacquire_after:  # not tracking once predicted
            return self._reacquire(points_body, u, mu, nu, dt)
        if points_body.shape[0] > self._work.shape[1]:
            self._grow(points_body.shape[0])
        state, cov = self.state.copy(), self.cov.copy()
        self._blind_time += dt
        measurements, verdicts, lines = self._measurements, self._verdicts, self._lines
        n_roi, rotation, conflict = _track(
            points_body, state, cov, (float(u[0]), float(u[1]), float(mu), float(nu), float(dt)),
            self._params, self._floors, self._roi, self._expected, lines, self._work,
            self._counts, self._mask, measurements, verdicts,
        )  # fmt: skip
        if conflict:  # both lines valid, not a lane apart: keep the one nearer the prediction
            left, right = ((z[:2].copy(), z[2:].reshape(2, 2).copy()) for z in measurements)
            if mahalanobis(left, state, cov) <= mahalanobis(right, state, cov):
                verdicts[1] = _LANE_WIDTH
            else:
                verdicts[0] = _LANE_WIDTH
            _correct(state, cov, measurements, verdicts, self.config.row_spacing)
        self.state, self.cov = state, cov
        left_verdict, right_verdict = verdicts.tolist()
        updated = left_verdict == _VALID or right_verdict == _VALID
        if updated:
            self._blind_time = 0.0
        return LaneEstimate(
            d_lane=float(state[0]),
            phi=float(state[1]),
            d_lane_std=math.sqrt(cov[0, 0]),
            phi_std=math.sqrt(cov[1, 1]),
            left=None if left_verdict == _NO_LINE else row_line(lines[0], REASONS[left_verdict]),
            right=(
                None if right_verdict == _NO_LINE else row_line(lines[1], REASONS[right_verdict])
            ),
            n_roi=int(n_roi),
            rotation=rotation,
            updated=updated,
            tracking=self.tracking,
        )

    def _reacquire(
        self, points_body: np.ndarray, u: tuple[float, float], mu: float, nu: float, dt: float
    ) -> LaneEstimate:
        """:meth:`update` once the lane is no longer tracked: the rotation from the heading
        sweep, each row sought within half a lane, and only a consistent pair trusted."""
        self.predict(u, mu, nu, dt)
        cfg = self.config
        rotation = self._sharpest_rotation(points_body, float(self.state[1]))
        # the robot is between the two rows of its lane: seek each within a half lane
        half_lane = 0.5 * cfg.row_spacing
        n_roi, left, right = self._scan_lines(points_body, rotation, half_lane, half_lane)
        left, right, measurements = self._validate(left, right, rotation)
        if measurements:
            self.state, self.cov = fuse(measurements)
            self.state = wrap_lane(self.state, cfg.row_spacing)
            self._blind_time = 0.0
        return LaneEstimate(
            d_lane=float(self.state[0]),
            phi=float(self.state[1]),
            d_lane_std=math.sqrt(self.cov[0, 0]),
            phi_std=math.sqrt(self.cov[1, 1]),
            left=left,
            right=right,
            n_roi=n_roi,
            rotation=rotation,
            updated=bool(measurements),
            tracking=self.tracking,
        )

    def _grow(self, n_points: int) -> None:
        """Work space for a scan of ``n_points`` points."""
        self._work = np.zeros((4, n_points))
        self._mask = np.zeros(n_points, dtype=np.bool_)

    def _scan_lines(
        self, points: np.ndarray, rotation: float, expected_left: float, search: float
    ) -> tuple[int, RowLine | None, RowLine | None]:
        """The points in the region of interest of the scan rotated by ``rotation`` (rows
        along x), and each side's line: the box on the highest smoothed y-histogram peak
        within ``search`` of the row's predicted y, fitted as :func:`fit_line` fits (compiled in
        :func:`~cropnav_gym.stack.perception.kernels.scan_lines`); None where no point lies
        near the prediction or the box has too few points for a line."""
        if points.shape[0] > self._work.shape[1]:
            self._grow(points.shape[0])
        expected = self._expected
        expected[0], expected[1] = expected_left, expected_left - self.config.row_spacing
        lines = self._lines
        n_roi = scan_lines(
            points, rotation, self._roi, expected, search, lines, self._work, self._counts,
            self._mask,
        )  # fmt: skip
        return int(n_roi), row_line(lines[0]), row_line(lines[1])

    def _sharpest_rotation(self, points: np.ndarray, heading: float) -> float:
        """The rotation that lines the rows up with x: the sharpest y-histogram over a
        sweep of every lane direction, coarse then fine around the best coarse one.

        The histogram is that of the points within reach of the region of interest, a set
        that does not depend on the rotation; its sharpness is the sum of squared bin counts
        (rows along x pile their points into few bins).
        """
        near = np.einsum("ij,ij->i", points, points) <= self._sweep_radius**2
        px, py = points[near, 0], points[near, 1]
        if px.size == 0:
            return heading
        radius, width, counts = self._sweep_radius, self.config.histogram_bin, self._sweep_counts
        coarse = heading + self._coarse_offsets
        trials = coarse[sharpest(px, py, coarse, radius, width, counts)] + self._fine_offsets
        return float(trials[sharpest(px, py, trials, radius, width, counts)])

    def _validate(
        self, left: RowLine | None, right: RowLine | None, rotation: float
    ) -> tuple[RowLine | None, RowLine | None, list[tuple[np.ndarray, np.ndarray]]]:
        """While re-acquiring: checks each side and the pair; returns the lines marked valid or
        not, and the measurements (z, R) of a valid pair (only a consistent pair is trusted)."""
        cfg = self.config
        std_min = (cfg.offset_meas_std_min, cfg.heading_meas_std_min)
        measurements = []
        for line, side in ((left, 1.0), (right, -1.0)):
            if line is not None:
                measurements.append(
                    lane_from_line(
                        line, side, cfg.row_spacing, rotation, std_min, cfg.fit_std_scale
                    )
                )
        left = None if left is None else _check_line(left, cfg)
        right = None if right is None else _check_line(right, cfg)
        if left is None or right is None or not (left.valid and right.valid):
            return left, right, []
        if (
            abs(perpendicular(left) - perpendicular(right) - cfg.row_spacing)
            > cfg.lane_width_tolerance
        ):
            return reject(left, "lane_width"), reject(right, "lane_width"), []
        return left, right, measurements


def _check_line(line: RowLine, cfg: RowPerceptionConfig) -> RowLine:
    """While re-acquiring: the line marked valid, or rejected with the first check it fails."""
    if line.n_points < cfg.min_points:
        return reject(line, "few_points")
    if line.x_max - line.x_min < cfg.min_length:
        return reject(line, "short")
    if line.residual_std > cfg.max_residual_std:
        return reject(line, "residual")
    # the sweep lined the rows up with x, so a row's line lies along x
    if abs(math.atan(line.slope)) > cfg.max_heading_jump:
        return reject(line, "heading_jump")
    return judged(line, "")
