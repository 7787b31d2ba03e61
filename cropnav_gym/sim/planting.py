"""Planting maps: a field's rows as GeoJSON lines in latitude/longitude, or as a shapefile's
polylines in the coordinate system of its ``.prj``
(:func:`cropnav_gym.geo.readers.read_line_features`), read into the generator's parameters; and,
where no map exists, the rows around a recorded mission (:func:`rows_from_waypoints`).

The generator lays out plots of parallel rows that start and end together, equally spaced,
with one gap between neighbouring plots, all straight or all bent on one shape
(:mod:`cropnav_gym.sim.field`). A planting map is read into exactly those parameters —
``rows_per_plot``, ``row_spacing``, ``row_length``, ``plot_gap``, ``curve`` and
``curve_radius`` — and into the field frame's origin (the start of the first row, the one
farthest right when looking along the rows) and bearing; the generator's other parameters
(emergence, jitter, gaps, canopy, terrain) still apply and are seeded as ever. A row's
feature may carry the stretches left unplanted, ``"gaps": [[start_m, end_m], ...]`` in metres
along the row from its first point as drawn: they become the field's ``row_gaps``. So only maps
of straight parallel rows, or of rows that share one arc (``curve: arc``, its circle through
both ends of each row), are accepted. Straight rows may differ in length (a field's curved or
slanted edge): the plot then spans the earliest start to the latest end, and each row's
missing stretch at either end becomes a gap of that row, left unplanted. Other curves (the
generator's sine among them), arcs of staggered ends, uneven spacing within a plot or uneven
gaps between plots are refused, naming the row.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cropnav_gym.config import FieldError, short_repr
from cropnav_gym.geo.files import MAX_DISTANCE, GeoFileError, Line
from cropnav_gym.geo.frame import LocalFrame
from cropnav_gym.geo.readers import read_line_features, read_waypoints
from cropnav_gym.sim.field import MAX_PLOTS, MAX_ROWS_PER_PLOT
from cropnav_gym.sim.mission import MAX_WAYPOINTS

#: [m] How far a map's vertices may stray from the straight, evenly spaced rows they are
#: read into (a planter's RTK guidance holds rows to about 2.5 cm).
TOLERANCE = 0.05
#: [m] Shortest row a map may hold: a row of a field's slanted edge may be short, a row of
#: no length is a mistake.
MIN_ROW_LENGTH = 1.0
#: Most rows a map may hold: the most a field holds.
MAX_ROWS = MAX_PLOTS * MAX_ROWS_PER_PLOT


@dataclass(frozen=True)
class PlantingMap:
    """A planting map read into the generator's layout."""

    rows_per_plot: tuple[int, ...]
    row_spacing: float  # [m]
    row_length: float  # [m]
    plot_gap: float | None  # [m] between the last row of a plot and the first of the next
    origin: tuple[float, float]  # [deg] (lat, lon) of the first row's start
    bearing: float  # [deg] of the rows, clockwise from north
    curve: str = "straight"  # "straight" or "arc", the generator's curve
    curve_radius: float | None = None  # [m] arc: > 0 bulges towards +y (left along the rows)
    #: (row, start, end) [m] stretches left unplanted: the field's row_gaps
    row_gaps: tuple[tuple[int, float, float], ...] = ()

    def field_keys(self) -> dict[str, object]:
        """The ``field`` keys of a scenario that the map sets."""
        keys: dict[str, object] = {
            "rows_per_plot": list(self.rows_per_plot),
            "row_spacing": self.row_spacing,
            "row_length": self.row_length,
            "curve": self.curve,
        }
        if self.curve_radius is not None:
            keys["curve_radius"] = self.curve_radius
        if self.plot_gap is not None:
            keys["plot_gap"] = self.plot_gap
        if self.row_gaps:
            keys["row_gaps"] = [
                {"row": row, "start": start, "end": end} for row, start, end in self.row_gaps
            ]
        return keys


def read_planting_map(path: str | Path) -> PlantingMap:
    """Read a planting map (GeoJSON LineStrings, one per row, WGS84; or a shapefile) into the
    generator's layout.

    Raises:
        FieldError: keyed ``planting_map``, naming the file and the problem: those of
            :func:`cropnav_gym.geo.readers.read_line_features`, fewer than two rows or more than
            :data:`MAX_ROWS`, a plot of one row, a row under :data:`MIN_ROW_LENGTH` or turning
            back on itself, or rows that are not straight (or on one shared arc), parallel and
            evenly spaced.
    """

    def fail(reason: str) -> FieldError:
        return FieldError("planting_map", f"{path}: {reason}")

    try:
        features = read_line_features(path)
    except GeoFileError as err:
        raise fail(str(err)) from None
    if len(features) < 2:
        raise fail(f"needs two or more rows, got {len(features)}")
    if len(features) > MAX_ROWS:
        raise fail(
            f"holds {len(features)} rows, more than a field's {MAX_ROWS} ({MAX_PLOTS} plots of "
            f"{MAX_ROWS_PER_PLOT})"
        )
    lines = [(line.lat, line.lon) for line in features]
    plan = _fit(lines, float(lines[0][0][0]), float(lines[0][1][0]), fail)
    # again in the tangent plane at the origin found: the planes of points metres apart turn
    # by a little (the meridians converge), enough to tilt the rows by 1e-4°
    plan = _fit(lines, *plan.origin, fail)
    gaps = plan.row_gaps + _row_gaps(features, plan, fail)  # trimmed ends, then the map's own
    return dataclasses.replace(plan, row_gaps=tuple(sorted(gaps)))


def _row_gaps(
    features: list[Line], plan: PlantingMap, fail: Callable[[str], FieldError]
) -> tuple[tuple[int, float, float], ...]:
    """The rows' ``gaps`` properties as (row, start, end) along the field's rows [m], the rows
    numbered as the generator lays them (across the rows from the first, y ascending)."""
    frame = LocalFrame(*plan.origin, plan.bearing)
    rows = [frame.to_local(line.lat, line.lon) for line in features]
    rank = np.argsort(np.argsort([float(np.mean(row[:, 1])) for row in rows]))
    gaps = []
    for i, (line, row) in enumerate(zip(features, rows, strict=True)):
        given = line.properties.get("gaps")
        if given is None:
            continue
        if sum(other.feature == line.feature for other in features) > 1:
            raise fail(
                f"row {i + 1}: gaps belong to one row, but its feature holds "
                "several lines: give each row its own LineString feature"
            )
        length = abs(float(row[-1, 0] - row[0, 0]))
        shape = "gaps: a list of [start_m, end_m] along the row from its first point"
        if not isinstance(given, list):
            raise fail(f"row {i + 1}: {shape}, got {short_repr(given)}")
        for gap in given:
            values = [_finite(v) for v in gap] if isinstance(gap, list) else []
            finite = [v for v in values if v is not None]
            if len(values) != 2 or len(finite) != 2:
                raise fail(f"row {i + 1}: {shape}, got {short_repr(gap)}")
            start, end = finite
            if not (0.0 <= start < end <= length + TOLERANCE):
                raise fail(
                    f"row {i + 1}: gap {short_repr(gap)} must have 0 <= start < end <= the "
                    f"row's length {length:.2f} m"
                )
            # along the rows from the field's start, whichever way the row was drawn
            sign = 1.0 if row[-1, 0] >= row[0, 0] else -1.0
            ends = sorted(float(row[0, 0]) + sign * v for v in (start, end))
            low, high = (round(min(max(v, 0.0), plan.row_length), 3) for v in ends)
            if high > low:  # a gap under a millimetre plants as none
                gaps.append((int(rank[i]), low, high))
    return tuple(sorted(gaps))


def _fit(
    lines: list[tuple[np.ndarray, np.ndarray]],
    first_lat: float,
    first_lon: float,
    fail: Callable[[str], FieldError],
) -> PlantingMap:
    """The layout of ``lines`` read on the tangent plane at (first_lat, first_lon)."""
    east = LocalFrame(first_lat, first_lon)
    rows = [east.to_local(lat, lon) for lat, lon in lines]
    for i, row in enumerate(rows):
        far = float(np.max(np.linalg.norm(row, axis=1)))
        if far > MAX_DISTANCE:
            raise fail(
                f"row {i + 1} lies {far / 1000.0:.1f} km from the first row, more than "
                f"{MAX_DISTANCE / 1000.0:.0f} km (latitude and longitude swapped?)"
            )
    # the rows' direction: the first row's as it was drawn (the first with a length), each
    # row counted whichever way it was drawn
    steps = [row[-1] - row[0] for row in rows]
    long = [step for step in steps if float(np.linalg.norm(step)) >= MIN_ROW_LENGTH]
    reference = long[0] if long else steps[0]
    total = np.zeros(2)
    for step in steps:
        total += step if step @ reference >= 0.0 else -step
    if np.linalg.norm(total) < MIN_ROW_LENGTH:
        raise fail("its rows have no length")
    bearing = math.degrees(math.atan2(total[0], total[1])) % 360.0
    frame = LocalFrame(first_lat, first_lon, bearing)
    rows = []
    for i, (lat, lon) in enumerate(lines):
        row = frame.to_local(lat, lon)
        row = row[::-1] if row[-1, 0] < row[0, 0] else row
        length = float(row[-1, 0] - row[0, 0])
        if length < MIN_ROW_LENGTH:
            raise fail(
                f"row {i + 1} is {length:.2f} m long along the rows, under the "
                f"{MIN_ROW_LENGTH:g} m a row needs (its points on one spot, or across the rows?)"
            )
        back = np.diff(row[:, 0])
        if float(np.min(back)) < -TOLERANCE:
            k = int(np.argmin(back))
            raise fail(
                f"row {i + 1} turns back on itself: its point {k + 2} lies "
                f"{-float(back[k]):.2f} m behind the one before it along the rows"
            )
        rows.append(row)
    # a row's place is the line through its ends: the generator's curves leave them on it
    offsets = np.array([0.5 * float(row[0, 1] + row[-1, 1]) for row in rows])
    radius = _shared_arc(rows, offsets)
    if radius is None:
        # a straight row's place is better told by all its points than by its ends alone
        offsets = np.array([float(np.mean(row[:, 1])) for row in rows])
    offs = []
    for i, row in enumerate(rows):
        # the line between two points of the map is straight: check the middle of each
        # segment as well, so that an arc needs points close enough to follow it
        points = np.vstack([row, 0.5 * (row[1:] + row[:-1])])
        along = points[:, 0] - row[0, 0]
        length = float(row[-1, 0] - row[0, 0])
        expected = 0.0 if radius is None else _arc_offset(along, length, radius)
        offs.append(float(np.max(np.abs(points[:, 1] - offsets[i] - expected))))
    worst = int(np.argmax(offs))  # a row slanted tilts the rows' mean direction: name it
    if offs[worst] > TOLERANCE:
        shape = (
            "straight and parallel to the others"
            if radius is None
            else (f"on the arc of radius {radius:.1f} m that the other rows follow")
        )
        raise fail(
            f"row {worst + 1} is not {shape} (a point {offs[worst]:.2f} m off, over "
            f"{TOLERANCE} m): only straight parallel rows or rows sharing one arc (the "
            "generator's curve: arc) can be read"
        )
    order = np.argsort(offsets)
    starts = np.array([float(np.min(rows[i][:, 0])) for i in order])
    ends = np.array([float(np.max(rows[i][:, 0])) for i in order])
    staggered = max(float(np.ptp(starts)), float(np.ptp(ends))) > TOLERANCE
    if staggered and radius is not None:
        name, values = ("start", starts) if np.ptp(starts) > TOLERANCE else ("end", ends)
        worst = int(order[np.argmax(np.abs(values - np.median(values)))])
        raise fail(
            f"rows on an arc must {name} together: they {name} {np.ptp(values):.2f} m apart "
            f"along the rows (row {worst + 1} the most), over {TOLERANCE} m"
        )
    trims: list[tuple[int, float, float]] = []
    if staggered:
        # straight rows of different lengths (a field's curved or slanted edge): the plot runs
        # from the earliest start to the latest end, and each row's missing stretch at either
        # end is a gap of it, which the generator leaves unplanted as any other
        first, last = float(np.min(starts)), float(np.max(ends))
        for k, (start, end) in enumerate(zip(starts, ends, strict=True)):
            if start - first > TOLERANCE:
                trims.append((k, 0.0, round(start - first, 3)))
            if last - end > TOLERANCE:
                trims.append((k, round(end - first, 3), round(last - first, 3)))
        origin_x, length = first, last - first
    else:
        origin_x, length = float(np.mean(starts)), float(np.mean(ends - starts))
    y = offsets[order]
    gaps = np.diff(y)
    if float(np.min(gaps)) < TOLERANCE:
        raise fail("two rows lie on one line")
    narrow = float(np.min(gaps))
    within = gaps < 1.5 * narrow
    spacing = float(np.mean(gaps[within]))
    between = gaps[~within]
    for kind, values in (("row spacing", gaps[within]), ("gap between plots", between)):
        if values.size and float(np.ptp(values)) > TOLERANCE:
            raise fail(
                f"uneven {kind}: from {np.min(values):.3f} to {np.max(values):.3f} m, "
                f"over {TOLERANCE} m apart"
            )
    counts, run = [], 1
    for inside in within:
        if inside:
            run += 1
        else:
            counts.append(run)
            run = 1
    counts.append(run)
    if min(counts) < 2:
        raise fail(f"a plot of one row (rows per plot {counts}): each plot needs two or more")
    lat, lon = frame.to_latlon(np.array([[origin_x, float(y[0])]]))
    return PlantingMap(
        rows_per_plot=tuple(counts),
        curve="straight" if radius is None else "arc",
        curve_radius=None if radius is None else round(radius, 3),
        # to the millimetre: what a map can hold, and a map written from a generated field
        # then gives back its parameters exactly
        row_spacing=round(spacing, 3),
        row_length=round(length, 3),
        plot_gap=round(float(np.mean(between)), 3) if between.size else None,
        origin=(float(lat[0]), float(lon[0])),
        bearing=bearing,
        row_gaps=tuple(trims),
    )


#: [-] How far a lane's waypoints may lie off the lanes of the row spacing, as a fraction of
#: it: a quarter of a lane still names its lane, beyond it the spacing or the file is wrong.
LANE_TOLERANCE = 0.25


def rows_from_waypoints(path: str | Path, row_spacing: float, margin: float) -> PlantingMap:
    """The straight rows around a recorded mission, when no planting map exists: one plot,
    its lanes those the waypoints' entry/exit pairs lie in, ``row_spacing`` [m] apart.

    The rows run along the pairs' mean direction; their ends lie ``margin`` [m] (the
    mission's ``waypoint_margin``) inside the median entry and exit; the plot spans the lanes
    from the rightmost pair's to the leftmost's (looking along the rows), so lanes the mission
    skips are there too. The origin is the first row's start, as for a planting map.

    Raises:
        FieldError: keyed ``waypoints_file``, naming the file and the problem: those of
            :func:`cropnav_gym.geo.readers.read_waypoints`, an odd count or fewer than two points, a
            pair under 2 × ``margin`` + 2 m long, a pair over a quarter lane off the lanes of
            ``row_spacing``, rows under 2 m long or more rows than a plot holds.
    """

    def fail(reason: str) -> FieldError:
        return FieldError("waypoints_file", f"{path}: {reason}")

    try:
        points = read_waypoints(path)
    except GeoFileError as err:
        raise fail(str(err)) from None
    count = len(points.lat)
    if count < 2 or count % 2:
        raise fail(f"rows from waypoints need entry/exit pairs: an even count, got {count}")
    if count > MAX_WAYPOINTS:
        raise fail(
            f"holds {count} waypoints, more than the {MAX_WAYPOINTS} ({MAX_WAYPOINTS // 2} "
            "lanes) an episode carries"
        )
    east = LocalFrame(float(points.lat[0]), float(points.lon[0]))
    xy = east.to_local(points.lat, points.lon)
    pairs = xy.reshape(-1, 2, 2)
    steps = pairs[:, 1] - pairs[:, 0]
    for k, step in enumerate(steps):
        if np.linalg.norm(step) < 2.0 * margin + 2.0:
            raise fail(
                f"points {2 * k + 1} and {2 * k + 2} lie {np.linalg.norm(step):.2f} m apart: an "
                f"entry and an exit lie a row's length apart, over 2 × waypoint_margin + 2 m"
            )
    total = sum((step if step @ steps[0] >= 0.0 else -step) for step in steps)
    bearing = math.degrees(math.atan2(total[0], total[1])) % 360.0
    frame = LocalFrame(float(points.lat[0]), float(points.lon[0]), bearing)
    pairs = frame.to_local(points.lat, points.lon).reshape(-1, 2, 2)
    lateral = pairs[:, :, 1].mean(axis=1)
    lanes = (lateral - lateral.min()) / row_spacing
    for k, lane in enumerate(lanes):
        off = abs(lane - round(lane)) * row_spacing
        if off > LANE_TOLERANCE * row_spacing:
            raise fail(
                f"points {2 * k + 1} and {2 * k + 2} lie {off:.2f} m off the lanes "
                f"{row_spacing} m apart that the other pairs give (over a quarter lane): check "
                "field.row_spacing"
            )
    rows = round(float(lanes.max())) + 2
    if rows > MAX_ROWS_PER_PLOT:
        raise fail(f"its lanes need {rows} rows, more than a plot's {MAX_ROWS_PER_PLOT}")
    start = float(np.median(pairs[:, :, 0].min(axis=1))) + margin
    end = float(np.median(pairs[:, :, 0].max(axis=1))) - margin
    if end - start < 2.0:
        raise fail(f"its rows would be {end - start:.2f} m long, under 2 m")
    lat, lon = frame.to_latlon(np.array([[start, float(lateral.min()) - 0.5 * row_spacing]]))
    return PlantingMap(
        rows_per_plot=(rows,),
        row_spacing=row_spacing,
        row_length=round(end - start, 3),
        plot_gap=None,
        origin=(float(lat[0]), float(lon[0])),
        bearing=bearing,
    )


def _arc_offset(along: np.ndarray, length: float, radius: float) -> np.ndarray:
    """The generator's arc (:meth:`cropnav_gym.sim.field.Plot.offset`): the circle of
    ``radius`` through both row ends, as a lateral offset [m] at ``along`` [m] from the start."""
    half = 0.5 * length
    r = abs(radius)
    inside = np.maximum(r * r - (along - half) ** 2, 0.0)
    return math.copysign(1.0, radius) * (np.sqrt(inside) - math.sqrt(r * r - half * half))


def _shared_arc(rows: list[np.ndarray], offsets: np.ndarray) -> float | None:
    """The signed radius [m] of the arc the rows bend on, or None when they are straight.

    Each point well off its row's chord gives the circle through it and both row ends (its
    centre lies on the chord's bisector); the median of those radii is the rows' arc.
    """
    radii = []
    for row, offset in zip(rows, offsets, strict=True):
        half = 0.5 * float(row[-1, 0] - row[0, 0])
        along = row[:, 0] - row[0, 0]
        bulge = row[:, 1] - offset
        biggest = float(np.max(np.abs(bulge)))
        if biggest <= TOLERANCE:
            continue
        for s, b in zip(along, bulge, strict=True):
            if abs(b) >= 0.5 * biggest:
                centre = ((s - half) ** 2 + b * b - half * half) / (2.0 * b)
                radii.append(math.copysign(math.hypot(half, centre), b))
    if not radii:
        return None
    radius = float(np.median(radii))
    longest = max(float(row[-1, 0] - row[0, 0]) for row in rows)
    # no circle of this radius passes through both ends of every row: the rows bend on no
    # shared arc (one row slanted, say), which the check for straight rows then names
    return radius if abs(radius) > 0.5 * longest else None


def _finite(value: object) -> float | None:
    """``value`` as a finite float, or None when it is no number or none that a float holds."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None
