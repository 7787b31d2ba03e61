"""Seeded cornfield generator: rows of stalks, gaps, curvature, headlands, terrain and canopy.

World frame: local ENU metres, x east, y north. Rows run along +x. A field is one or more plots
placed side by side along +y with open ground between them; each plot has ``n_rows`` rows and
``n_rows - 1`` lanes, and a headland of open ground at both ends of its rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from cropnav_gym.config import REQUIRED, FieldError, Ref, bounded, check_limits, one_of
from cropnav_gym.streams import split

CurveKind = Literal["straight", "sine", "arc"]


@dataclass(frozen=True)
class Terrain:
    """True traction of a ground type, as multipliers on the robot's nominal coefficients."""

    mu: float  # [-] multiplier on the linear traction coefficient μ of Eq. (1)
    nu: float  # [-] multiplier on the angular traction coefficient ν of Eq. (1)
    grip: float  # [-] friction force limit as a fraction of the robot's weight


#: Ground types. Values follow skid-steer slip measurements: grass and mud slip more in yaw
#: (ν) than in translation (μ), and mud cuts the force the tyres can transmit.
TERRAINS: dict[str, Terrain] = {
    "soil": Terrain(mu=1.0, nu=1.0, grip=0.8),
    "grass": Terrain(mu=0.92, nu=0.78, grip=0.6),
    "wet_grass": Terrain(mu=0.8, nu=0.6, grip=0.4),
    "gravel": Terrain(mu=0.95, nu=0.9, grip=0.7),
    "mud": Terrain(mu=0.6, nu=0.5, grip=0.3),
}


#: Ground type names, in the order of TERRAINS.
TERRAIN_KINDS = tuple(TERRAINS)

#: Largest plot, field and planting a scenario may ask for: bounds on what one reset builds,
#: since every seed becomes a pymunk shape, so that a reset's time and memory stay bounded.
#: The presets plant at most ≈ 7 600 seeds.
MAX_ROWS_PER_PLOT = 200
MAX_PLOTS = 20
MAX_SEEDS = 250_000
#: [m] Bound on world coordinates of explicit terrain patches.
MAX_COORDINATE = 1.0e4


@dataclass(frozen=True)
class TerrainPatch:
    """A disc of a different ground type."""

    kind: str = one_of(REQUIRED, TERRAIN_KINDS)  # key of TERRAINS
    x: float = bounded(REQUIRED, -MAX_COORDINATE, MAX_COORDINATE)  # [m] centre, world frame
    y: float = bounded(REQUIRED, -MAX_COORDINATE, MAX_COORDINATE)  # [m]
    radius: float = bounded(REQUIRED, 0.0, 1e3, low_open=True)  # [m]

    def __post_init__(self) -> None:
        check_limits(self)


@dataclass(frozen=True)
class RowGap:
    """A stretch of one row where nothing was planted (a planting map's gap, say)."""

    # [-] the row, counted over all plots from the first row of the first plot (y ascending)
    row: int = bounded(REQUIRED, 0, MAX_PLOTS * MAX_ROWS_PER_PLOT - 1, note="< the field's rows")
    # [m] along the row from its start (x0)
    start: float = bounded(REQUIRED, 0.0, 2000.0, high_open=True)
    end: float = bounded(REQUIRED, Ref("start"), 2000.0, low_open=True)  # [m]

    def __post_init__(self) -> None:
        check_limits(self)


@dataclass(frozen=True)
class FieldSpec:
    """Everything that defines a field; a seed turns it into stalks (defaults: 30-inch corn)."""

    # [-] rows of plants in each plot (lanes = rows - 1)
    rows_per_plot: tuple[int, ...] = bounded((7,), 2, MAX_ROWS_PER_PLOT, items=(1, MAX_PLOTS))
    # [m] 30 in, the most common spacing in the US Midwest
    row_spacing: float = bounded(0.76, 0.4, 2.0)
    row_length: float = bounded(90.0, 2.0, 2000.0)  # [m]
    plant_spacing: float = bounded(0.17, 0.03, 2.0)  # [m] ≈ 6.5 in at 32k seeds/acre
    # [m] std of a plant's position along the row
    plant_jitter: float = bounded(0.02, 0.0, Ref("plant_spacing", 0.5))
    # [m] std of a plant's offset from the row centreline
    lateral_jitter: float = bounded(0.012, 0.0, 0.1)
    stalk_radius: float = bounded(0.01, 0.002, 0.05)  # [m] 2 cm stalks
    stalk_radius_std: float = bounded(0.0015, 0.0, Ref("stalk_radius", 0.5))  # [m]
    emergence: float = bounded(0.92, 0.0, 1.0)  # [-] probability that a seed emerged
    long_gap_rate: float = bounded(0.01, 0.0, 1.0)  # [1/m] long gaps per metre of row
    long_gap_min: float = bounded(1.0, 0.0, 50.0)  # [m]
    long_gap_max: float = bounded(3.0, Ref("long_gap_min"), 50.0)  # [m]
    curve: CurveKind = "straight"  # shape shared by all rows of a plot
    # [m] sine: peak lateral offset of the centreline
    curve_amplitude: float = bounded(0.0, -20.0, 20.0)
    curve_wavelength: float = bounded(60.0, 5.0, 5000.0)  # [m] sine: wavelength along the row
    # [m] arc: radius of the centreline; > 0 bulges towards +y
    curve_radius: float = bounded(
        400.0, -1e5, 1e5, note="an arc needs |curve_radius| > row_length / 2"
    )
    headland: float = bounded(8.0, 2.0, 100.0)  # [m] open ground at each end of the rows
    # [m] open ground between neighbouring plots (along y)
    plot_gap: float = bounded(12.0, 2.0, 500.0)
    canopy_closure: float = bounded(0.8, 0.0, 1.0)  # [-] 0 = bare rows, 1 = closed canopy
    # [m] depth into a row at which the canopy's effect saturates
    canopy_ramp: float = bounded(6.0, 0.1, 100.0)
    # [m] the crop's wall beside the headland hides part of the sky
    canopy_height: float = bounded(2.4, 0.0, 10.0)
    plot_terrain: str = one_of("soil", TERRAIN_KINDS)  # ground between the rows
    headland_terrain: str = one_of("grass", TERRAIN_KINDS)  # ground outside the rows
    terrain_patches: tuple[TerrainPatch, ...] = ()  # explicit patches, world frame
    # [-] extra patches drawn per episode in the headlands
    random_patches: int = bounded(0, 0, 1000)
    # drawn uniformly
    random_patch_kinds: tuple[str, ...] = one_of(
        ("mud", "wet_grass", "gravel"), TERRAIN_KINDS, items=(1, None)
    )
    # [m] range of drawn patch radii
    random_patch_radius: tuple[float, float] = bounded(
        (1.0, 3.0), 0.0, 100.0, low_open=True, ordered=True
    )
    # GeoJSON of the rows as lat/lon lines, or a shapefile with its .prj
    # (cropnav_gym.sim.planting): sets rows_per_plot, row_spacing, row_length, plot_gap, curve
    # (straight or arc), row_gaps (rows of different lengths too) and the mission's origin and
    # row_bearing; relative to the scenario file's folder
    planting_map: str | None = None
    # where the rows come from: keys: these keys (or the planting map); waypoints: around the
    # lanes of mission.waypoints_file, row_spacing apart (given), where no map exists: one
    # plot of straight rows, setting rows_per_plot, row_length, curve and the mission's origin
    # and row_bearing
    rows_from: Literal["keys", "waypoints"] = "keys"
    # stretches of given rows left unplanted, besides the drawn long gaps (a planting map's
    # rows set them from their gaps)
    row_gaps: tuple[RowGap, ...] = ()

    def __post_init__(self) -> None:
        check_limits(self)
        rows = sum(self.rows_per_plot)
        for i, gap in enumerate(self.row_gaps):
            if gap.row >= rows:
                raise FieldError(f"row_gaps[{i}].row", f"{gap.row} beyond the field's {rows} rows")
        if self.curve == "arc" and abs(self.curve_radius) <= 0.5 * self.row_length:
            raise FieldError("curve_radius", "an arc needs |curve_radius| > row_length / 2")
        if self.seeds > MAX_SEEDS:
            raise FieldError(
                "",
                f"would plant {self.seeds:,} seeds ({sum(self.rows_per_plot)} rows × "
                f"(row_length / plant_spacing + 1)), more than the limit of {MAX_SEEDS:,}: "
                "use fewer rows or plots, shorter rows or a wider plant_spacing",
            )

    @property
    def seeds(self) -> int:
        """Seeds planted over all rows of all plots (before emergence and gaps)."""
        return sum(self.rows_per_plot) * (int(self.row_length / self.plant_spacing) + 1)


@dataclass(frozen=True)
class Plot:
    """One block of parallel rows; row ``j`` has centreline y = y0 + j·spacing + offset(x)."""

    x0: float  # [m] start of the rows
    x1: float  # [m] end of the rows
    y0: float  # [m] centreline of the first row at x0
    n_rows: int
    spacing: float  # [m]
    curve: CurveKind
    amplitude: float  # [m]
    wavelength: float  # [m]
    radius: float  # [m]

    @property
    def n_lanes(self) -> int:
        return self.n_rows - 1

    @property
    def y1(self) -> float:
        """Centreline of the last row (before curvature)."""
        return self.y0 + (self.n_rows - 1) * self.spacing

    def offset(self, x: np.ndarray | float) -> np.ndarray | float:
        """Lateral offset of the rows' centreline at x (0 at the row start); x scalar or array."""
        if self.curve == "straight":
            return 0.0 if np.ndim(x) == 0 else np.zeros(np.shape(x))
        if np.ndim(x) == 0:
            s = min(max(float(x) - self.x0, 0.0), self.x1 - self.x0)
            if self.curve == "sine":
                return self.amplitude * math.sin(2.0 * math.pi * s / self.wavelength)
            half = 0.5 * (self.x1 - self.x0)
            r = abs(self.radius)
            return math.copysign(1.0, self.radius) * (
                math.sqrt(r * r - (s - half) ** 2) - math.sqrt(r * r - half * half)
            )
        along = np.clip(np.asarray(x, dtype=float) - self.x0, 0.0, self.x1 - self.x0)
        if self.curve == "sine":
            return self.amplitude * np.sin(2.0 * np.pi * along / self.wavelength)
        # arc: the circle through both row ends, zero offset at x0 and x1
        half = 0.5 * (self.x1 - self.x0)
        r = abs(self.radius)
        return math.copysign(1.0, self.radius) * (
            np.sqrt(r * r - (along - half) ** 2) - math.sqrt(r * r - half * half)
        )

    def slope(self, x: float) -> float:
        """The slope of the offset at ``x``: d offset / dx."""
        s = min(max(x - self.x0, 0.0), self.x1 - self.x0)
        if self.curve == "sine":
            k = 2.0 * math.pi / self.wavelength
            return self.amplitude * k * math.cos(k * s)
        if self.curve == "arc":
            half = 0.5 * (self.x1 - self.x0)
            r = abs(self.radius)
            return (
                -math.copysign(1.0, self.radius) * (s - half) / math.sqrt(r * r - (s - half) ** 2)
            )
        return 0.0

    def lane_centre_y(self, lane: int, x: float) -> float:
        return self.y0 + (lane + 0.5) * self.spacing + float(self.offset(x))


class LanePosition(NamedTuple):
    """Where a point is relative to the rows (ground truth)."""

    plot: int
    lane: int  # lane index inside the plot; -1 / n_lanes for the open side of the outer rows
    lateral_offset: float  # [m] signed distance from the lane centre, positive to the left (+y)
    heading: float  # [rad] direction of the lane at this point
    depth: float  # [m] distance to the nearer row end, > 0 inside the rows
    in_row: bool  # between two rows of this plot and inside their length


class Site(NamedTuple):
    """Everything the world and the sensors need to know about one point of the field."""

    lane: LanePosition | None  # None beside every plot
    terrain: Terrain
    exposure: float  # [-] canopy exposure for GNSS in [0, 1]
    clutter: float  # [-] LiDAR leaf clutter level in [0, 1]


class Field:
    """A generated field: stalk arrays, plot geometry, terrain and canopy queries."""

    #: The processes' streams (:data:`cropnav_gym.streams.STREAMS`): the planting, the random
    #: terrain patches.
    STREAMS = ("field.planting", "field.terrain")

    def __init__(self, spec: FieldSpec, rng: np.random.Generator) -> None:
        """Plants the field.

        Args:
            spec: The field's parameters.
            rng: The field's generator: one draw of it roots the streams of the planting and
                of the random terrain patches (:attr:`STREAMS`).
        """
        self.spec = spec
        self.plots = self._layout(spec)
        planting, terrain = split(rng, self.STREAMS)
        centres, radii, row_ids = self._plant(spec, self.plots, planting)
        self.centres = centres  # (n, 2) stalk positions [m]
        self.radii = radii  # (n,) stalk radii [m]
        self.row_ids = row_ids  # (n,) global row index
        self.patches = spec.terrain_patches + self._random_patches(spec, terrain)
        margin = spec.headland
        self.bounds = (
            min(p.x0 for p in self.plots) - margin,
            min(p.y0 for p in self.plots) - margin - self._max_offset(),
            max(p.x1 for p in self.plots) + margin,
            max(p.y1 for p in self.plots) + margin + self._max_offset(),
        )
        self._grid = _StalkGrid(centres, cell=4.0)

    @staticmethod
    def _layout(spec: FieldSpec) -> list[Plot]:
        plots = []
        y0 = 0.0
        for n_rows in spec.rows_per_plot:
            plots.append(
                Plot(
                    x0=0.0,
                    x1=spec.row_length,
                    y0=y0,
                    n_rows=n_rows,
                    spacing=spec.row_spacing,
                    curve=spec.curve,
                    amplitude=spec.curve_amplitude,
                    wavelength=spec.curve_wavelength,
                    radius=spec.curve_radius,
                )
            )
            y0 += (n_rows - 1) * spec.row_spacing + spec.plot_gap
        return plots

    def _max_offset(self) -> float:
        xs = np.linspace(self.plots[0].x0, self.plots[0].x1, 64)
        return float(np.max(np.abs(self.plots[0].offset(xs))))

    @staticmethod
    def _plant(
        spec: FieldSpec, plots: list[Plot], rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        length = spec.row_length
        n_seeds = int(length / spec.plant_spacing) + 1
        along = np.arange(n_seeds) * spec.plant_spacing
        all_xy, all_r, all_row = [], [], []
        row_index = 0
        given: dict[int, list[RowGap]] = {}
        for gap in spec.row_gaps:
            given.setdefault(gap.row, []).append(gap)
        for plot in plots:
            for j in range(plot.n_rows):
                s = (
                    along + rng.normal(0.0, spec.plant_jitter, n_seeds)
                    if spec.plant_jitter
                    else along
                )
                keep = rng.random(n_seeds) < spec.emergence
                keep &= (s >= 0.0) & (s <= length)
                n_gaps = rng.poisson(spec.long_gap_rate * length)
                if n_gaps:
                    starts = rng.uniform(0.0, length, n_gaps)
                    ends = starts + rng.uniform(spec.long_gap_min, spec.long_gap_max, n_gaps)
                    for a, b in zip(starts, ends, strict=True):
                        keep &= (s < a) | (s > b)
                s = np.sort(s[keep])  # along the row: neighbours are neighbours in the arrays
                x = plot.x0 + s
                y = plot.y0 + j * plot.spacing + plot.offset(x)
                y = y + rng.normal(0.0, spec.lateral_jitter, s.size)
                r = spec.stalk_radius + rng.normal(0.0, spec.stalk_radius_std, s.size)
                r = np.clip(r, 0.4 * spec.stalk_radius, 2.0 * spec.stalk_radius)
                # the given gaps last, after every draw of the row: the draws, and so every
                # other stalk of the seed's field, are those of the field without them
                if row_index in given:
                    planted = np.ones(s.size, bool)
                    for gap in given[row_index]:
                        planted &= (s < gap.start) | (s > gap.end)
                    x, y, r = x[planted], y[planted], r[planted]
                all_xy.append(np.column_stack([x, y]))
                all_r.append(r)
                all_row.append(np.full(r.size, row_index))
                row_index += 1
        return (
            np.concatenate(all_xy).astype(np.float64),
            np.concatenate(all_r).astype(np.float64),
            np.concatenate(all_row).astype(np.int32),
        )

    def _random_patches(
        self, spec: FieldSpec, rng: np.random.Generator
    ) -> tuple[TerrainPatch, ...]:
        patches = []
        for _ in range(spec.random_patches):
            plot = self.plots[int(rng.integers(len(self.plots)))]
            end = plot.x0 if rng.random() < 0.5 else plot.x1
            side = -1.0 if end == plot.x0 else 1.0
            x = end + side * rng.uniform(0.5, spec.headland - 0.5)
            y = rng.uniform(plot.y0, plot.y1)
            kind = spec.random_patch_kinds[int(rng.integers(len(spec.random_patch_kinds)))]
            radius = rng.uniform(*spec.random_patch_radius)
            patches.append(TerrainPatch(kind=kind, x=float(x), y=float(y), radius=float(radius)))
        return tuple(patches)

    @property
    def n_stalks(self) -> int:
        return int(self.centres.shape[0])

    def lane_position(self, x: float, y: float) -> LanePosition | None:
        """Lane, lateral offset and depth of a point, or None when it is beside every plot."""
        for index, plot in enumerate(self.plots):
            yc = y - float(plot.offset(x))
            low = plot.y0 - plot.spacing
            high = plot.y1 + plot.spacing
            if not low <= yc <= high:
                continue
            lane = math.floor((yc - plot.y0) / plot.spacing)
            centre = plot.y0 + (lane + 0.5) * plot.spacing
            slope = plot.slope(x)
            heading = math.atan(slope)
            depth = min(x - plot.x0, plot.x1 - x)
            in_row = depth > 0.0 and 0 <= lane < plot.n_lanes
            return LanePosition(
                plot=index,
                lane=lane,
                lateral_offset=(yc - centre) * math.cos(heading),
                heading=heading,
                depth=depth,
                in_row=in_row,
            )
        return None

    def site(self, x: float, y: float) -> Site:
        """Lane position, terrain, canopy exposure and clutter at (x, y), in one lookup."""
        spec = self.spec
        pos = self.lane_position(x, y)
        between = pos is not None and 0 <= pos.lane < self.plots[pos.plot].n_lanes
        terrain = None
        for patch in self.patches:
            if (x - patch.x) ** 2 + (y - patch.y) ** 2 <= patch.radius**2:
                terrain = TERRAINS[patch.kind]
                break
        if terrain is None:
            in_plot = between and pos is not None and pos.depth > 0.0
            terrain = TERRAINS[spec.plot_terrain if in_plot else spec.headland_terrain]
        if pos is None:
            return Site(None, terrain, 0.0, 0.0)
        # GNSS multipath grows with depth into the rows (saturating over canopy_ramp); the
        # outer rows' open sides count too, with one row of leaves between robot and sky
        exposure = spec.canopy_closure * min(1.0, max(pos.depth, 0.0) / spec.canopy_ramp)
        if not between:
            exposure *= 0.5
        elif pos.depth < 0.0:
            # in the headland the crop stands as a wall of canopy_height beside the robot; it
            # hides the fraction atan(h/d)/π of the sky at distance d (half of it at the wall)
            exposure = spec.canopy_closure * math.atan2(spec.canopy_height, -pos.depth) / math.pi
        # leaves reach the LiDAR from half a metre before the row ends
        clutter = spec.canopy_closure * min(1.0, max(pos.depth + 0.5, 0.0) / 1.5)
        return Site(pos, terrain, exposure, clutter)

    def exposure(self, x: float, y: float) -> float:
        """Canopy exposure in [0, 1] for GNSS: grows with depth into the rows and with closure;
        in the headlands, with nearness to the crop's wall."""
        return self.site(x, y).exposure

    def clutter(self, x: float, y: float) -> float:
        """LiDAR leaf-clutter level in [0, 1]: canopy closure where leaves surround the robot."""
        return self.site(x, y).clutter

    def terrain_at(self, x: float, y: float) -> Terrain:
        return self.site(x, y).terrain

    def inside(self, x: float, y: float, margin: float = 0.0) -> bool:
        xmin, ymin, xmax, ymax = self.bounds
        return xmin - margin <= x <= xmax + margin and ymin - margin <= y <= ymax + margin

    def stalks_near(self, x: float, y: float, radius: float) -> np.ndarray:
        """Indices of the stalks within ``radius`` of (x, y)."""
        idx = self._grid.query_box(x - radius, y - radius, x + radius, y + radius)
        if idx.size == 0:
            return idx
        d = self.centres[idx] - (x, y)
        return idx[np.einsum("ij,ij->i", d, d) <= radius * radius]

    def lane_ends(self, plot: int, lane: int, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """Points on the lane centre ``margin`` outside the start (x0) and end (x1) of the rows."""
        p = self.plots[plot]
        start = np.array([p.x0 - margin, p.lane_centre_y(lane, p.x0)])
        end = np.array([p.x1 + margin, p.lane_centre_y(lane, p.x1)])
        return start, end


@dataclass
class _StalkGrid:
    """Uniform grid over the stalks: a box query touches one contiguous slice per grid row."""

    centres: np.ndarray
    cell: float
    origin: tuple[float, float] = field(init=False)
    shape: tuple[int, int] = field(init=False)
    order: np.ndarray = field(init=False)
    starts: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if self.centres.size == 0:
            self.origin, self.shape = (0.0, 0.0), (1, 1)
            self.order = np.zeros(0, dtype=np.int64)
            self.starts = np.zeros(2, dtype=np.int64)
            return
        lo = self.centres.min(axis=0)
        hi = self.centres.max(axis=0)
        self.origin = (float(lo[0]), float(lo[1]))
        nx = int((hi[0] - lo[0]) // self.cell) + 1
        ny = int((hi[1] - lo[1]) // self.cell) + 1
        self.shape = (nx, ny)
        ix = ((self.centres[:, 0] - lo[0]) // self.cell).astype(np.int64)
        iy = ((self.centres[:, 1] - lo[1]) // self.cell).astype(np.int64)
        keys = iy * nx + ix
        self.order = np.argsort(keys, kind="stable")
        self.starts = np.searchsorted(keys[self.order], np.arange(nx * ny + 1))

    def query_box(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        nx, ny = self.shape
        ox, oy = self.origin
        ix0 = max(int((xmin - ox) // self.cell), 0)
        ix1 = min(int((xmax - ox) // self.cell), nx - 1)
        iy0 = max(int((ymin - oy) // self.cell), 0)
        iy1 = min(int((ymax - oy) // self.cell), ny - 1)
        if ix0 > ix1 or iy0 > iy1:
            return np.zeros(0, dtype=np.int64)
        parts = [
            self.order[self.starts[iy * nx + ix0] : self.starts[iy * nx + ix1 + 1]]
            for iy in range(iy0, iy1 + 1)
        ]
        return np.concatenate(parts)
