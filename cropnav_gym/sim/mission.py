"""Missions: waypoint lists over a field (one per row entry and one per row exit, paper Fig. 7)
and the polyline path through them that progress and interventions are measured along."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from cropnav_gym.config import FieldError, bounded, check_limits
from cropnav_gym.geo.files import GeoFileError
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.geo.readers import Waypoints, read_waypoints
from cropnav_gym.sim.field import MAX_PLOTS, MAX_ROWS_PER_PLOT, Field
from cropnav_gym.streams import split

Pattern = Literal["serpentine", "skip", "random"]

#: The most waypoints a mission has (32 lanes; the paper's long run has 28). An episode's info
#: carries its mission in arrays of this fixed size, so that vector envs and datasets can
#: batch episodes whose missions differ in length.
MAX_WAYPOINTS = 64
#: Most lanes a field can have.
MAX_LANES = MAX_PLOTS * (MAX_ROWS_PER_PLOT - 1)


@dataclass(frozen=True)
class MissionSpec:
    """How the waypoints are laid over the field's lanes."""

    pattern: Pattern = "serpentine"  # serpentine: every lane in turn; skip: every (skip+1)-th lane
    # explicit lane order (global lane indices); overrides pattern
    lanes: tuple[int, ...] = bounded(
        (), 0, MAX_LANES - 1, items=(0, MAX_LANES), note="each < the lanes of the field"
    )
    # [-] lanes to drive; 0 = as many as the pattern fits in the field
    n_lanes: int = bounded(0, 0, MAX_LANES)
    # [-] first lane (global index over all plots)
    start_lane: int = bounded(0, 0, MAX_LANES - 1, note="< the lanes of the field")
    # [-] lanes skipped between two driven lanes in the "skip" pattern
    skip: int = bounded(1, 0, MAX_LANES)
    # [m] waypoints lie this far outside the row ends
    waypoint_margin: float = bounded(3.0, 0.0, 50.0)
    # [m] the robot starts this far before the first waypoint
    start_distance: float = bounded(2.0, 0.0, 50.0)
    # [m] random lateral offset of the start pose
    start_lateral_std: float = bounded(0.05, 0.0, 1.0)
    # [rad] random heading error of the start pose
    start_heading_std: float = bounded(0.05, 0.0, 1.0)
    # CSV or GeoJSON of recorded lat/lon waypoints (entry, exit of each lane, at most 64 points:
    # 32 lanes); overrides the pattern and lanes; relative to the scenario file's folder
    waypoints_file: str | None = None
    # [deg] [lat, lon] of the field frame's origin (the first row's start); none = the first
    # waypoint of the file
    origin: tuple[float, float] | None = None
    # [deg] bearing of the rows (the field's +x), clockwise from north; 90 = rows run east
    row_bearing: float = bounded(90.0, 0.0, 360.0)

    def __post_init__(self) -> None:
        check_limits(self)
        if self.origin is not None:
            for i, (value, limit) in enumerate(zip(self.origin, (90.0, 180.0), strict=True)):
                what = ("latitude", "longitude")[i]
                if not (math.isfinite(value) and -limit <= value <= limit):
                    raise FieldError(
                        f"origin[{i}]",
                        f"{what} must be in [-{limit:g}, {limit:g}], got {value!r} "
                        "(origin is [lat, lon])",
                    )

    def frame(self) -> LocalFrame | None:
        """The field's geodetic frame: at ``origin``, or at the first waypoint of the file;
        None when the mission has neither."""
        if self.origin is not None:
            return LocalFrame(self.origin[0], self.origin[1], self.row_bearing)
        if self.waypoints_file:
            points = _read_file(self.waypoints_file, None)
            return LocalFrame(float(points.lat[0]), float(points.lon[0]), self.row_bearing)
        return None

    def check_lanes(self, total: int) -> None:
        """Check the lanes this mission names against a field of ``total`` lanes.

        Raises:
            FieldError: a lane, or the start lane of a pattern, beyond the field.
        """
        bad = [lane for lane in self.lanes if lane >= total]
        if bad:
            raise FieldError("lanes", f"{bad} beyond the field's {total} lanes (0 to {total - 1})")
        if not self.lanes and self.pattern != "random" and self.start_lane >= total:
            raise FieldError(
                "start_lane",
                f"{self.start_lane} beyond the field's {total} lanes (0 to {total - 1})",
            )
        driven = self.lane_count(total)
        if 2 * driven > MAX_WAYPOINTS:
            key = "lanes" if self.lanes else "n_lanes"
            raise FieldError(
                key,
                f"{driven} lanes make {2 * driven} waypoints, more than the {MAX_WAYPOINTS} an "
                "episode carries; drive fewer lanes",
            )

    def lane_count(self, total: int) -> int:
        """How many lanes the mission drives in a field of ``total`` lanes (see
        :func:`plan_lanes`; the count does not depend on the seed)."""
        if self.lanes:
            return len(self.lanes)
        if self.pattern == "random":
            return min(self.n_lanes or 2, total)
        step = 1 if self.pattern == "serpentine" else self.skip + 1
        count = len(range(self.start_lane, total, step))
        return min(count, self.n_lanes) if self.n_lanes else count


def lane_table(field: Field) -> list[tuple[int, int]]:
    """(plot, lane) for every global lane index, plots in order."""
    return [(p, lane) for p, plot in enumerate(field.plots) for lane in range(plot.n_lanes)]


def plan_lanes(spec: MissionSpec, field: Field, rng: np.random.Generator) -> list[int]:
    """The global lane indices the mission drives, in order."""
    total = len(lane_table(field))
    try:
        spec.check_lanes(total)
    except FieldError as err:
        raise FieldError(f"mission.{err.key}", err.reason) from None
    if spec.lanes:
        return list(spec.lanes)
    if spec.pattern == "random":
        count = spec.n_lanes or 2
        count = min(count, total)
        start = int(rng.integers(0, total - count + 1))
        return list(range(start, start + count))
    step = 1 if spec.pattern == "serpentine" else spec.skip + 1
    lanes = list(range(spec.start_lane, total, step))
    return lanes[: spec.n_lanes] if spec.n_lanes else lanes


def _read_file(path: str, origin: tuple[float, float] | None) -> Waypoints:
    try:
        return read_waypoints(path, origin)
    except GeoFileError as err:
        raise FieldError("waypoints_file", f"{path}: {err}") from None


def file_waypoints(spec: MissionSpec, field: Field) -> tuple[list[int], np.ndarray]:
    """The lanes and (w, 2) field-frame waypoints [m] of ``spec.waypoints_file``.

    The file's points are entry/exit pairs, as :func:`waypoints` lays them: each pair between
    the same two rows of the field, one point towards each end of them.

    Raises:
        FieldError: keyed ``waypoints_file``, naming the file and what is wrong with it: the
            file's own problems (:func:`cropnav_gym.geo.readers.read_waypoints`), more than
            :data:`MAX_WAYPOINTS` points, fewer than two distinct points, a point outside the
            field, an odd count, a pair not along a lane.
    """
    path = spec.waypoints_file
    if path is None:
        raise ValueError("file_waypoints: the mission has no waypoints_file")
    points = _read_file(path, spec.origin)
    lat, lon = spec.origin if spec.origin is not None else (points.lat[0], points.lon[0])
    xy = LocalFrame(float(lat), float(lon), spec.row_bearing).to_local(points.lat, points.lon)

    def fail(reason: str) -> FieldError:
        return FieldError("waypoints_file", f"{path}: {reason}")

    def name(i: int) -> str:
        label = points.labels[i]
        return f"point {i + 1}" + (f" ({label})" if label else "")

    if len(xy) > MAX_WAYPOINTS:
        raise fail(
            f"holds {len(xy)} waypoints, more than the {MAX_WAYPOINTS} ({MAX_WAYPOINTS // 2} "
            "lanes) an episode carries: split the mission into several files"
        )
    if len(np.unique(np.round(xy, 3), axis=0)) < 2:
        raise fail(f"needs at least two distinct points, got {len(xy)}")
    xmin, ymin, xmax, ymax = field.bounds
    for i, (x, y) in enumerate(xy):
        if not field.inside(x, y):
            raise fail(
                f"{name(i)} at ({points.lat[i]}, {points.lon[i]}) lies at ({x:.2f}, {y:.2f}) m "
                f"in the field frame, outside the field [{xmin:.1f}, {xmax:.1f}] × "
                f"[{ymin:.1f}, {ymax:.1f}] m (check mission.origin and mission.row_bearing)"
            )
    if len(xy) % 2:
        raise fail(f"needs an entry and an exit for each lane: an even count, got {len(xy)}")
    table = lane_table(field)
    lanes = []
    for i in range(0, len(xy), 2):
        entry, exit_ = (field.lane_position(float(x), float(y)) for x, y in xy[i : i + 2])
        plot = field.plots[entry.plot] if entry is not None else None
        same = (
            entry is not None
            and plot is not None
            and exit_ is not None
            and entry.plot == exit_.plot
            and entry.lane == exit_.lane
            and 0 <= entry.lane < plot.n_lanes
        )
        middle = 0.5 * (plot.x0 + plot.x1) if plot is not None else 0.0
        if entry is None or not same or (xy[i, 0] - middle) * (xy[i + 1, 0] - middle) >= 0.0:
            raise fail(
                f"{name(i)} and {name(i + 1)} are not the entry and exit of one lane (each pair "
                "must lie between the same two rows, one towards each end of them)"
            )
        lanes.append(table.index((entry.plot, entry.lane)))
    return lanes, xy


def waypoints(spec: MissionSpec, field: Field, lanes: list[int]) -> np.ndarray:
    """(2·len(lanes), 2) waypoints: entry then exit of each lane, alternating direction."""
    table = lane_table(field)
    points: list[np.ndarray] = []
    for i, lane in enumerate(lanes):
        start, end = field.lane_ends(*table[lane], spec.waypoint_margin)
        points.extend((start, end) if i % 2 == 0 else (end, start))
    return np.array(points, dtype=np.float64)


class MissionPath:
    """A polyline with arc length; finds a point's progress near a hint to avoid lane jumps."""

    def __init__(self, points: np.ndarray) -> None:
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise ValueError("points: need an (m >= 2, 2) array")
        keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
        self.points = points[keep]
        seg = np.diff(self.points, axis=0)
        self.seg_len = np.linalg.norm(seg, axis=1)
        self.seg_dir = seg / self.seg_len[:, None]
        self.s_start = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.s_start[-1])
        self._starts = self.s_start.tolist()
        self._segments = [
            (float(a[0]), float(a[1]), float(d[0]), float(d[1]), float(n))
            for a, d, n in zip(self.points[:-1], self.seg_dir, self.seg_len, strict=True)
        ]

    def project(self, x: float, y: float, s_low: float, s_high: float) -> tuple[float, float]:
        """(arc length, distance) of the closest path point with arc length in [s_low, s_high]."""
        starts = self._starts
        first = max(bisect.bisect_right(starts, s_low) - 1, 0)
        last = min(bisect.bisect_left(starts, s_high), len(self._segments))
        best = (math.inf, 0.0)
        # a plain loop: the window holds one to three segments, too few for numpy to pay off
        for k in range(first, max(last, first + 1)):
            ax, ay, dx, dy, length = self._segments[k]
            s0 = starts[k]
            lo = max(s_low - s0, 0.0)
            hi = max(min(s_high - s0, length), lo)
            t = min(max((x - ax) * dx + (y - ay) * dy, lo), hi)
            px, py = ax + t * dx - x, ay + t * dy - y
            dist2 = px * px + py * py
            if dist2 < best[0]:
                best = (dist2, s0 + t)
        return best[1], math.sqrt(best[0])

    def point_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading) on the path at arc length s (clamped to the path)."""
        s = min(max(s, 0.0), self.length)
        k = min(int(np.searchsorted(self.s_start, s, side="right")) - 1, len(self.seg_len) - 1)
        t = s - self.s_start[k]
        x, y = self.points[k] + t * self.seg_dir[k]
        return float(x), float(y), math.atan2(self.seg_dir[k, 1], self.seg_dir[k, 0])


@dataclass(frozen=True)
class Mission:
    """A concrete mission: lanes, waypoints, start pose and the path through them."""

    lanes: tuple[int, ...]
    waypoints: np.ndarray  # (w, 2) [m]
    start: tuple[float, float, float]  # start pose (x, y, theta)
    path: MissionPath  # start position followed by the waypoints
    waypoint_s: np.ndarray  # (w,) arc length of each waypoint along the path [m]

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the random lanes, the
    #: start pose.
    STREAMS = ("mission.lanes", "mission.start")

    @classmethod
    def build(cls, spec: MissionSpec, field: Field, rng: np.random.Generator) -> Mission:
        """The mission of ``spec`` on ``field``; one draw of ``rng`` (the mission's generator)
        roots the streams of its random lanes and of its start pose (:attr:`STREAMS`)."""
        lanes_rng, start_rng = split(rng, cls.STREAMS)
        if spec.waypoints_file:
            lanes, wps = file_waypoints(spec, field)
        else:
            lanes = plan_lanes(spec, field, lanes_rng)
            wps = waypoints(spec, field, lanes)
        direction = wps[1] - wps[0]
        heading = math.atan2(direction[1], direction[0])
        ux, uy = math.cos(heading), math.sin(heading)
        lateral = start_rng.normal(0.0, spec.start_lateral_std) if spec.start_lateral_std else 0.0
        x = wps[0, 0] - spec.start_distance * ux - lateral * uy
        y = wps[0, 1] - spec.start_distance * uy + lateral * ux
        theta = heading + (
            start_rng.normal(0.0, spec.start_heading_std) if spec.start_heading_std else 0.0
        )
        path_points = np.vstack(
            [[wps[0, 0] - spec.start_distance * ux, wps[0, 1] - spec.start_distance * uy], wps]
        )
        legs = np.linalg.norm(np.diff(path_points, axis=0), axis=1)
        return cls(
            lanes=tuple(lanes),
            waypoints=wps,
            start=(float(x), float(y), float(theta)),
            path=MissionPath(path_points),
            waypoint_s=np.cumsum(legs),
        )
