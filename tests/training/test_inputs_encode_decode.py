"""encode / decode for the sphere and range images, and the epoch subsets, sampler and training scans."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.data.datasets import open_dataset
from sphnet.data.simulate.writer import write_dataset
from sphnet.errors import InputArrayError
from sphnet.projection import RangeProjection, SphericalProjection
from sphnet.training._data import EpochSubsetSampler, TrainingScans, epoch_subset
from sphnet.training.inputs import decode, encode, projection_kind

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


def _winners(encoded) -> torch.Tensor:
    s = encoded.sample
    return s.won_cell if hasattr(s, "won_cell") else s.winners


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_encode_gives_input_target_and_decode_returns_winner_labels(kind: str) -> None:
    projection = PROJECTIONS[kind]
    points, labels = _cloud()
    enc = encode(projection, points, labels)
    assert projection_kind(projection) == kind
    assert enc.input.dtype == torch.float32 and enc.input.ndim == 3
    assert enc.target is not None and enc.target.dtype == torch.int64
    assert enc.target.shape == enc.input.shape[1:] and enc.num_points == len(points)
    point_labels = decode(projection, enc, _one_hot(enc.target))
    assert point_labels.shape == (len(points),) and point_labels.dtype == torch.int64
    won = _winners(enc)
    truth = torch.from_numpy(labels.astype(np.int64))
    labelled_winners = won & (truth > 0)
    assert bool(labelled_winners.any())
    assert torch.equal(point_labels[labelled_winners], truth[labelled_winners])


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_decode_never_predicts_ignore(kind: str) -> None:
    projection = PROJECTIONS[kind]
    points, _ = _cloud(seed=1)
    enc = encode(projection, points)
    assert enc.target is None
    logits = torch.zeros((6, *enc.input.shape[1:]))
    logits[0] = 10.0  # class 0 scores highest everywhere
    logits[3] = 1.0
    assert torch.all(decode(projection, enc, logits, knn=True) == 3)


def test_sphere_knn_relabels_only_points_that_lost_their_cell() -> None:
    projection = PROJECTIONS["sphere"]
    points, labels = _cloud(seed=2)
    enc = encode(projection, points, labels)
    logits = torch.randn((6, 16, 16), generator=torch.Generator().manual_seed(0))
    plain = decode(projection, enc, logits, knn=False)
    refined = decode(projection, enc, logits, knn=True)
    won = enc.sample.won_cell
    assert torch.equal(plain[won], refined[won])


@pytest.mark.parametrize("kind", list(PROJECTIONS))
def test_empty_cloud_and_wrong_logits_raise(kind: str) -> None:
    projection = PROJECTIONS[kind]
    with pytest.raises(InputArrayError, match="empty"):
        encode(projection, np.zeros((0, 3), np.float32))
    enc = encode(projection, _cloud()[0])
    with pytest.raises(InputArrayError, match="spatial shape"):
        decode(projection, enc, torch.zeros(6, 3, 3))
    with pytest.raises(InputArrayError, match=r"\[C, H, W\]"):
        decode(projection, enc, torch.zeros(3, 3))


def test_epoch_subset_takes_n_per_dataset_and_depends_on_seed_and_epoch() -> None:
    sizes = [10, 3, 7]
    subset = epoch_subset(sizes, 4, seed=0, epoch=0)
    assert len(subset) == 4 + 3 + 4 and len(set(subset.tolist())) == len(subset)
    per_dataset = np.bincount(np.searchsorted(np.cumsum(sizes), subset, side="right"), minlength=3)
    assert per_dataset.tolist() == [4, 3, 4]
    assert np.array_equal(subset, epoch_subset(sizes, 4, seed=0, epoch=0))
    assert not np.array_equal(subset, epoch_subset(sizes, 4, seed=0, epoch=1))
    assert not np.array_equal(subset, epoch_subset(sizes, 4, seed=1, epoch=0))
    assert sorted(epoch_subset(sizes, None, 0, 0).tolist()) == list(range(20))


def test_sampler_splits_the_epoch_between_ranks() -> None:
    shards = []
    for rank in range(2):
        sampler = EpochSubsetSampler([5, 5], 3, seed=4, rank=rank, world_size=2)
        sampler.set_epoch(2)
        items = list(sampler)
        assert all(epoch == 2 for epoch, _ in items) and len(items) == len(sampler) == 3
        shards.append([i for _, i in items])
    whole = epoch_subset([5, 5], 3, seed=4, epoch=2).tolist()
    assert sorted(shards[0] + shards[1]) == sorted(whole)  # 6 scans, 2 ranks: 3 each, no padding
    assert set(shards[0]).isdisjoint(shards[1])


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("sim")
    write_dataset(root, ["vlp16"], scans=2, seed=7, progress=False)
    return open_dataset("simulated", root)


def test_training_scans_rotation_is_seeded_per_epoch_and_scan(sim) -> None:
    scans = TrainingScans([sim], PROJECTIONS["sphere"], rotation="so3", seed=3)
    x, y = scans[(0, 1)]
    x_again, y_again = scans[(0, 1)]
    assert torch.equal(x, x_again) and torch.equal(y, y_again)
    x_next, _ = scans[(1, 1)]
    assert not torch.equal(x, x_next)
    x_plain, _ = TrainingScans([sim], PROJECTIONS["sphere"])[(0, 1)]
    assert not torch.equal(x, x_plain)
    assert x.shape == (2, 16, 16) and y.shape == (16, 16)


def test_training_scans_cache_returns_the_stored_grids(sim, tmp_path: Path) -> None:
    scans = TrainingScans([sim, sim], PROJECTIONS["sphere"], cache_dir=tmp_path / "cache")
    first = scans[(0, 3)]
    files = list((tmp_path / "cache").glob("*.pt"))
    assert len(files) == 1
    assert torch.equal(scans[(5, 3)][0], first[0]) and torch.equal(scans[(5, 3)][1], first[1])
    fresh = TrainingScans([sim], PROJECTIONS["sphere"])[(0, 1)]  # flat 3 = second dataset, scan 1
    assert torch.equal(fresh[0], first[0])
    # another projection gets other cache entries
    other = TrainingScans([sim], SphericalProjection(4), cache_dir=tmp_path / "cache")[(0, 1)]
    assert other[0].shape == (2, 8, 8) and len(list((tmp_path / "cache").glob("*.pt"))) == 2


def test_sampler_pads_an_uneven_epoch_by_wrapping() -> None:
    shards = []
    for rank in range(2):
        sampler = EpochSubsetSampler([5], None, seed=0, rank=rank, world_size=2)
        shards.append([i for _, i in sampler])
    assert len(shards[0]) == len(shards[1]) == 3  # 5 scans -> 6 entries, the first one repeated
    whole = epoch_subset([5], None, seed=0, epoch=0).tolist()
    assert sorted(shards[0] + shards[1]) == sorted([*whole, whole[0]])
