"""Top-down rendering of the field, the robot and its sensors with pygame.

The view is ``view_size`` metres across, centred on the robot, north up. pygame is imported when
a :class:`Renderer` is built, so environments that never render never touch it. ``rgb_array``
draws to an off-screen Surface only; ``human`` opens a window and, on a Linux server without a
display, falls back to SDL's dummy video driver instead of failing.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cropnav_gym.errors import require_extra

if TYPE_CHECKING:
    import pygame

    from cropnav_gym.sim.field import Field, Plot

RGB = tuple[int, int, int]


def _terrain_colours() -> dict[str, RGB]:
    return {
        "soil": (118, 94, 68),
        "grass": (98, 124, 70),
        "wet_grass": (76, 106, 82),
        "gravel": (146, 142, 132),
        "mud": (84, 66, 52),
    }


@dataclass(frozen=True)
class Palette:
    """Colours of the top-down view (RGB, 0–255): muted ground, distinct overlays."""

    terrain: dict[str, RGB] = field(default_factory=_terrain_colours)
    stalk: RGB = (206, 222, 112)
    canopy: RGB = (70, 104, 52)  # leaves along the rows, blended into the ground by closure
    mission: RGB = (86, 168, 240)
    reference: RGB = (236, 92, 206)
    lidar: RGB = (240, 64, 48)
    gnss: RGB = (255, 210, 40)
    robot: RGB = (240, 240, 232)
    robot_edge: RGB = (34, 34, 34)
    hud_text: RGB = (240, 240, 240)
    hud_back: tuple[int, int, int, int] = (18, 20, 16, 170)
    beam_alpha: int = 70  # [0–255] opacity of the faint LiDAR beams
    modes: dict[str, RGB] = field(
        default_factory=lambda: {
            "in-row": (70, 160, 90),
            "out-row": (70, 130, 200),
            "recovery": (214, 70, 60),
        }
    )
    mode_other: RGB = (120, 120, 120)


PALETTE = Palette()


def _points(name: str, value: object) -> np.ndarray:
    """``value`` as a float (k, 2) array; an empty input gives (0, 2)."""
    array = np.asarray(value, dtype=np.float64)
    if array.size == 0:
        return np.zeros((0, 2))
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name}: expected a (k, 2) array of points, got shape {array.shape}")
    return array


@dataclass
class RenderFrame:
    """What one rendered frame shows, besides the field (world frame, metres, radians)."""

    pose: tuple[float, float, float]  # robot body centre x, y [m], heading θ [rad] CCW from +x
    robot_size: tuple[float, float]  # chassis length, width [m]
    lidar_origin: tuple[float, float]  # [m] sensor position
    lidar_points: np.ndarray  # (k, 2) [m] LiDAR hit points (may be empty)
    gnss: tuple[float, float] | None  # [m] latest GNSS fix, or None
    gnss_std: float  # [m] its reported std
    mission: np.ndarray  # (m, 2) [m] mission path polyline (start point + waypoints)
    progress_point: tuple[float, float]  # [m] the robot's projection on the mission path
    time: float  # [s] simulated time
    distance: float  # [m] distance driven
    contacts: int  # plant contacts so far
    interventions: int  # interventions so far
    mode: str | None = None  # navigation mode an agent reports ("in-row", "out-row", "recovery")
    reference: np.ndarray | None = None  # (n, 2) [m] reference path an agent is tracking

    def __post_init__(self) -> None:
        self.lidar_points = _points("lidar_points", self.lidar_points)
        self.mission = _points("mission", self.mission)
        if self.reference is not None:
            self.reference = _points("reference", self.reference)
        if len(self.pose) != 3 or not all(math.isfinite(v) for v in self.pose):
            raise ValueError(f"pose: expected finite (x, y, theta), got {self.pose!r}")
        if len(self.robot_size) != 2 or not all(v > 0.0 for v in self.robot_size):
            raise ValueError(
                f"robot_size: expected positive (length, width), got {self.robot_size!r}"
            )


def _clip_segments(
    starts: np.ndarray, ends: np.ndarray, box: tuple[float, float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Liang–Barsky clipping of segments to an axis-aligned box; returns the visible parts."""
    xmin, ymin, xmax, ymax = box
    delta = ends - starts
    t0 = np.zeros(len(starts))
    t1 = np.ones(len(starts))
    keep = np.ones(len(starts), dtype=bool)
    for p, q in (
        (-delta[:, 0], starts[:, 0] - xmin),
        (delta[:, 0], xmax - starts[:, 0]),
        (-delta[:, 1], starts[:, 1] - ymin),
        (delta[:, 1], ymax - starts[:, 1]),
    ):
        parallel = p == 0.0
        keep &= ~(parallel & (q < 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(parallel, 0.0, q / np.where(parallel, 1.0, p))
        t0 = np.where(~parallel & (p < 0.0), np.maximum(t0, ratio), t0)
        t1 = np.where(~parallel & (p > 0.0), np.minimum(t1, ratio), t1)
    keep &= t0 <= t1
    starts, delta, t0, t1 = starts[keep], delta[keep], t0[keep], t1[keep]
    return starts + t0[:, None] * delta, starts + t1[:, None] * delta


class Renderer:
    """Draws a :class:`RenderFrame` over a :class:`~cropnav_gym.sim.field.Field`, top-down."""

    metadata_fps: int = 10

    def __init__(
        self, render_mode: str, width: int = 640, height: int = 640, view_size: float = 12.0
    ) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode: must be 'rgb_array' or 'human', got {render_mode!r}")
        if not (16 <= width <= 8192 and 16 <= height <= 8192):
            raise ValueError(f"width, height: must be in [16, 8192] px, got {width} x {height}")
        if not (math.isfinite(view_size) and view_size > 0.0):
            raise ValueError(f"view_size: must be a positive number of metres, got {view_size!r}")
        self.render_mode = render_mode
        self.width = int(width)
        self.height = int(height)
        self.view_size = float(view_size)
        self.scale = self.width / self.view_size  # [px/m]
        self.palette = PALETTE
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        require_extra("pygame", "rendering (render_mode)")
        import pygame

        self._pg = pygame
        self._canvas = pygame.Surface((self.width, self.height))
        self._overlay = pygame.Surface((self.width, self.height), pygame.SRCALPHA)
        self._font = self._load_font(max(12, round(self.width / 36)))
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        self._centre = (0.0, 0.0)

    def _load_font(self, size: int) -> pygame.font.Font | None:
        """The font bundled with pygame, or None where pygame was built without SDL_ttf."""
        pg = self._pg
        try:
            pg.font.init()
            return pg.font.Font(None, size)
        except (pg.error, NotImplementedError, OSError, ImportError):
            return None

    def render(self, field: Field, frame: RenderFrame) -> np.ndarray | None:
        """Draw a frame: a (height, width, 3) uint8 image for ``rgb_array``, None for ``human``."""
        x, y, _ = frame.pose
        self._centre = (float(x), float(y))
        half_w = 0.5 * self.width / self.scale
        half_h = 0.5 * self.height / self.scale
        view = (x - half_w, y - half_h, x + half_w, y + half_h)
        self._overlay.fill((0, 0, 0, 0))
        self._draw_ground(field, view)
        self._draw_stalks(field, math.hypot(half_w, half_h))
        self._draw_path(frame.mission, self.palette.mission, view, width=2, vertices=True)
        if frame.reference is not None:
            self._draw_path(frame.reference, self.palette.reference, view, width=2)
        self._draw_progress(frame.progress_point)
        self._draw_beams(frame)
        self._draw_gnss_std(frame)
        self._canvas.blit(self._overlay, (0, 0))
        self._draw_lidar_points(frame.lidar_points, view)
        self._draw_robot(frame)
        self._draw_gnss_cross(frame)
        self._draw_scale_bar()
        self._draw_hud(frame)
        if self.render_mode == "human":
            self._show()
            return None
        pixels = self._pg.image.tobytes(self._canvas, "RGB")
        return np.frombuffer(bytearray(pixels), dtype=np.uint8).reshape(self.height, self.width, 3)

    def close(self) -> None:
        """Close the window, if one is open; safe to call more than once."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
            self._clock = None

    def _show(self) -> None:
        pg = self._pg
        if self._window is None:
            headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
            # macOS and Windows have displays without these variables
            if headless and sys.platform not in ("darwin", "win32"):
                os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            pg.display.init()
            pg.display.set_caption("cropnav-gym")
            self._window = pg.display.set_mode((self.width, self.height))
            self._clock = pg.time.Clock()
        pg.event.pump()
        self._window.blit(self._canvas, (0, 0))
        pg.display.flip()
        assert self._clock is not None
        self._clock.tick(self.metadata_fps)

    def _to_px(self, xy: np.ndarray) -> np.ndarray:
        """World (k, 2) [m] -> pixel (k, 2) float coordinates; image y grows downwards."""
        px = np.empty_like(xy, dtype=np.float64)
        px[:, 0] = 0.5 * self.width + (xy[:, 0] - self._centre[0]) * self.scale
        px[:, 1] = 0.5 * self.height - (xy[:, 1] - self._centre[1]) * self.scale
        return px

    def _point_px(self, x: float, y: float) -> tuple[int, int]:
        px = self._to_px(np.array([[x, y]], dtype=np.float64))[0]
        return round(px[0]), round(px[1])

    def _draw_ground(self, field: Field, view: tuple[float, float, float, float]) -> None:
        pg = self._pg
        colours = self.palette.terrain
        xmin, ymin, xmax, ymax = view
        self._canvas.fill(colours[field.spec.headland_terrain])
        pad = 1.0  # [m] draw a little past the view so polygon edges never show
        for plot in field.plots:
            x_lo, x_hi = max(plot.x0, xmin - pad), min(plot.x1, xmax + pad)
            if x_lo >= x_hi:
                continue
            xs = np.linspace(x_lo, x_hi, 2 if plot.curve == "straight" else 48)
            offset = np.asarray(plot.offset(xs), dtype=np.float64)
            lower = plot.y0 + offset
            upper = plot.y1 + offset
            if upper.max() < ymin - pad or lower.min() > ymax + pad:
                continue
            outline = np.concatenate(
                [np.column_stack([xs, lower]), np.column_stack([xs[::-1], upper[::-1]])]
            )
            pg.draw.polygon(self._canvas, colours[field.spec.plot_terrain], self._to_px(outline))
            self._draw_canopy(field, plot, xs, offset, (ymin - pad, ymax + pad))
        cx, cy = self._centre
        half_w, half_h = 0.5 * (xmax - xmin), 0.5 * (ymax - ymin)
        for patch in field.patches:
            gap_x = max(abs(patch.x - cx) - half_w, 0.0)
            gap_y = max(abs(patch.y - cy) - half_h, 0.0)
            if gap_x * gap_x + gap_y * gap_y > patch.radius * patch.radius:
                continue
            far_x = abs(patch.x - cx) + half_w
            far_y = abs(patch.y - cy) + half_h
            if far_x * far_x + far_y * far_y <= patch.radius * patch.radius:
                self._canvas.fill(colours[patch.kind])  # the patch covers the whole view
                continue
            centre = self._point_px(patch.x, patch.y)
            pg.draw.circle(self._canvas, colours[patch.kind], centre, patch.radius * self.scale)

    def _draw_canopy(
        self,
        field: Field,
        plot: Plot,
        xs: np.ndarray,
        offset: np.ndarray,
        y_range: tuple[float, float],
    ) -> None:
        """Leaf bands along the rows; wider and darker as the canopy closes."""
        closure = field.spec.canopy_closure
        if closure <= 0.0:
            return
        band = (0.08 + 0.3 * closure) * plot.spacing  # [m]
        ground = np.asarray(self.palette.terrain[field.spec.plot_terrain], dtype=float)
        leaves = np.asarray(self.palette.canopy, dtype=float)
        colour = tuple(int(c) for c in np.rint(ground + (0.35 + 0.5 * closure) * (leaves - ground)))
        low = math.floor((y_range[0] - offset.max() - plot.y0) / plot.spacing)
        high = math.ceil((y_range[1] - offset.min() - plot.y0) / plot.spacing)
        width = max(round(band * self.scale), 1)
        for row in range(max(low, 0), min(high, plot.n_rows - 1) + 1):
            line = np.column_stack([xs, plot.y0 + row * plot.spacing + offset])
            self._pg.draw.lines(self._canvas, colour, False, self._to_px(line), width)

    def _draw_stalks(self, field: Field, view_radius: float) -> None:
        index = field.stalks_near(*self._centre, view_radius + 0.1)
        if index.size == 0:
            return
        centres = np.rint(self._to_px(field.centres[index])).astype(np.int64)
        # pygame draws nothing under a 1 px radius; 2 cm stalks are ≈ 1 px at the default zoom
        radii = np.maximum(field.radii[index] * self.scale, 1.0)
        circle = self._pg.draw.circle
        colour = self.palette.stalk
        canvas = self._canvas
        for (u, v), r in zip(centres.tolist(), radii.tolist(), strict=True):
            circle(canvas, colour, (u, v), r)

    def _draw_path(
        self,
        path: np.ndarray,
        colour: RGB,
        view: tuple[float, float, float, float],
        width: int,
        vertices: bool = False,
    ) -> None:
        if len(path) < 2:
            return
        pg = self._pg
        pad = 0.5  # [m]
        box = (view[0] - pad, view[1] - pad, view[2] + pad, view[3] + pad)
        starts, ends = _clip_segments(path[:-1], path[1:], box)
        if len(starts):
            a = self._to_px(starts).tolist()
            b = self._to_px(ends).tolist()
            for p, q in zip(a, b, strict=True):
                pg.draw.line(self._canvas, colour, p, q, width)
        if vertices:
            inside = self._inside(path[1:], view)
            for u, v in np.rint(self._to_px(path[1:][inside])).astype(int).tolist():
                pg.draw.circle(self._canvas, colour, (u, v), 5)
                pg.draw.circle(self._canvas, self.palette.robot_edge, (u, v), 5, 1)

    @staticmethod
    def _inside(points: np.ndarray, view: tuple[float, float, float, float]) -> np.ndarray:
        xmin, ymin, xmax, ymax = view
        return (
            (points[:, 0] >= xmin)
            & (points[:, 0] <= xmax)
            & (points[:, 1] >= ymin)
            & (points[:, 1] <= ymax)
        )

    def _draw_progress(self, point: tuple[float, float]) -> None:
        centre = self._point_px(*point)
        self._pg.draw.circle(self._canvas, self.palette.mission, centre, 6, 2)

    def _draw_beams(self, frame: RenderFrame) -> None:
        points = frame.lidar_points
        if len(points) == 0:
            return
        picks = points[np.unique(np.linspace(0, len(points) - 1, min(len(points), 24)).astype(int))]
        origin = self._to_px(np.asarray([frame.lidar_origin], dtype=np.float64))[0].tolist()
        colour = (*self.palette.lidar, self.palette.beam_alpha)
        for end in self._to_px(picks).tolist():
            self._pg.draw.line(self._overlay, colour, origin, end, 1)

    def _draw_lidar_points(
        self, points: np.ndarray, view: tuple[float, float, float, float]
    ) -> None:
        if len(points) == 0:
            return
        visible = np.rint(self._to_px(points[self._inside(points, view)])).astype(int)
        circle = self._pg.draw.circle
        colour = self.palette.lidar
        for u, v in visible.tolist():
            circle(self._canvas, colour, (u, v), 2)

    def _draw_gnss_std(self, frame: RenderFrame) -> None:
        if frame.gnss is None:
            return
        centre = self._point_px(*frame.gnss)
        radius = max(frame.gnss_std * self.scale, 3.0) if math.isfinite(frame.gnss_std) else 3.0
        radius = min(radius, 4.0 * max(self.width, self.height))
        self._pg.draw.circle(self._overlay, (*self.palette.gnss, 40), centre, radius)
        self._pg.draw.circle(self._overlay, (*self.palette.gnss, 170), centre, radius, 1)

    def _draw_gnss_cross(self, frame: RenderFrame) -> None:
        if frame.gnss is None:
            return
        pg = self._pg
        u, v = self._point_px(*frame.gnss)
        arm = 7
        for colour, width in ((self.palette.robot_edge, 4), (self.palette.gnss, 2)):
            pg.draw.line(self._canvas, colour, (u - arm, v), (u + arm, v), width)
            pg.draw.line(self._canvas, colour, (u, v - arm), (u, v + arm), width)

    def _draw_robot(self, frame: RenderFrame) -> None:
        pg = self._pg
        x, y, theta = frame.pose
        length, width = frame.robot_size
        c, s = math.cos(theta), math.sin(theta)
        rotation = np.array([[c, -s], [s, c]])
        half_l, half_w = 0.5 * length, 0.5 * width
        body = np.array(
            [[half_l, half_w], [-half_l, half_w], [-half_l, -half_w], [half_l, -half_w]]
        )
        # the heading mark fills the front third, leaving the body centre in the chassis colour
        arrow = np.array(
            [[0.92 * half_l, 0.0], [0.3 * half_l, 0.6 * half_w], [0.3 * half_l, -0.6 * half_w]]
        )
        body_px = self._to_px(body @ rotation.T + (x, y))
        arrow_px = self._to_px(arrow @ rotation.T + (x, y))
        pg.draw.polygon(self._canvas, self.palette.robot, body_px)
        pg.draw.polygon(self._canvas, self.palette.robot_edge, body_px, 2)
        pg.draw.polygon(self._canvas, self.palette.robot_edge, arrow_px)

    def _draw_scale_bar(self) -> None:
        pg = self._pg
        # the longest of 1, 2, 5 × 10^k metres that fits in a fifth of the view
        target = self.view_size / 5.0
        decade = 10.0 ** math.floor(math.log10(target))
        metres = max(m * decade for m in (1.0, 2.0, 5.0) if m * decade <= target)
        length = round(metres * self.scale)
        left, base = 12, self.height - 14
        colour = self.palette.hud_text
        pg.draw.line(self._canvas, colour, (left, base), (left + length, base), 2)
        pg.draw.line(self._canvas, colour, (left, base - 5), (left, base), 2)
        pg.draw.line(self._canvas, colour, (left + length, base - 5), (left + length, base), 2)
        if self._font is not None:
            label = self._font.render(f"{metres:g} m", True, colour)
            self._canvas.blit(label, (left + length + 6, base - label.get_height() + 3))

    def _draw_hud(self, frame: RenderFrame) -> None:
        if self._font is None:
            return
        pg = self._pg
        text = (
            f"t {frame.time:7.1f} s    driven {frame.distance:7.1f} m    "
            f"contacts {frame.contacts}    interventions {frame.interventions}"
        )
        label = self._font.render(text, True, self.palette.hud_text)
        bar_height = label.get_height() + 8
        bar = pg.Surface((self.width, bar_height), pg.SRCALPHA)
        bar.fill(self.palette.hud_back)
        self._canvas.blit(bar, (0, 0))
        self._canvas.blit(label, (8, 4))
        if frame.mode:
            badge = self._font.render(frame.mode, True, self.palette.hud_text)
            colour = self.palette.modes.get(frame.mode, self.palette.mode_other)
            rect = pg.Rect(0, 0, badge.get_width() + 14, bar_height - 6)
            rect.topright = (self.width - 6, 3)
            pg.draw.rect(self._canvas, colour, rect, border_radius=6)
            self._canvas.blit(badge, badge.get_rect(center=rect.center))
