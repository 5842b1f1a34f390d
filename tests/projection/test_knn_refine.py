"""RangeNet++-style kNN label refinement (sphnet.projection.knn) against a brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sphnet.errors import ConfigError, InputArrayError
from sphnet.projection import KnnParameters, knn_refine_labels


def _reference(
    range_image: np.ndarray,
    label_image: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    ranges: np.ndarray,
    num_classes: int,
    k: int,
    window: int,
    sigma: float,
    cutoff: float | None,
    wrap: bool,
) -> np.ndarray:
    """One point at a time, straight from the definition (float32 arithmetic like the implementation)."""
    height, width = range_image.shape
    half = window // 2
    offsets = [(di, dj) for di in range(-half, half + 1) for dj in range(-half, half + 1)]
    gauss = np.array([math.exp(-(di * di + dj * dj) / (2 * sigma * sigma)) for di, dj in offsets])
    weight = (1.0 - gauss / gauss.sum()).astype(np.float32)
    out = np.empty(len(rows), dtype=np.int64)
    for p, (row, col, r_p) in enumerate(zip(rows, cols, ranges.astype(np.float32), strict=True)):
        candidates = []
        for q, (di, dj) in enumerate(offsets):
            rr, cc = row + di, col + dj
            if wrap:
                cc %= width
            inside = 0 <= rr < height and 0 <= cc < width
            r_q = np.float32(range_image[rr, cc]) if inside else np.float32(np.inf)
            if not (r_q > 0 and np.isfinite(r_q)):
                r_q = np.float32(np.inf)
            label = int(label_image[rr, cc]) if inside else 0
            d = np.float32(0.0) if (di, dj) == (0, 0) else np.float32(abs(r_q - r_p)) * weight[q]
            candidates.append((float(d), q, label))
        candidates.sort()
        votes = np.zeros(num_classes, dtype=np.int64)
        for d, _, label in candidates[:k]:
            if math.isfinite(d) and (cutoff is None or d <= cutoff):
                votes[label] += 1
        if votes[1:].max() > 0:
            out[p] = 1 + int(np.argmax(votes[1:]))
        else:
            out[p] = int(label_image[row, col])
    return out


def _random_case(seed: int, height: int, width: int, n: int, num_classes: int, integer_ranges: bool):
    rng = np.random.default_rng(seed)
    if integer_ranges:  # many exact ties in the distances
        range_image = rng.integers(0, 4, size=(height, width)).astype(np.float32)
    else:
        range_image = rng.uniform(1, 6, size=(height, width)).astype(np.float32)
        range_image[rng.random((height, width)) < 0.3] = -1.0  # empty pixels
    label_image = rng.integers(0, num_classes, size=(height, width))
    rows = rng.integers(0, height, n)
    cols = rng.integers(0, width, n)
    ranges = (range_image[rows, cols].clip(min=1) + rng.normal(0, 0.7, n)).clip(min=0.1).astype(np.float32)
    if integer_ranges:
        ranges = np.round(ranges).clip(min=1).astype(np.float32)
    return range_image, label_image, rows, cols, ranges


@pytest.mark.parametrize(
    ("k", "window", "sigma", "cutoff", "wrap", "integer_ranges"),
    [
        (5, 5, 1.0, 1.0, False, False),
        (5, 5, 1.0, 1.0, True, False),
        (7, 7, 1.0, 2.0, True, False),
        (3, 3, 0.5, None, False, False),
        (5, 5, 1.0, 1.0, True, True),
        (9, 3, 2.0, 0.5, False, True),
        (1, 1, 1.0, 1.0, True, False),
    ],
)
def test_matches_brute_force_reference(k, window, sigma, cutoff, wrap, integer_ranges) -> None:
    num_classes = 5
    case = _random_case(window * 100 + k, 6, 9, 120, num_classes, integer_ranges)
    got = knn_refine_labels(
        *[torch.from_numpy(np.asarray(a)) for a in case],
        num_classes,
        k=k,
        window=window,
        sigma=sigma,
        cutoff=cutoff,
        wrap_columns=wrap,
    )
    expected = _reference(*case, num_classes, k, window, sigma, cutoff, wrap)
    assert np.array_equal(got.numpy(), expected)


def test_narrow_image_with_wrapped_columns_matches_reference() -> None:
    case = _random_case(11, 4, 2, 40, 4, False)  # width 2 < window 5: columns repeat
    got = knn_refine_labels(*case, 4, wrap_columns=True)
    assert np.array_equal(got.numpy(), _reference(*case, 4, 5, 5, 1.0, 1.0, True))


def test_chunk_size_does_not_change_the_result() -> None:
    case = _random_case(12, 10, 20, 500, 6, False)
    full = knn_refine_labels(*case, 6, wrap_columns=True)
    for chunk in (1, 7, 128):
        assert torch.equal(knn_refine_labels(*case, 6, wrap_columns=True, chunk_size=chunk), full)


def test_wrap_columns_lets_neighbours_across_the_seam_vote() -> None:
    range_image = np.zeros((3, 8), np.float32)
    label_image = np.zeros((3, 8), np.int64)
    range_image[:, 7], label_image[:, 7] = 10.0, 3  # last column: a surface at 10 m, class 3
    range_image[1, 0], label_image[1, 0] = 2.0, 1  # first column: a closer point of class 1
    args = (range_image, label_image, np.array([1]), np.array([0]), np.array([10.0], np.float32), 4)
    assert int(knn_refine_labels(*args, wrap_columns=True)[0]) == 3
    assert int(knn_refine_labels(*args, wrap_columns=False)[0]) == 1  # only its own pixel (class 1) votes


def test_class_zero_never_wins_and_empty_neighbourhood_keeps_pixel_label() -> None:
    range_image = np.full((5, 5), 4.0, np.float32)
    label_image = np.zeros((5, 5), np.int64)
    label_image[2, 2] = 2
    got = knn_refine_labels(range_image, label_image, np.array([2]), np.array([2]), np.array([4.0]), 3)
    assert int(got[0]) == 2  # four class-0 votes and one class-2 vote: class 2
    lonely = np.zeros((5, 5), np.float32)
    got = knn_refine_labels(lonely, label_image, np.array([2]), np.array([2]), np.array([4.0]), 3)
    assert int(got[0]) == 2


def test_empty_query_returns_empty_labels() -> None:
    empty = torch.zeros(0, dtype=torch.int64)
    out = knn_refine_labels(
        torch.ones(2, 2), torch.ones(2, 2, dtype=torch.int64), empty, empty, torch.zeros(0), 3
    )
    assert out.shape == (0,) and out.dtype == torch.int64


@pytest.mark.parametrize(
    "kwargs",
    [
        {"window": 4},
        {"window": 0},
        {"k": 0},
        {"k": 26},
        {"sigma": 0.0},
        {"sigma": float("nan")},
        {"chunk_size": 0},
    ],
)
def test_bad_parameters_raise_config_error(kwargs: dict) -> None:
    case = _random_case(1, 3, 3, 4, 3, False)
    with pytest.raises(ConfigError):
        knn_refine_labels(*case, 3, **kwargs)


def test_knn_parameters_validate_and_default_to_rangenet() -> None:
    assert KnnParameters() == KnnParameters(k=5, window=5, sigma=1.0, cutoff=1.0)
    with pytest.raises(ConfigError):
        KnnParameters(window=6)


def test_bad_arrays_raise_input_array_error() -> None:
    range_image, label_image, rows, cols, ranges = _random_case(2, 4, 4, 5, 3, False)
    with pytest.raises(InputArrayError, match="label_image"):
        knn_refine_labels(range_image, label_image[:3], rows, cols, ranges, 3)
    with pytest.raises(InputArrayError, match="point_range"):
        knn_refine_labels(range_image, label_image, rows, cols, ranges[:4], 3)
    with pytest.raises(InputArrayError, match="positive, finite"):
        knn_refine_labels(range_image, label_image, rows, cols, ranges * np.nan, 3)
    with pytest.raises(InputArrayError, match="outside"):
        knn_refine_labels(range_image, label_image, rows + 10, cols, ranges, 3)
    with pytest.raises(InputArrayError, match="labels must lie"):
        knn_refine_labels(range_image, label_image + 5, rows, cols, ranges, 3)
    with pytest.raises(InputArrayError, match="numpy array or torch tensor"):
        knn_refine_labels(range_image.tolist(), label_image, rows, cols, ranges, 3)
    with pytest.raises(ConfigError, match="num_classes"):
        knn_refine_labels(range_image, label_image, rows, cols, ranges, 1)
