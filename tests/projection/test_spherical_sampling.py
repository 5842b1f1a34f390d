"""Sampling of clouds onto the SOFT grid and back-projection (sphnet.projection.spherical)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sphnet.errors import ConfigError, InputArrayError, SphnetError
from sphnet.harmonics import dh_grid
from sphnet.projection import (
    KnnParameters,
    RangeNormalization,
    SphericalProjection,
    grid_directions,
    points_to_grid,
)
from sphnet.projection.rotations import rotate_points, rotation_matrix_z


def _logits_of(cell_labels: torch.Tensor, classes: int = 6) -> torch.Tensor:
    """One-hot logits `[C, H, W]` whose argmax is ``cell_labels`` `[H, W]` (class 0 cells score 0 everywhere
    but class 0, so they decode to class 1: the first non-ignore maximum)."""
    return torch.nn.functional.one_hot(cell_labels, classes).permute(2, 0, 1).float()


def _decode(projection: SphericalProjection, points, cell_logits: torch.Tensor, **kw) -> torch.Tensor:
    return projection.decode(projection.encode(points), cell_logits, **kw).points


ANGLE_TOL = 1e-5  # rad; float32 coordinates and products decide the bin


def _angles(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=np.float32).astype(np.float64)
    r = np.linalg.norm(p, axis=1)
    return np.arccos(np.clip(p[:, 2] / r, -1, 1)), np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * np.pi)


def _random_cloud(rng: np.random.Generator, n: int, scale: float = 30.0) -> np.ndarray:
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return (direction * rng.uniform(0.5, scale, size=(n, 1))).astype(np.float32)


clouds = (
    st.integers(1, 300)
    .flatmap(
        lambda n: arrays(
            np.float64,
            (n, 3),
            elements=st.floats(-100, 100, allow_nan=False, allow_infinity=False),
        )
    )
    .filter(lambda p: bool(np.all(np.linalg.norm(p.astype(np.float32), axis=1) > 1e-3)))
)


@settings(max_examples=60, deadline=None)
@given(points=clouds, b=st.integers(1, 40))
def test_every_point_in_exactly_one_cell_that_contains_its_angles(points: np.ndarray, b: int) -> None:
    sample = points_to_grid(points, b)
    cell = sample.cell_index.numpy()
    assert cell.shape == (len(points),)
    assert cell.min() >= 0 and cell.max() < (2 * b) ** 2
    beta, alpha = _angles(points)
    j, k = cell // (2 * b), cell % (2 * b)
    width = math.pi / (2 * b)  # beta bin width; alpha bin width is 2 * width
    assert np.all(beta >= j * width - ANGLE_TOL) and np.all(beta <= (j + 1) * width + ANGLE_TOL)
    # circular distance of alpha to the bin centre alpha_k must be at most half a bin
    offset = np.angle(np.exp(1j * (alpha - k * 2 * width)))
    on_axis = np.hypot(points[:, 0], points[:, 1]) < 1e-6 * np.linalg.norm(points, axis=1)
    assert np.all(np.abs(offset[~on_axis]) <= width + ANGLE_TOL)


@settings(max_examples=60, deadline=None)
@given(points=clouds, b=st.integers(1, 20))
def test_closest_point_wins_its_cell_ties_to_lowest_index(points: np.ndarray, b: int) -> None:
    # duplicate some points so that ties occur
    points = np.concatenate([points, points[: len(points) // 3]])
    sample = points_to_grid(points, b)
    cell = sample.cell_index.numpy()
    r = sample.point_range.numpy()
    winner = sample.cell_winner.numpy()
    for c in range(winner.size):
        members = np.flatnonzero(cell == c)
        if members.size == 0:
            assert winner[c] == -1
            continue
        best = members[r[members] == r[members].min()].min()
        assert winner[c] == best
    assert np.array_equal(sample.won_cell.numpy(), winner[cell] == np.arange(len(points)))
    assert sample.won_cell.sum() == (winner >= 0).sum() == sample.grid[1].sum()


@settings(max_examples=40, deadline=None)
@given(points=clouds, b=st.integers(1, 20), seed=st.integers(0, 2**16))
def test_perfect_cell_prediction_back_projects_to_every_winners_label(
    points: np.ndarray, b: int, seed: int
) -> None:
    labels = np.random.default_rng(seed).integers(1, 6, size=len(points))
    sample = points_to_grid(points, b, labels=labels, max_label_range=None)
    projection = SphericalProjection(b, max_label_range=None)
    predicted = _decode(projection, points, _logits_of(sample.cell_labels)).numpy()
    won = sample.won_cell.numpy()
    assert np.array_equal(predicted[won], labels[won])
    # a point that lost its cell takes its cell winner's label
    winner_of_point = sample.cell_winner.numpy()[sample.cell_index.numpy()]
    assert np.array_equal(predicted, labels[winner_of_point])


def test_cell_centres_equal_dh_grid_and_each_centre_lands_in_its_own_cell() -> None:
    for b in (1, 2, 5, 50):
        beta, alpha = dh_grid(b)
        directions = grid_directions(b)
        expected = torch.stack(
            [
                torch.sin(beta)[:, None] * torch.cos(alpha)[None, :],
                torch.sin(beta)[:, None] * torch.sin(alpha)[None, :],
                torch.cos(beta)[:, None].expand(2 * b, 2 * b),
            ],
            dim=-1,
        )
        torch.testing.assert_close(directions, expected, rtol=0, atol=1e-15)
        ranges = torch.linspace(1.0, 80.0, (2 * b) ** 2, dtype=torch.float64)[:, None]
        sample = points_to_grid(directions.reshape(-1, 3) * ranges, b)
        assert torch.equal(sample.cell_index, torch.arange((2 * b) ** 2))
        assert bool(sample.won_cell.all())


def test_poles_and_axes_land_in_the_documented_cells() -> None:
    b = 4
    points = np.array([[0, 0, 1], [0, 0, -2], [3, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], dtype=np.float32)
    cell = points_to_grid(points, b).cell_index.tolist()
    n = 2 * b
    assert cell == [0, (n - 1) * n, b * n, b * n + b, b * n + b // 2, b * n + 3 * b // 2]


def test_mirroring_z_mirrors_the_beta_rows() -> None:
    rng = np.random.default_rng(10)
    points = _random_cloud(rng, 20000)
    mirrored = points * np.array([1, 1, -1], np.float32)
    for b in (1, 7, 50):
        row, col = points_to_grid(points, b).cell_rows_cols()
        mirror_row, mirror_col = points_to_grid(mirrored, b).cell_rows_cols()
        assert torch.equal(mirror_row, 2 * b - 1 - row) and torch.equal(mirror_col, col)


def test_grid_channels_are_normalised_range_and_occupancy() -> None:
    rng = np.random.default_rng(1)
    points = _random_cloud(rng, 2000)
    norm = RangeNormalization(mean=10.0, std=4.0)
    sample = points_to_grid(points, 8, normalization=norm)
    occupied = sample.cell_winner >= 0
    r_winner = torch.from_numpy(np.linalg.norm(points, axis=1).astype(np.float32))[
        sample.cell_winner[occupied]
    ]
    grid = sample.grid.reshape(2, -1)
    assert sample.grid.shape == (2, 16, 16) and sample.grid.dtype == torch.float32
    torch.testing.assert_close(grid[0, occupied], (r_winner - 10.0) / 4.0, rtol=1e-6, atol=1e-6)
    assert torch.all(grid[0, ~occupied] == 0)
    assert torch.equal(grid[1], occupied.float())
    torch.testing.assert_close(sample.cell_range.reshape(-1)[occupied], r_winner, rtol=1e-6, atol=0)


def test_labels_of_winners_beyond_max_label_range_become_ignore() -> None:
    b = 3
    directions = grid_directions(b).reshape(-1, 3)
    ranges = torch.linspace(10.0, 90.0, (2 * b) ** 2, dtype=torch.float64)
    labels = np.full((2 * b) ** 2, 4)
    default = points_to_grid(directions * ranges[:, None], b, labels=labels)
    assert torch.equal(default.cell_labels.reshape(-1), torch.where(ranges <= 50.0, 4, 0))
    custom = points_to_grid(directions * ranges[:, None], b, labels=labels, max_label_range=30.0)
    assert torch.equal(custom.cell_labels.reshape(-1), torch.where(ranges <= 30.0, 4, 0))
    empty = points_to_grid(directions[:1] * 5.0, b, labels=labels[:1])
    assert int(empty.cell_labels.reshape(-1)[1:].abs().sum()) == 0


def test_z_rotation_by_one_cell_width_rolls_grid_by_one_column() -> None:
    b = 16
    n = 2 * b
    rng = np.random.default_rng(3)
    count = 3000
    beta, alpha = dh_grid(b)
    j = rng.integers(0, n, count)
    k = rng.integers(0, n, count)
    # stay at least 0.2 of a cell away from every bin edge
    jitter = rng.uniform(-0.3, 0.3, size=(count, 2)) * (math.pi / (2 * b))
    bb = beta.numpy()[j] + jitter[:, 0]
    aa = alpha.numpy()[k] + 2 * jitter[:, 1]
    r = rng.permutation(np.linspace(1.0, 60.0, count))  # distinct ranges: no ties
    points = np.stack([np.sin(bb) * np.cos(aa), np.sin(bb) * np.sin(aa), np.cos(bb)], 1) * r[:, None]
    labels = rng.integers(1, 6, count)
    rotated = rotate_points(points, rotation_matrix_z(2 * math.pi / n))
    before = points_to_grid(points, b, labels=labels)
    after = points_to_grid(rotated, b, labels=labels)
    assert torch.equal(after.grid[1], torch.roll(before.grid[1], 1, dims=-1))
    torch.testing.assert_close(after.grid[0], torch.roll(before.grid[0], 1, dims=-1), rtol=0, atol=1e-5)
    assert torch.equal(after.cell_labels, torch.roll(before.cell_labels, 1, dims=-1))
    rolled_winner = torch.roll(before.cell_winner.reshape(n, n), 1, dims=-1).reshape(-1)
    assert torch.equal(after.cell_winner, rolled_winner)
    row, col = before.cell_rows_cols()
    assert torch.equal(after.cell_index, row * n + (col + 1) % n)


def test_numpy_and_torch_inputs_give_identical_samples() -> None:
    rng = np.random.default_rng(4)
    points = _random_cloud(rng, 5000)
    labels = rng.integers(0, 6, 5000)
    results = [
        points_to_grid(points, 12, labels=labels),
        points_to_grid(points.astype(np.float64), 12, labels=labels.astype(np.uint32)),
        points_to_grid(torch.from_numpy(points), 12, labels=torch.from_numpy(labels)),
        points_to_grid(torch.from_numpy(points.astype(np.float64)).T.contiguous().T, 12, labels=labels),
    ]
    for other in results[1:]:
        for field in (
            "grid",
            "cell_index",
            "cell_winner",
            "won_cell",
            "point_range",
            "cell_range",
            "cell_labels",
        ):
            assert torch.equal(getattr(results[0], field), getattr(other, field)), field


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_result_equals_cpu_result() -> None:
    rng = np.random.default_rng(5)
    points = torch.from_numpy(_random_cloud(rng, 200_000, scale=80.0))
    labels = torch.from_numpy(rng.integers(0, 6, 200_000))
    for b, spread in ((10, False), (50, True), (100, False), (100, True)):
        cpu = points_to_grid(points, b, labels=labels, spread=spread)
        gpu = points_to_grid(points.cuda(), b, labels=labels.cuda(), spread=spread)
        for field in (
            "grid",
            "cell_index",
            "cell_winner",
            "won_cell",
            "point_range",
            "cell_range",
            "cell_labels",
        ):
            assert torch.equal(getattr(cpu, field), getattr(gpu, field).cpu()), (b, field)
        logits = torch.randn(6, 2 * b, 2 * b)
        projection = SphericalProjection(b)
        cpu_labels = _decode(projection, points, logits, method="knn", knn=KnnParameters())
        gpu_labels = _decode(projection, points.cuda(), logits.cuda(), method="knn", knn=KnnParameters())
        assert torch.equal(cpu_labels, gpu_labels.cpu())


def test_decode_takes_the_first_maximal_class_of_every_points_cell() -> None:
    rng = np.random.default_rng(7)
    points = _random_cloud(rng, 500)
    sample = points_to_grid(points, 5)
    projection = SphericalProjection(5)
    logits = torch.randn(6, 10, 10)
    row, col = sample.cell_rows_cols()
    labels = logits[1:].argmax(0) + 1
    assert torch.equal(_decode(projection, points, logits), labels[row, col])
    tied = torch.randint(0, 3, (6, 10, 10)).float()  # many ties: the first maximal class wins, as argmax
    assert torch.equal(_decode(projection, points, tied), (tied[1:].argmax(0) + 1)[row, col])


def test_knn_back_projection_relabels_an_occluded_point_from_its_range_neighbours() -> None:
    b = 8
    n = 2 * b
    directions = grid_directions(b).reshape(n, n, 3)
    # a wall at 30 m fills a 5 x 5 block of cells; one cell also holds a closer point (10 m) in front of it
    block = directions[6:11, 4:9].reshape(-1, 3)
    wall = block * 30.0
    occluder = directions[8, 6] * 10.0
    points = torch.cat([occluder[None], wall])
    sample = points_to_grid(points, b)
    occluded = 1 + 12  # the wall point behind the occluder (centre of the 5 x 5 block)
    assert not bool(sample.won_cell[occluded]) and int(sample.won_cell.sum()) == 25
    prediction = torch.full((n, n), 2)
    prediction[8, 6] = 1  # the occluder's cell is predicted as class 1, the wall as class 2
    projection = SphericalProjection(b)
    logits = _logits_of(prediction)
    plain = _decode(projection, points, logits)
    refined = _decode(projection, points, logits, method="knn", knn=KnnParameters())
    assert int(plain[occluded]) == 1 and int(refined[occluded]) == 2
    keep = torch.arange(len(points)) != occluded
    assert torch.equal(plain[keep], refined[keep])
    assert torch.equal(_decode(projection, points, logits, method="knn"), refined)
    assert torch.equal(_decode(projection, points, logits, method="cell"), plain)


def test_range_normalization_checks_and_round_trips() -> None:
    norm = RangeNormalization(mean=3.5, std=2.0)
    assert RangeNormalization.from_dict(norm.to_dict()) == norm
    with pytest.raises(ConfigError):
        RangeNormalization(mean=1.0, std=0.0)
    with pytest.raises(ConfigError):
        RangeNormalization.from_dict({"mean": 1.0})


def test_projection_object_equals_functions_and_round_trips_its_settings() -> None:
    rng = np.random.default_rng(9)
    points = _random_cloud(rng, 300)
    labels = rng.integers(0, 6, 300)
    projection = SphericalProjection(7, RangeNormalization(5.0, 2.0), max_label_range=20.0)
    encoded = projection.encode(points, labels)
    direct = points_to_grid(
        points, 7, labels=labels, normalization=RangeNormalization(5.0, 2.0), max_label_range=20.0
    )
    assert torch.equal(encoded.input, direct.grid) and torch.equal(encoded.target, direct.cell_labels)
    assert torch.equal(encoded.point_cell, direct.cell_index) and torch.equal(
        encoded.won_cell, direct.won_cell
    )
    again = SphericalProjection.from_dict(projection.to_dict())
    assert again.to_dict() == projection.to_dict()


@pytest.mark.parametrize(
    ("points", "labels"),
    [
        (np.zeros((5, 4), np.float32) + 1, None),  # 4 columns
        (np.ones(3, np.float32), None),  # 1-D
        (np.zeros((0, 3), np.float32), None),  # empty cloud
        (np.array([[1, 2, np.nan]], np.float32), None),
        (np.array([[1, 2, np.inf]], np.float64), None),
        (np.array([[0, 0, 0], [1, 0, 0]], np.float32), None),  # a point at the origin
        (np.ones((2, 3), np.complex64), None),
        ([[1.0, 0.0, 0.0]], None),  # not an array
        (np.ones((3, 3), np.float32), np.zeros(2, np.int64)),  # label count != point count
        (np.ones((3, 3), np.float32), np.zeros(3, np.float32)),  # float labels
        (np.ones((3, 3), np.float32), -np.ones(3, np.int64)),  # negative labels
    ],
)
def test_bad_input_raises_input_array_error(points: object, labels: object) -> None:
    with pytest.raises(InputArrayError) as info:
        points_to_grid(points, 4, labels=labels)
    assert isinstance(info.value, SphnetError) and str(info.value)


def test_bad_settings_and_mismatched_predictions_raise_clear_errors() -> None:
    points = np.ones((3, 3), np.float32)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ConfigError, match="bandwidth"):
            points_to_grid(points, bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="max_label_range"):
        points_to_grid(points, 4, max_label_range=-1.0)
    projection = SphericalProjection(4)
    encoded = projection.encode(points)
    with pytest.raises(InputArrayError, match="spatial shape"):
        projection.decode(encoded, torch.zeros(6, 10, 10))
    with pytest.raises(InputArrayError, match=r"\[C, H, W\]"):
        projection.decode(encoded, torch.zeros(8, 8, dtype=torch.int64))
