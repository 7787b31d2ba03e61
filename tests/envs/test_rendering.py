"""Top-down renderer: image contract, what is drawn where, headless human mode."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from cropnav_gym.envs.rendering import PALETTE, Renderer, RenderFrame
from cropnav_gym.sim.field import Field, FieldSpec, TerrainPatch

WIDTH = HEIGHT = 640
VIEW = 12.0  # [m]
SCALE = WIDTH / VIEW  # [px/m]
HEADLAND = (-4.0, -3.0)  # [m] a spot south-west of the rows of the default field, on grass

pytestmark = pytest.mark.usefixtures("headless")


@pytest.fixture(scope="module")
def field() -> Field:
    return Field(FieldSpec(), np.random.default_rng(0))


def make_frame(x: float, y: float, theta: float = 0.0, **overrides: object) -> RenderFrame:
    far = (x + 500.0, y + 500.0)  # keeps the progress ring out of view unless a test wants it
    values: dict[str, object] = {
        "pose": (x, y, theta),
        "robot_size": (0.508, 0.353),
        "lidar_origin": (x, y),
        "lidar_points": np.zeros((0, 2)),
        "gnss": None,
        "gnss_std": 0.02,
        "mission": np.array([far, (far[0] + 1.0, far[1])]),
        "progress_point": far,
        "time": 12.5,
        "distance": 3.25,
        "contacts": 2,
        "interventions": 1,
    }
    values.update(overrides)
    return RenderFrame(**values)  # type: ignore[arg-type]


def pixel(x: float, y: float, centre: tuple[float, float]) -> tuple[int, int]:
    """(row, column) of the image pixel that holds world point (x, y), robot at the centre."""
    column = 0.5 * WIDTH + (x - centre[0]) * SCALE
    row = 0.5 * HEIGHT - (y - centre[1]) * SCALE
    return math.floor(row), math.floor(column)


def near(
    image: np.ndarray, row: int, column: int, colour: tuple[int, int, int], reach: int = 1
) -> bool:
    """Whether ``colour`` appears within ``reach`` px of (row, column)."""
    window = image[row - reach : row + reach + 1, column - reach : column + reach + 1]
    return bool(np.any(np.all(window == np.asarray(colour, dtype=np.uint8), axis=-1)))


def test_rgb_array_shape_and_dtype(field: Field) -> None:
    image = Renderer("rgb_array", width=320, height=200).render(field, make_frame(*HEADLAND))
    assert isinstance(image, np.ndarray)
    assert image.shape == (200, 320, 3)
    assert image.dtype == np.uint8
    assert image.std() > 0.0


@pytest.mark.parametrize("theta", [0.0, 1.0, math.pi, -2.2])
def test_robot_at_image_centre(field: Field, theta: float) -> None:
    image = Renderer("rgb_array").render(field, make_frame(*HEADLAND, theta=theta))
    assert tuple(image[HEIGHT // 2, WIDTH // 2]) == PALETTE.robot
    # a metre away from the 0.5 m chassis there is ground, not robot
    row, column = pixel(HEADLAND[0] + 1.0, HEADLAND[1], HEADLAND)
    assert tuple(image[row, column]) == PALETTE.terrain["grass"]


def test_stalk_directly_north_is_drawn(field: Field) -> None:
    stalk = int(np.argmin(np.abs(field.centres[:, 0] - 45.0) + 10.0 * (field.row_ids != 3)))
    sx, sy = field.centres[stalk]
    robot = (float(sx), float(sy) - 2.0)
    image = Renderer("rgb_array", view_size=VIEW).render(field, make_frame(*robot))
    row, column = pixel(sx, sy, robot)
    assert column == WIDTH // 2
    assert row == math.floor(HEIGHT / 2 - 2.0 * SCALE)
    assert tuple(image[row, column]) == PALETTE.stalk
    # mid-lane, a third of a row spacing beside the stalk, there is no plant
    row, column = pixel(sx, sy + 0.38, robot)
    assert tuple(image[row, column]) != PALETTE.stalk


def test_ground_colours(field: Field) -> None:
    spec = FieldSpec(terrain_patches=(TerrainPatch("mud", HEADLAND[0] + 3.0, HEADLAND[1], 0.8),))
    patched = Field(spec, np.random.default_rng(0))
    lane_y = patched.plots[0].lane_centre_y(1, 0.0)
    robot = (0.5, lane_y - 4.0)
    image = Renderer("rgb_array").render(patched, make_frame(*robot))
    row, column = pixel(3.0, patched.plots[0].lane_centre_y(1, 3.0), robot)
    assert tuple(image[row, column]) == PALETTE.terrain["soil"]  # mid-lane, inside the plot
    row, column = pixel(-3.0, lane_y, robot)
    assert tuple(image[row, column]) == PALETTE.terrain["grass"]  # the headland
    image = Renderer("rgb_array").render(patched, make_frame(*HEADLAND))
    row, column = pixel(HEADLAND[0] + 3.0, HEADLAND[1], HEADLAND)
    assert tuple(image[row, column]) == PALETTE.terrain["mud"]


def test_mission_drawn_where_expected(field: Field) -> None:
    x, y = HEADLAND
    mission = np.array([[x - 5.0, y + 1.5], [x + 5.0, y + 1.5]])
    image = Renderer("rgb_array").render(field, make_frame(x, y, mission=mission))
    for along in (-4.0, -1.0, 2.0, 4.5):
        row, column = pixel(x + along, y + 1.5, HEADLAND)
        assert near(image, row, column, PALETTE.mission)
    row, column = pixel(x + 2.0, y + 2.5, HEADLAND)
    assert not near(image, row, column, PALETTE.mission, reach=3)


def test_reference_drawn_where_expected(field: Field) -> None:
    x, y = HEADLAND
    reference = np.array([[x, y - 1.0], [x + 3.0, y - 2.0]])
    image = Renderer("rgb_array").render(field, make_frame(x, y, reference=reference))
    row, column = pixel(x + 1.5, y - 1.5, HEADLAND)
    assert near(image, row, column, PALETTE.reference)


def test_lidar_points_drawn_where_expected(field: Field) -> None:
    x, y = HEADLAND
    hits = np.array([[x + 3.0, y], [x - 2.0, y + 1.0], [x + 0.5, y - 4.0]])
    image = Renderer("rgb_array").render(field, make_frame(x, y, lidar_points=hits))
    for hx, hy in hits:
        row, column = pixel(hx, hy, HEADLAND)
        assert tuple(image[row, column]) == PALETTE.lidar
    row, column = pixel(x + 3.0, y + 1.0, HEADLAND)
    assert not near(image, row, column, PALETTE.lidar, reach=3)


def test_gnss_fix_drawn_as_cross(field: Field) -> None:
    x, y = HEADLAND
    fix = (x + 2.0, y - 2.0)
    image = Renderer("rgb_array").render(field, make_frame(x, y, gnss=fix, gnss_std=0.3))
    row, column = pixel(*fix, HEADLAND)
    assert near(image, row, column, PALETTE.gnss)
    without = Renderer("rgb_array").render(field, make_frame(x, y))
    assert not near(without, row, column, PALETTE.gnss, reach=3)


def test_hud_and_mode_change_the_image(field: Field) -> None:
    renderer = Renderer("rgb_array")
    plain = renderer.render(field, make_frame(*HEADLAND))
    labelled = renderer.render(field, make_frame(*HEADLAND, mode="recovery"))
    assert not np.array_equal(plain, labelled)
    top_right = labelled[:20, -80:]
    assert np.any(
        np.all(top_right == np.asarray(PALETTE.modes["recovery"], dtype=np.uint8), axis=-1)
    )


def test_renders_without_fonts(field: Field, monkeypatch: pytest.MonkeyPatch) -> None:
    import pygame

    def no_font(*args: object, **kwargs: object) -> None:
        raise pygame.error("no fonts here")

    monkeypatch.setattr(pygame.font, "Font", no_font)
    image = Renderer("rgb_array").render(field, make_frame(*HEADLAND, mode="in-row"))
    assert image.shape == (HEIGHT, WIDTH, 3)


def test_rgb_array_opens_no_window(field: Field) -> None:
    import pygame

    was_open = pygame.display.get_init()
    renderer = Renderer("rgb_array")
    renderer.render(field, make_frame(*HEADLAND))
    renderer.close()
    assert pygame.display.get_init() == was_open


def test_human_mode_headless(field: Field) -> None:
    renderer = Renderer("human", width=320, height=240)
    for step in range(2):
        assert renderer.render(field, make_frame(*HEADLAND, theta=0.1 * step)) is None
    renderer.close()
    renderer.close()


def test_rendering_leaves_field_and_frame_unchanged(field: Field) -> None:
    centres, radii = field.centres.copy(), field.radii.copy()
    patches, bounds, plots = field.patches, field.bounds, list(field.plots)
    hits = np.array([[1.0, 0.4], [2.0, 0.5]])
    frame = make_frame(1.0, 0.38, lidar_points=hits.copy(), gnss=(1.1, 0.3), mode="in-row")
    renderer = Renderer("rgb_array")
    first = renderer.render(field, frame)
    second = renderer.render(field, frame)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(field.centres, centres)
    np.testing.assert_array_equal(field.radii, radii)
    np.testing.assert_array_equal(frame.lidar_points, hits)
    assert field.patches == patches and field.bounds == bounds and field.plots == plots


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("lidar_points", np.zeros((4, 3))),
        ("mission", np.zeros(5)),
        ("reference", np.zeros((2, 2, 2))),
    ],
)
def test_bad_point_arrays_raise(name: str, value: np.ndarray) -> None:
    with pytest.raises(ValueError, match=name):
        make_frame(0.0, 0.0, **{name: value})


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        Renderer("ansi")
    with pytest.raises(ValueError, match="view_size"):
        Renderer("rgb_array", view_size=0.0)


def test_import_does_not_load_pygame() -> None:
    code = "import sys, cropnav_gym.envs.rendering; sys.exit('pygame' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
