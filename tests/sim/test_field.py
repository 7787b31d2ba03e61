"""Field generator properties: counts, spacing, gaps, curvature, terrain and canopy."""

import dataclasses
import math

import numpy as np
import pytest

from cropnav_gym.sim.field import TERRAINS, Field, FieldSpec, TerrainPatch


def make(seed: int = 0, **overrides) -> Field:
    return Field(FieldSpec(**overrides), np.random.default_rng(seed))


def row_xy(field: Field, row: int) -> np.ndarray:
    pts = field.centres[field.row_ids == row]
    return pts[np.argsort(pts[:, 0])]


def test_plant_count_follows_emergence_and_spacing():
    spec = FieldSpec(long_gap_rate=0.0)
    field = Field(spec, np.random.default_rng(1))
    seeds_per_row = int(spec.row_length / spec.plant_spacing) + 1
    expected = 7 * seeds_per_row * spec.emergence
    # binomial std over 7·530 seeds is ≈ 16 plants
    assert field.n_stalks == pytest.approx(expected, abs=80)
    assert set(np.unique(field.row_ids)) == set(range(7))


def test_rows_are_spaced_and_straight():
    field = make(lateral_jitter=0.0)
    for row in range(7):
        ys = row_xy(field, row)[:, 1]
        assert np.allclose(ys, row * 0.76)


def test_plant_spacing_statistics():
    field = make(emergence=1.0, long_gap_rate=0.0, plant_jitter=0.02)
    gaps = np.diff(row_xy(field, 3)[:, 0])
    assert np.median(gaps) == pytest.approx(0.17, abs=0.01)
    # jitter of σ on both plants gives a gap std of √2·σ
    assert np.std(gaps) == pytest.approx(math.sqrt(2) * 0.02, rel=0.2)


def test_emergence_gaps_and_long_gaps():
    dense = make(emergence=1.0, long_gap_rate=0.0, plant_jitter=0.0)
    assert np.diff(row_xy(dense, 0)[:, 0]).max() == pytest.approx(0.17)
    gappy = make(seed=3, emergence=1.0, long_gap_rate=0.05, long_gap_min=2.0, long_gap_max=3.0)
    longest = max(np.diff(row_xy(gappy, r)[:, 0]).max() for r in range(7))
    assert longest >= 2.0


def test_sine_rows_follow_their_centreline():
    field = make(curve="sine", curve_amplitude=1.0, curve_wavelength=60.0, lateral_jitter=0.0)
    pts = row_xy(field, 2)
    expected = 2 * 0.76 + np.sin(2 * np.pi * pts[:, 0] / 60.0)
    assert np.allclose(pts[:, 1], expected, atol=1e-9)
    assert field.plots[0].slope(0.0) == pytest.approx(2 * np.pi / 60.0)


def test_arc_rows_meet_the_ends_and_bulge():
    field = make(curve="arc", curve_radius=200.0, lateral_jitter=0.0)
    plot = field.plots[0]
    assert plot.offset(0.0) == pytest.approx(0.0, abs=1e-9)
    assert plot.offset(90.0) == pytest.approx(0.0, abs=1e-9)
    sagitta = 200.0 - math.sqrt(200.0**2 - 45.0**2)
    assert plot.offset(45.0) == pytest.approx(sagitta)
    vec = plot.offset(np.array([0.0, 45.0, 90.0]))
    assert np.allclose(vec, [0.0, sagitta, 0.0])


def test_same_seed_same_field_other_seed_other_field():
    a, b, c = make(5), make(5), make(6)
    assert np.array_equal(a.centres, b.centres)
    assert a.centres.shape != c.centres.shape or not np.array_equal(a.centres, c.centres)


def test_lane_position_ground_truth():
    field = make()
    pos = field.lane_position(30.0, 2.5 * 0.76 + 0.1)
    assert (pos.plot, pos.lane, pos.in_row) == (0, 2, True)
    assert pos.lateral_offset == pytest.approx(0.1)
    assert pos.depth == pytest.approx(30.0)
    headland = field.lane_position(-3.0, 0.38)
    assert not headland.in_row and headland.depth == pytest.approx(-3.0)
    assert field.lane_position(30.0, 50.0) is None


def test_terrain_canopy_and_patches():
    patch = TerrainPatch(kind="mud", x=-4.0, y=2.0, radius=1.0)
    field = make(terrain_patches=(patch,))
    assert field.terrain_at(40.0, 0.38) == TERRAINS["soil"]
    assert field.terrain_at(-6.0, 0.38) == TERRAINS["grass"]
    assert field.terrain_at(-4.0, 2.2) == TERRAINS["mud"]
    # in the headland the crop's wall (2.4 m) hides atan(h/d)/π of the sky: half at the wall
    assert field.exposure(-3.0, 0.38) == pytest.approx(0.8 * math.atan(2.4 / 3.0) / math.pi)
    assert field.exposure(-1e-6, 0.38) == pytest.approx(0.8 * 0.5, rel=1e-5)
    assert field.exposure(-7.9, 0.38) < 0.8 * 0.1
    assert make(canopy_height=0.0).exposure(-1.0, 0.38) == 0.0
    assert field.exposure(3.0, 0.38) == pytest.approx(0.8 * 3.0 / 6.0)
    assert field.exposure(45.0, 0.38) == pytest.approx(0.8)
    assert field.clutter(45.0, 0.38) == pytest.approx(0.8)


def test_random_patches_lie_in_the_headlands():
    field = make(seed=2, random_patches=6)
    assert len(field.patches) == 6
    for patch in field.patches:
        assert patch.x < 0.0 or patch.x > 90.0


def test_plots_are_separated_by_open_ground():
    field = make(rows_per_plot=(5, 3), plot_gap=12.0)
    first, second = field.plots
    assert second.y0 - first.y1 == pytest.approx(12.0)
    gap_y = first.y1 + 6.0
    between = field.centres[np.abs(field.centres[:, 1] - gap_y) < 5.0]
    assert between.size == 0


def test_stalks_near_matches_brute_force():
    field = make(rows_per_plot=(13, 3))
    for x, y, r in [(10.0, 3.0, 10.5), (85.0, 20.0, 4.0), (-20.0, -20.0, 3.0)]:
        fast = np.sort(field.stalks_near(x, y, r))
        brute = np.flatnonzero(np.hypot(*(field.centres - (x, y)).T) <= r)
        assert np.array_equal(fast, brute)


@pytest.mark.parametrize(
    ("key", "value"),
    [("row_spacing", 5.0), ("emergence", 1.5), ("plant_spacing", -1.0), ("curve", "zigzag")],
)
def test_bad_spec_values_name_the_field(key, value):
    with pytest.raises(ValueError, match=key if key != "curve" else "curve"):
        dataclasses.replace(FieldSpec(), **{key: value})


def test_arc_needs_a_large_enough_radius():
    with pytest.raises(ValueError, match="curve_radius"):
        FieldSpec(curve="arc", curve_radius=30.0)
