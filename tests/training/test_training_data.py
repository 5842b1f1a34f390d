"""Training data: epoch subsets, the sampler's shares per rank, and the training scans (rotation, cache)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.data.datasets import open_dataset
from sphnet.errors import ConfigError
from sphnet.projection import SphericalProjection
from sphnet.training._data import (
    EpochSubsetSampler,
    ScanStatistics,
    TrainingScans,
    WeightClasses,
    collate_scans,
    epoch_subset,
)
from sphnet.training.config import AugmentationConfig
from sphnet.training.losses import class_weights

SPHERE = SphericalProjection(8)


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
def sim(simulated_dataset):
    return open_dataset("simulated", simulated_dataset(["vlp16"], scans=2, seed=7))


def test_training_scans_rotation_is_seeded_per_epoch_and_scan(sim) -> None:
    scans = TrainingScans([sim], SPHERE, augmentation=AugmentationConfig(rotation="so3"), seed=3)
    first, again = scans[(0, 1)], scans[(0, 1)]
    x, y = first.input, first.target
    assert torch.equal(x, again.input) and torch.equal(y, again.target)
    x_next = scans[(1, 1)].input
    assert not torch.equal(x, x_next)
    x_plain = TrainingScans([sim], SPHERE)[(0, 1)].input
    assert not torch.equal(x, x_plain)
    assert x.shape == (2, 16, 16) and y.shape == (16, 16)


def test_training_scans_cache_returns_the_stored_grids(sim, tmp_path: Path) -> None:
    scans = TrainingScans([sim, sim], SPHERE, cache_dir=tmp_path / "cache")
    first = scans[(0, 3)]
    files = list((tmp_path / "cache").glob("*.pt"))
    assert len(files) == 1
    cached = scans[(5, 3)]
    assert torch.equal(cached.input, first.input) and torch.equal(cached.target, first.target)
    fresh = TrainingScans([sim], SPHERE)[(0, 1)]  # flat 3 = second dataset, scan 1
    assert torch.equal(fresh.input, first.input)
    # another projection gets other cache entries
    other = TrainingScans([sim], SphericalProjection(4), cache_dir=tmp_path / "cache")[(0, 1)]
    assert other.input.shape == (2, 8, 8) and len(list((tmp_path / "cache").glob("*.pt"))) == 2


def test_training_scans_carry_a_seeded_subset_of_labelled_points_for_a_point_head(sim) -> None:
    scans = TrainingScans([sim], SPHERE, seed=5, point_samples=300)
    scan = scans[(0, 0)]
    assert scan.point_uv.shape == (300, 2) and scan.point_input.shape == (300, 2)
    assert scan.point_target.shape == (300,) and bool((scan.point_target > 0).all())
    again, other_epoch = scans[(0, 0)], scans[(1, 0)]
    assert torch.equal(scan.point_uv, again.point_uv) and not torch.equal(scan.point_uv, other_epoch.point_uv)
    # the subset is drawn from the encoded scan: each sampled point's label is its own label
    encoded = SPHERE.encode(sim[0].points, sim[0].labels)
    rows = [int(torch.nonzero((encoded.point_uv == uv).all(dim=1))[0]) for uv in scan.point_uv[:20]]
    assert torch.equal(encoded.point_target[rows], scan.point_target[:20])
    batch = collate_scans([scan, scans[(0, 1)]])
    assert batch.input.shape == (2, 2, 16, 16) and len(batch.points) == 600
    assert batch.points.batch.tolist() == [0] * 300 + [1] * 300 and batch.point_target.shape == (600,)
    plain = collate_scans([TrainingScans([sim], SPHERE)[(0, 0)]])
    assert plain.points is None and plain.point_target is None


def test_sampler_pads_an_uneven_epoch_by_wrapping() -> None:
    shards = []
    for rank in range(2):
        sampler = EpochSubsetSampler([5], None, seed=0, rank=rank, world_size=2)
        shards.append([i for _, i in sampler])
    assert len(shards[0]) == len(shards[1]) == 3  # 5 scans -> 6 entries, the first one repeated
    whole = epoch_subset([5], None, seed=0, epoch=0).tolist()
    assert sorted(shards[0] + shards[1]) == sorted([*whole, whole[0]])


# SemanticKITTI raw ids of the simulator's labels (sphnet/data/label_maps/semantickitti.yaml)
TRUNK, POLE = 71, 80


def test_weight_classes_relabel_the_named_raw_classes_and_fold_back_to_their_class(sim) -> None:
    weighed = WeightClasses.resolve(["trunk", "Pole"], [sim])
    taxonomy = sim.taxonomy
    assert weighed.classes == (taxonomy.class_id("vegetation"), taxonomy.class_id("man-made"))
    assert weighed.total == taxonomy.num_classes + 2
    sample = sim[0]
    extended = weighed.labels(sample, 0)
    raw = sample.scan.labels
    c = taxonomy.num_classes
    assert np.array_equal(extended == c, (raw == TRUNK) & (sample.labels > 0))
    assert np.array_equal(extended == c + 1, (raw == POLE) & (sample.labels > 0))
    assert (extended == c).any() and (extended == c + 1).any()
    fold = np.array([*range(c), *weighed.classes])
    assert np.array_equal(fold[extended], sample.labels)
    assert WeightClasses.resolve([], [sim]) is None


def test_training_scans_and_statistics_carry_weight_classes_that_fold_to_the_plain_targets(sim) -> None:
    weighed = WeightClasses.resolve(["trunk", "pole"], [sim])
    c = sim.taxonomy.num_classes
    fold = torch.tensor([*range(c), *weighed.classes])
    plain = TrainingScans([sim], SPHERE, seed=5, point_samples=300)[(0, 0)]
    scan = TrainingScans([sim], SPHERE, seed=5, point_samples=300, weight_classes=weighed)[(0, 0)]
    assert torch.equal(scan.input, plain.input) and torch.equal(fold[scan.target], plain.target)
    assert torch.equal(fold[scan.point_target], plain.point_target) and bool((scan.point_target >= c).any())
    indices = np.arange(len(sim))
    counts = sum(ScanStatistics([sim], SPHERE, indices, weighed)[i][3] for i in indices)
    plain_counts = sum(ScanStatistics([sim], SPHERE, indices)[i][3] for i in indices)
    assert counts.shape == (c + 2,) and int(counts[c:].sum()) > 0
    assert torch.equal(torch.zeros(c, dtype=counts.dtype).index_add_(0, fold, counts), plain_counts)


def test_weight_classes_refuse_unknown_names_and_names_of_ignored_raw_classes(sim) -> None:
    with pytest.raises(ConfigError, match=r"no training label map names a raw class 'trnk'.*trunk"):
        WeightClasses.resolve(["trnk"], [sim])
    with pytest.raises(ConfigError, match=r"'unlabeled'.*ignore"):
        WeightClasses.resolve(["unlabeled"], [sim])


def test_a_weight_class_without_cells_weighs_as_its_class(sim) -> None:
    weighed = WeightClasses.resolve(["trunk", "pole"], [sim])
    c = sim.taxonomy.num_classes
    counts = torch.tensor([50, 10, 20, 30, 40, 60, 8, 0])  # no pole cell among the scans counted
    with pytest.warns(UserWarning, match="raw class 'pole' has no labelled cell"):
        weights = weighed.weights(counts, "inverse")
    plain = class_weights(counts[: c + 1], "inverse").tolist()  # the classes and trunk
    assert weights[: c + 1] == pytest.approx(plain)
    assert weights[c + 1] == weights[weighed.classes[1]]


def test_weight_classes_refuse_two_spellings_of_one_raw_class(sim) -> None:
    with pytest.raises(ConfigError, match="'Trunk' and 'trunk' name the same raw class"):
        WeightClasses.resolve(["trunk", "Trunk"], [sim])
