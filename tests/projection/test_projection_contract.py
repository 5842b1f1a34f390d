"""The projection contract, the same for every kind: encode, decode (class 0 never predicted, kNN), the
registry, to_dict round trips, input specs and range statistics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sphnet.errors import ConfigError, InputArrayError
from sphnet.projection import (
    DEFAULT_MAX_RANGE,
    InputSpec,
    RangeNormalization,
    RangeProjection,
    SphericalProjection,
    bilinear_point_scores,
    list_projections,
    projection_from_dict,
    range_moments,
)

PROJECTIONS = {
    "sphere": SphericalProjection(8),
    "range_image": RangeProjection(height=16, width=64, fov_up_deg=20.0, fov_down_deg=-30.0),
}


def _cloud(n: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=(n, 3))
    direction[:, 2] *= 0.3  # mostly near the horizon, inside the range image's field of view
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    points = (direction * rng.uniform(2.0, 40.0, size=(n, 1))).astype(np.float32)
    return points, rng.integers(0, 6, size=n).astype(np.uint8)


def _one_hot(target: torch.Tensor, classes: int = 6) -> torch.Tensor:
    return torch.nn.functional.one_hot(target, classes).permute(2, 0, 1).float()  # [C, H, W]


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_encode_gives_input_target_and_decode_returns_winner_labels(kind: str) -> None:
    projection = PROJECTIONS[kind]
    points, labels = _cloud()
    enc = projection.encode(points, labels)
    assert projection.kind == kind and projection.in_channels == enc.input.shape[0]
    assert enc.input.dtype == torch.float32 and enc.input.ndim == 3
    assert enc.target is not None and enc.target.dtype == torch.int64
    assert enc.target.shape == enc.input.shape[1:] and enc.num_points == len(points)
    decoded = projection.decode(enc, _one_hot(enc.target))
    point_labels = decoded.points
    assert point_labels.shape == (len(points),) and point_labels.dtype == torch.int64
    assert decoded.cells.shape == enc.image_shape
    won = enc.won_cell
    truth = torch.from_numpy(labels.astype(np.int64))
    labelled_winners = won & (truth > 0)
    assert bool(labelled_winners.any())
    assert torch.equal(point_labels[labelled_winners], truth[labelled_winners])


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_decode_never_predicts_ignore(kind: str) -> None:
    projection = PROJECTIONS[kind]
    points, _ = _cloud(seed=1)
    enc = projection.encode(points)
    assert enc.target is None
    logits = torch.zeros((6, *enc.input.shape[1:]))
    logits[0] = 10.0  # class 0 scores highest everywhere
    logits[3] = 1.0
    decoded = projection.decode(enc, logits, method="knn")
    assert torch.all(decoded.points == 3) and torch.all(decoded.cells == 3)


def test_sphere_knn_relabels_only_points_that_lost_their_cell() -> None:
    projection = PROJECTIONS["sphere"]
    points, labels = _cloud(seed=2)
    enc = projection.encode(points, labels)
    logits = torch.randn((6, 16, 16), generator=torch.Generator().manual_seed(0))
    plain = projection.decode(enc, logits, method="cell").points
    refined = projection.decode(enc, logits, method="knn").points
    won = enc.won_cell
    assert torch.equal(plain[won], refined[won])
    assert not torch.equal(plain[~won], refined[~won])  # the vote changed some of the others


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_empty_cloud_and_wrong_logits_raise(kind: str) -> None:
    projection = PROJECTIONS[kind]
    with pytest.raises(InputArrayError, match="empty"):
        projection.encode(np.zeros((0, 3), np.float32))
    enc = projection.encode(_cloud()[0])
    with pytest.raises(InputArrayError, match="spatial shape"):
        projection.decode(enc, torch.zeros(6, 3, 3))
    with pytest.raises(InputArrayError, match=r"\[C, H, W\]"):
        projection.decode(enc, torch.zeros(3, 3))


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_encoded_fields_agree_with_each_other(kind: str) -> None:
    projection = PROJECTIONS[kind]
    points, _ = _cloud(seed=3)
    enc = projection.encode(points)
    h, w = enc.image_shape
    assert enc.point_cell.min() >= 0 and enc.point_cell.max() < h * w
    # every occupied cell has exactly one winner, and empty cells have range 0 (the one sentinel)
    winners = torch.bincount(enc.point_cell[enc.won_cell], minlength=h * w).reshape(h, w)
    assert torch.equal(winners, enc.occupancy.long())
    assert torch.all(enc.cell_range[~enc.occupancy] == 0) and torch.all(enc.cell_range[enc.occupancy] > 0)
    # a winner's range is its cell's range; every other point of the cell is at least as far
    cell_r = enc.cell_range.reshape(-1)[enc.point_cell]
    assert torch.equal(cell_r[enc.won_cell], enc.point_range[enc.won_cell])
    assert torch.all(enc.point_range >= cell_r)
    norm = np.linalg.norm(points.astype(np.float64), axis=1)
    assert np.allclose(enc.point_range.numpy(), norm, rtol=1e-6)


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_to_dict_round_trips_through_the_registry(kind: str) -> None:
    projection = PROJECTIONS[kind].with_range_normalization(RangeNormalization(10.0, 5.0))
    assert kind in list_projections()
    rebuilt = projection_from_dict(projection.to_dict())
    assert type(rebuilt) is type(projection) and rebuilt.to_dict() == projection.to_dict()
    points, _ = _cloud(seed=4)
    assert torch.equal(rebuilt.encode(points).input, projection.encode(points).input)
    with pytest.raises(ConfigError, match="kind"):
        projection_from_dict({**projection.to_dict(), "kind": "cylinder"})


def test_range_normalization_changes_only_the_range_channel() -> None:
    points, _ = _cloud(seed=5)
    norm = RangeNormalization(20.0, 2.0)
    for projection in PROJECTIONS.values():
        before = projection.encode(points)
        after = projection.with_range_normalization(norm).encode(points)
        occupied = before.occupancy
        expected = (before.cell_range[occupied] - 20.0) / 2.0
        assert torch.allclose(after.input[0][occupied], expected, atol=1e-5)
        assert torch.equal(after.input[1:], before.input[1:])
    xyz = RangeProjection(height=16, width=64, channels=("x", "y"))
    assert xyz.with_range_normalization(norm) == xyz


def test_range_moments_sum_the_occupied_cells() -> None:
    points, _ = _cloud(seed=6)
    enc = PROJECTIONS["sphere"].encode(points)
    total, total_sq, count = range_moments(enc)
    r = enc.cell_range[enc.occupancy].double()
    assert count == int(enc.occupancy.sum()) and count > 100
    assert total == pytest.approx(float(r.sum())) and total_sq == pytest.approx(float((r * r).sum()))
    norm = RangeNormalization.from_moments(total, total_sq, count)
    assert norm.mean == pytest.approx(float(r.mean())) and norm.std == pytest.approx(
        float(r.std(unbiased=False))
    )
    with pytest.raises(InputArrayError, match="no occupied"):
        RangeNormalization.from_moments(0.0, 0.0, 0)


def test_check_input_spec_refuses_a_network_that_reads_something_else() -> None:
    sphere, image = PROJECTIONS["sphere"], PROJECTIONS["range_image"]
    sphere.check_input_spec(InputSpec("sphere", 2, bandwidth=8))
    with pytest.raises(ConfigError, match="bandwidth 16"):
        sphere.check_input_spec(InputSpec("sphere", 2, bandwidth=16))
    with pytest.raises(ConfigError, match="range_image"):
        sphere.check_input_spec(InputSpec("range_image", 2))
    image.check_input_spec(InputSpec("range_image", 1, size_multiple=(8, 16)))
    with pytest.raises(ConfigError, match="multiple"):
        image.check_input_spec(InputSpec("range_image", 1, size_multiple=(1, 128)))
    with pytest.raises(ConfigError, match="channels"):
        image.check_input_spec(InputSpec("range_image", 5))


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_point_coordinates_round_to_the_points_cell_and_point_input_is_the_winners_input(kind: str) -> None:
    projection = PROJECTIONS[kind]
    points, _ = _cloud(seed=7)
    enc = projection.encode(points)
    h, w = enc.image_shape
    rows = torch.floor(enc.point_uv[:, 0] + 0.5).clamp(0, h - 1).long()
    cols = torch.floor(enc.point_uv[:, 1] + 0.5).long() % w
    agree = (rows * w + cols == enc.point_cell).float().mean()
    assert agree > 0.999  # exact but for points within float32 rounding of a cell edge
    won = enc.won_cell
    cell_input = enc.input.reshape(enc.input.shape[0], -1)[:, enc.point_cell[won]].T
    assert torch.allclose(enc.point_input[won], cell_input, atol=1e-5)


def test_bilinear_decoder_weights_neighbours_by_position_and_range() -> None:
    b = 8
    projection = SphericalProjection(b)
    from sphnet.projection import grid_directions

    directions = grid_directions(b)  # [2b, 2b, 3] cell centres
    # a wall cell (30 m, class 2) beside a pole cell (5 m, class 1); a wall point at 31 m lies three
    # quarters of the way towards the pole cell's centre, inside the pole cell, which the pole wins
    wall, pole = directions[8, 3] * 30.0, directions[8, 4] * 5.0
    behind = torch.nn.functional.normalize(0.25 * directions[8, 3] + 0.75 * directions[8, 4], dim=0) * 31.0
    points = torch.stack([wall, pole, behind]).float()
    enc = projection.encode(points)
    assert enc.won_cell.tolist() == [True, True, False]
    logits = torch.zeros(6, 2 * b, 2 * b)
    logits[2, 8, 3] = logits[1, 8, 4] = 10.0
    cell = projection.decode(enc, logits, method="cell").points
    bilinear = projection.decode(enc, logits, method="bilinear").points
    assert cell.tolist()[:2] == bilinear.tolist()[:2] == [2, 1]  # cell centres keep their own class
    assert int(cell[2]) == 1 and int(bilinear[2]) == 2  # the range gate prefers the wall at its range
    no_gate = bilinear_point_scores(enc, logits.softmax(0), range_scale=1e9)
    assert int(no_gate[2, 1:].argmax()) + 1 == 1  # without the gate, position alone picks the pole


def test_head_decoder_takes_the_point_logits_and_never_class_0() -> None:
    projection = PROJECTIONS["sphere"]
    points, _ = _cloud(seed=8)
    enc = projection.encode(points)
    logits = torch.zeros(6, 16, 16)
    point_logits = torch.zeros(len(points), 6)
    point_logits[:, 0] = 5.0
    point_logits[::2, 4] = 1.0
    decoded = projection.decode(enc, logits, method="head", point_logits=point_logits)
    assert decoded.points[::2].eq(4).all() and decoded.points[1::2].eq(1).all()
    with pytest.raises(InputArrayError, match="point_logits"):
        projection.decode(enc, logits, method="head")
    with pytest.raises(ConfigError, match="decoder"):
        projection.decode(enc, logits, method="nearest")


@pytest.mark.parametrize("kind", list(PROJECTIONS))
@pytest.mark.parametrize("far", [[0.0, 0.0, 1e5], [3e19, -2e19, 1e19]])
def test_a_point_beyond_the_maximum_range_changes_nothing_else_and_gets_label_0(kind: str, far: list) -> None:
    projection = PROJECTIONS[kind]
    points, labels = _cloud(seed=9)
    before = projection.encode(points, labels)
    with_far = np.concatenate([points, np.array([far], np.float32)])
    after = projection.encode(with_far, np.concatenate([labels, [3]]).astype(np.uint8))
    assert torch.equal(after.input, before.input) and torch.equal(after.target, before.target)
    for name in ("point_cell", "won_cell", "point_range", "point_input", "point_target"):
        assert torch.equal(getattr(after, name)[:-1], getattr(before, name)), name
    assert after.point_in_range.tolist() == [True] * len(points) + [False]
    assert not bool(after.won_cell[-1]) and float(after.point_range[-1]) == projection.max_range
    assert int(after.point_target[-1]) == 0
    logits = torch.randn(6, *after.image_shape, generator=torch.Generator().manual_seed(1))
    for method in ("cell", "knn", "bilinear"):
        a = projection.decode(after, logits, method=method).points
        b = projection.decode(before, logits, method=method).points
        assert torch.equal(a[:-1], b) and int(a[-1]) == 0, method


@pytest.mark.parametrize(
    ("kind", "spec"),
    [("sphere", InputSpec("sphere", 2, bandwidth=8)), ("range_image", InputSpec("range_image", 1))],
)
def test_config_max_range_defaults_only_when_absent_and_refuses_zero(kind: str, spec: InputSpec) -> None:
    cls = type(PROJECTIONS[kind])
    assert cls.from_options({}, spec).max_range == DEFAULT_MAX_RANGE
    assert cls.from_options({"max_range": None}, spec).max_range == DEFAULT_MAX_RANGE
    assert cls.from_options({"max_range": 80}, spec).max_range == 80.0
    for bad in (0, -5.0, "far", float("inf")):
        with pytest.raises(ConfigError, match=r"projection\.max_range.*got"):
            cls.from_options({"max_range": bad}, spec)
