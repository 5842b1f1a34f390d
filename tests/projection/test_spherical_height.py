"""The optional height channel of the sphere (sphnet.projection.spherical: channels range [spread] height)."""

from __future__ import annotations

import math

import numpy as np
import torch

from sphnet.projection import SphericalProjection, points_to_grid, projection_from_dict
from sphnet.projection.rotations import rotate_points, rotation_matrix_z


def _cloud(count: int, seed: int) -> np.ndarray:
    """``count`` points `[count, 3]` float32 in random directions at 1-40 m."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return (directions * rng.uniform(1.0, 40.0, (count, 1))).astype(np.float32)


def test_height_channel_is_the_squashed_height_of_each_cells_closest_point() -> None:
    b = 6
    points = _cloud(800, 0)
    sample = points_to_grid(points, b, height=True)
    cells = sample.cell_index.numpy()  # the binning is checked in test_spherical_sampling.py
    assert sample.grid.shape == (3, 2 * b, 2 * b)
    p64 = points.astype(np.float64)
    r = np.linalg.norm(p64, axis=1)
    expected = np.zeros((2 * b) ** 2)
    for cell in np.unique(cells):
        inside = np.nonzero(cells == cell)[0]
        z = p64[inside[np.argmin(r[inside])], 2]  # the closest point's height, squashed (closed form)
        expected[cell] = z / (abs(z) + 2.0)
    np.testing.assert_allclose(sample.grid[2].reshape(-1).numpy(), expected, rtol=0, atol=1e-6)
    assert torch.equal(sample.grid[:2], points_to_grid(points, b).grid)
    np.testing.assert_allclose(sample.point_height.numpy(), p64[:, 2] / (np.abs(p64[:, 2]) + 2.0), atol=1e-6)


def test_height_comes_after_spread_and_far_points_have_none() -> None:
    b = 4
    points = _cloud(300, 3)
    far = np.array([[0.0, 0.0, 400.0]], np.float32)  # beyond the 300 m maximum range: no measurement
    cloud = np.concatenate([points, far])
    both = SphericalProjection(b, channels=["range", "spread", "height"]).encode(cloud)
    spread = SphericalProjection(b, channels=["range", "spread"]).encode(cloud)
    height = SphericalProjection(b, channels=["range", "height"]).encode(cloud)
    assert both.input.shape == (4, 2 * b, 2 * b) and both.point_input.shape == (301, 4)
    assert torch.equal(both.input[:3], spread.input) and torch.equal(both.input[3], height.input[2])
    assert torch.equal(both.point_input[:, :3], spread.point_input)
    assert torch.equal(both.point_input[:, 3], height.point_input[:, 2])
    assert float(both.point_input[-1, 3]) == 0.0


def test_z_rotations_roll_the_height_channel_and_keep_each_points_value() -> None:
    b = 8
    points = _cloud(2000, 5)
    projection = SphericalProjection(b, channels=["range", "height"])
    before = projection.encode(points)
    after = projection.encode(rotate_points(points, rotation_matrix_z(2 * math.pi / (2 * b))))
    torch.testing.assert_close(after.input[2], torch.roll(before.input[2], 1, dims=-1), rtol=0, atol=1e-6)
    torch.testing.assert_close(after.point_input[:, 2], before.point_input[:, 2], rtol=0, atol=1e-6)


def test_height_projection_round_trips_and_sizes_the_network() -> None:
    for channels, count in ((["range", "height"], 3), (["range", "spread", "height"], 4)):
        projection = SphericalProjection(4, channels=channels)
        assert projection.in_channels == count == SphericalProjection.channels_for({"channels": channels})
        again = projection_from_dict(projection.to_dict())
        assert again.channels == tuple(channels) and again.height
