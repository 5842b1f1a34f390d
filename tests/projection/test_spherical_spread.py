"""The optional depth-spread channel of the sphere (sphnet.projection.spherical, channels range + spread)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sphnet.errors import ConfigError
from sphnet.harmonics import dh_grid
from sphnet.projection import SphericalProjection, grid_directions, points_to_grid, projection_from_dict
from sphnet.projection.rotations import rotate_points, rotation_matrix_z

SPREAD = ("range", "spread")


def _cells_of(b: int, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` directions `[count, 3]` well inside random cells (0.2 of a cell from every edge), and
    their flat cells `[count]`."""
    beta, alpha = dh_grid(b)
    j = rng.integers(0, 2 * b, count)
    k = rng.integers(0, 2 * b, count)
    jitter = rng.uniform(-0.3, 0.3, size=(count, 2)) * (math.pi / (2 * b))
    bb = beta.numpy()[j] + jitter[:, 0]
    aa = alpha.numpy()[k] + 2 * jitter[:, 1]
    directions = np.stack([np.sin(bb) * np.cos(aa), np.sin(bb) * np.sin(aa), np.cos(bb)], 1)
    return directions, j * 2 * b + k


def test_spread_channel_is_squashed_max_minus_min_range_of_each_cell() -> None:
    b = 6
    rng = np.random.default_rng(0)
    directions, cells = _cells_of(b, 800, rng)
    r = rng.uniform(1.0, 40.0, 800)
    sample = points_to_grid((directions * r[:, None]).astype(np.float32), b, spread=True)
    assert sample.grid.shape == (3, 2 * b, 2 * b)
    r32 = np.linalg.norm((directions * r[:, None]).astype(np.float32).astype(np.float64), axis=1)
    expected = np.zeros((2 * b) ** 2)
    for cell in np.unique(cells):
        s = r32[cells == cell].max() - r32[cells == cell].min()  # closed form per cell, in float64
        expected[cell] = s / (s + 1.0)
    np.testing.assert_allclose(sample.grid[2].reshape(-1).numpy(), expected, rtol=0, atol=2e-6)
    # the other two channels are those of the two-channel grid, bit for bit
    assert torch.equal(sample.grid[:2], points_to_grid(directions * r[:, None], b).grid)


def test_single_point_and_empty_cells_have_zero_spread_and_far_points_are_left_out() -> None:
    b = 3
    centres = grid_directions(b).reshape(-1, 3)
    one = points_to_grid(centres[:5] * 7.0, b, spread=True)
    assert torch.count_nonzero(one.grid[2]) == 0
    # a wall at 10 m with a return beyond max_range in the same direction: that return is no measurement
    wall = torch.cat([centres[:1] * 10.0, centres[:1] * 12.0, centres[:1] * 500.0])
    sample = points_to_grid(wall, b, spread=True, max_range=300.0)
    assert float(sample.grid[2].reshape(-1)[0]) == pytest.approx(2.0 / 3.0, abs=1e-6)


def test_point_input_holds_each_points_depth_behind_its_cells_winner() -> None:
    b = 4
    rng = np.random.default_rng(1)
    directions, cells = _cells_of(b, 300, rng)
    r = rng.uniform(1.0, 30.0, 300)
    points = (directions * r[:, None]).astype(np.float32)
    encoded = SphericalProjection(b, channels=SPREAD).encode(points)
    assert encoded.input.shape == (3, 2 * b, 2 * b) and encoded.point_input.shape == (300, 3)
    r32 = np.linalg.norm(points.astype(np.float64), axis=1)
    nearest = {c: r32[cells == c].min() for c in np.unique(cells)}
    d = r32 - np.array([nearest[c] for c in cells])
    np.testing.assert_allclose(encoded.point_input[:, 2].numpy(), d / (d + 1.0), rtol=0, atol=2e-6)
    assert torch.all(encoded.point_input[encoded.won_cell, 2] == 0)


def test_z_rotation_by_one_cell_width_rolls_the_spread_channel_by_one_column() -> None:
    b = 8
    rng = np.random.default_rng(2)
    directions, _ = _cells_of(b, 2000, rng)
    points = directions * rng.uniform(1.0, 50.0, (2000, 1))
    before = points_to_grid(points, b, spread=True)
    after = points_to_grid(rotate_points(points, rotation_matrix_z(2 * math.pi / (2 * b))), b, spread=True)
    torch.testing.assert_close(after.grid[2], torch.roll(before.grid[2], 1, dims=-1), rtol=0, atol=1e-5)


def test_spread_projection_round_trips_sizes_the_network_and_old_dicts_keep_two_channels() -> None:
    projection = SphericalProjection(5, channels=SPREAD)
    again = projection_from_dict(projection.to_dict())
    assert again.to_dict() == projection.to_dict() and again.in_channels == 3
    assert SphericalProjection.channels_for({"channels": ["range", "spread"]}) == 3
    assert SphericalProjection.channels_for({"channels": None}) == 2
    old = projection.to_dict()
    del old["channels"]  # written before the channel existed
    assert projection_from_dict(old).in_channels == 2
    with_norm = projection.with_range_normalization(projection.normalization)
    assert with_norm.channels == SPREAD


@pytest.mark.parametrize(
    "channels",
    [
        ["spread"],
        ["range", "intensity"],
        ["range", "spread", "spread"],
        ["range", "height", "spread"],  # the order of SPHERE_CHANNELS
        "range",
    ],
)
def test_unknown_sphere_channels_are_a_config_error_naming_the_choices(channels: object) -> None:
    with pytest.raises(ConfigError, match=r"\['range', 'spread', 'height'\]"):
        SphericalProjection(4, channels=channels)  # type: ignore[arg-type]
