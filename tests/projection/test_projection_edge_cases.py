"""Edge cases of real sensors' clouds: the grid's poles and seam, signed zeros, points at the origin, tiny
clouds through every decoder, float64 input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sphnet.errors import InputArrayError
from sphnet.projection import DECODERS, RangeProjection, SphericalProjection
from sphnet.projection.spherical import points_to_grid


def _reference_cells(points: np.ndarray, b: int) -> np.ndarray:
    """Flat DH cell j * 2b + k from arccos / atan2 in float64 of the float32-rounded points (module
    docstring of ``spherical``: beta bin floor(beta 2b / pi), beta = pi in the last; alpha bin
    floor((alpha + pi / 2b) / (pi / b)) mod 2b; alpha = 0 on the z axis)."""
    x, y, z = points.astype(np.float32).astype(np.float64).T
    beta = np.arctan2(np.hypot(x, y), z)
    j = np.minimum(np.floor(beta * 2 * b / np.pi).astype(np.int64), 2 * b - 1)
    alpha = np.mod(np.arctan2(y, x), 2 * np.pi)
    k = np.mod(np.floor((alpha + np.pi / (2 * b)) / (np.pi / b)).astype(np.int64), 2 * b)
    return j * 2 * b + np.where(np.hypot(x, y) == 0, 0, k)


SIGNED_AXIS_POINTS = np.array(
    [
        [x, y, z]
        for x in (0.0, -0.0, 2.0, -2.0)
        for y in (0.0, -0.0, 3.0, -3.0)
        for z in (0.0, 1.5, -1.5)
        if (x, y, z) != (0.0, 0.0, 0.0)
    ]
)


@pytest.mark.parametrize("b", [1, 2, 3, 8, 64, 128])
def test_points_on_the_axes_with_signed_zeros_land_in_the_reference_cells(b: int) -> None:
    # poles (x = y = 0, either sign of zero), the seam (y = +-0.0 with x > 0 and x < 0), the half-plane
    # boundaries (x = +-0.0) and the equator (z = 0, a beta edge; alpha = pi/2 is an edge for odd b)
    pts = SIGNED_AXIS_POINTS
    cells = points_to_grid(pts, b).cell_index.numpy()
    np.testing.assert_array_equal(cells, _reference_cells(pts, b))
    # +0.0 and -0.0 are the same direction: mirroring the sign of a zero never moves a point
    flipped = np.where(pts == 0, -pts, pts) * 1.0
    np.testing.assert_array_equal(points_to_grid(flipped, b).cell_index.numpy(), cells)


@pytest.mark.parametrize("b", [8, 128])
def test_pole_points_coordinates_round_to_their_cell_whatever_the_sign_of_zero(b: int) -> None:
    # x = -0.0 on the z axis: atan2(0, -0.0) = pi, but the cell (documented) has alpha bin 0; also
    # coordinates so small that x^2 + y^2 underflows in float32 are on the axis for the binning
    pts = np.array(
        [[-0.0, 0.0, 4.0], [-0.0, -0.0, -4.0], [0.0, -0.0, 2.0], [-1e-30, 0.0, 3.0], [0.0, 1e-30, -3.0]]
    )
    sample = points_to_grid(pts, b)
    rows, cols = sample.cell_rows_cols()
    uv = sample.point_uv
    np.testing.assert_array_equal(cols.numpy(), 0)
    np.testing.assert_array_equal(uv[:, 1].numpy(), 0.0)
    near_row = torch.floor(uv[:, 0] + 0.5).clamp(0, 2 * b - 1).to(torch.int64)
    np.testing.assert_array_equal(near_row.numpy(), rows.numpy())


def test_bilinear_decoder_gives_a_pole_point_its_own_cells_class_for_x_minus_zero() -> None:
    b = 8
    proj = SphericalProjection(b)
    # the pole point alone in cell (0, 0); another point at the same range in cell (0, b), half a turn
    # round the pole: the pole point must not read the other cell's class
    far_side = [-5.0 * math.sin(0.1), 0.0, 5.0 * math.cos(0.1)]
    labels = {}
    for x0 in (0.0, -0.0):
        enc = proj.encode(np.array([[x0, 0.0, 5.0], far_side]))
        assert enc.point_rows_cols()[0].tolist() == [0, 0]
        assert enc.point_rows_cols()[1].tolist() == [0, b]
        logits = torch.zeros(3, 2 * b, 2 * b)
        logits[1, 0, 0] = 5.0  # class 1 in the pole point's cell
        logits[2, 0, b] = 5.0  # class 2 in the other cell
        labels[x0] = proj.decode(enc, logits, method="bilinear").points.tolist()
        assert labels[x0] == [1, 2], (x0, labels[x0])


def test_range_image_refuses_points_at_the_origin_instead_of_failing_in_the_knn_decoder() -> None:
    proj = RangeProjection(height=8, width=32)
    pts = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 0.01, 0.0]], dtype=np.float32)
    with pytest.raises(InputArrayError, match="origin"):
        proj.encode(pts)
    enc = proj.encode(pts[1:])  # without it everything decodes, and no occupied cell has the range 0
    assert bool((enc.cell_range[enc.occupancy] > 0).all())
    decoded = proj.decode(
        enc, torch.randn(4, 8, 32, generator=torch.Generator().manual_seed(0)), method="knn"
    )
    assert decoded.points.shape == (2,) and bool((decoded.points > 0).all())


def test_range_image_float64_input_encodes_exactly_as_its_float32_rounding() -> None:
    rng = np.random.default_rng(7)
    n, width = 2000, 2048
    # directions within 1e-7 rad of a column edge, where float64 and float32 coordinates can disagree
    col = rng.integers(0, width, n)
    azimuth = -((2 * col / width - 1) * np.pi + rng.uniform(-1e-7, 1e-7, n))
    elevation = np.deg2rad(rng.uniform(-25, 3, n))
    r = rng.uniform(2, 80, n)
    pts = np.stack(
        [
            np.cos(elevation) * np.cos(azimuth) * r,
            np.cos(elevation) * np.sin(azimuth) * r,
            np.sin(elevation) * r,
        ],
        axis=1,
    )
    proj = RangeProjection(height=64, width=width)
    a, b = proj.encode(pts), proj.encode(pts.astype(np.float32))
    for field in ("input", "point_cell", "point_range", "point_uv", "point_input", "cell_range"):
        assert torch.equal(getattr(a, field), getattr(b, field)), field


def _projections() -> list[object]:
    return [
        SphericalProjection(8),
        SphericalProjection(8, channels=("range", "spread")),
        RangeProjection(height=8, width=32),
    ]


@pytest.mark.parametrize("count", [1, 2, 3])
@pytest.mark.parametrize("index", range(3))
def test_tiny_clouds_decode_every_point_with_every_decoder_and_never_class_0(count: int, index: int) -> None:
    proj = _projections()[index]
    pts = np.array([[5.0, 1.0, 0.0], [0.0, 0.0, -3.0], [-2.0, -0.0, 0.5]], dtype=np.float32)[:count]
    enc = proj.encode(pts, np.zeros(count, dtype=np.int64))  # labels: ignore everywhere
    assert enc.target is not None and int(enc.target.abs().sum()) == 0
    gen = torch.Generator().manual_seed(count)
    logits = torch.randn(5, *enc.image_shape, generator=gen)
    logits[0] = 100.0  # the ignore logit is the largest everywhere and must still never win
    for method in DECODERS:
        point_logits = torch.randn(count, 5, generator=gen) if method == "head" else None
        if point_logits is not None:
            point_logits[:, 0] = 100.0
        decoded = proj.decode(enc, logits, method=method, point_logits=point_logits)
        assert decoded.points.shape == (count,), method
        assert bool((decoded.points >= 1).all()), method


@pytest.mark.parametrize("index", range(3))
def test_encoding_the_same_cloud_twice_is_bit_identical(index: int) -> None:
    proj = _projections()[index]
    rng = np.random.default_rng(11)
    pts = (rng.normal(size=(5000, 3)) * 20).astype(np.float32)
    pts = np.concatenate([pts, pts[:100]])  # duplicates too
    a, b = proj.encode(pts), proj.encode(pts.copy())
    for field in ("input", "point_cell", "won_cell", "point_range", "point_uv", "point_input", "cell_range"):
        assert torch.equal(getattr(a, field), getattr(b, field)), field
