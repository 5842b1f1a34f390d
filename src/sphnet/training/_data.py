"""Training data: epoch subsets of several datasets, augmentation, the on-disk cache, start-up statistics.

Randomness is a pure function of (seed, epoch, scan): the epoch's subset and order come from
``numpy.random.default_rng([seed, epoch])`` and each scan's augmentation from streams of
``(seed, epoch, flat_index)`` (:mod:`sphnet.training.augment`), so results do not depend on worker count,
resumption or rank.
A flat index runs over the training datasets one after another (dataset d owns ``offsets[d] ..``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from sphnet._io import atomic_open
from sphnet.data.datasets import LidarDataset
from sphnet.errors import InputFileError
from sphnet.nn import PointQueries
from sphnet.projection import Projection, range_moments
from sphnet.training.augment import Augmentation
from sphnet.training.config import AugmentationConfig
from sphnet.training.losses import count_labels

__all__ = [
    "EpochSubsetSampler",
    "ScanStatistics",
    "TrainingBatch",
    "TrainingScan",
    "TrainingScans",
    "collate_scans",
    "epoch_subset",
]


def epoch_subset(sizes: Sequence[int], scans_per_epoch: int | None, seed: int, epoch: int) -> np.ndarray:
    """Flat indices `[M]` of the epoch: min(N, size_d) random scans of every dataset d, shuffled together."""
    rng = np.random.default_rng([seed, epoch])
    parts = []
    offset = 0
    for size in sizes:
        take = size if scans_per_epoch is None else min(scans_per_epoch, size)
        parts.append(offset + rng.permutation(size)[:take])
        offset += size
    flat = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    return flat[rng.permutation(flat.size)].astype(np.int64)


class EpochSubsetSampler(Sampler[tuple[int, int]]):
    """Yields (epoch, flat index) pairs of the epoch's subset; with several ranks, every rank its share.

    Like ``DistributedSampler``: the subset is padded by wrapping to a multiple of ``world_size`` and rank r
    takes entries r, r + world_size, ... Call :meth:`set_epoch` before each epoch.
    """

    def __init__(
        self, sizes: Sequence[int], scans_per_epoch: int | None, seed: int, rank: int = 0, world_size: int = 1
    ) -> None:
        self.sizes = list(sizes)
        self.scans_per_epoch = scans_per_epoch
        self.seed = seed
        self.rank = rank
        self.world_size = world_size
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _indices(self) -> np.ndarray:
        flat = epoch_subset(self.sizes, self.scans_per_epoch, self.seed, self.epoch)
        total = math.ceil(flat.size / self.world_size) * self.world_size
        if total > flat.size:
            flat = np.concatenate([flat, flat[: total - flat.size]])
        return flat[self.rank :: self.world_size]

    def __iter__(self) -> Iterator[tuple[int, int]]:
        for i in self._indices():
            yield (self.epoch, int(i))

    def __len__(self) -> int:
        return int(self._indices().size)


class _Datasets:
    """Several datasets addressed by one flat index."""

    def __init__(self, datasets: Sequence[LidarDataset]) -> None:
        self.datasets = list(datasets)
        self.sizes = [len(d) for d in self.datasets]
        self.offsets = np.cumsum([0, *self.sizes])

    def locate(self, flat: int) -> tuple[int, int]:
        d = int(np.searchsorted(self.offsets, flat, side="right") - 1)
        return d, flat - int(self.offsets[d])


@dataclass(frozen=True, eq=False)
class TrainingScan:
    """One training scan as the network sees it.

    Attributes:
        input: `[C, H, W]` float32; target: `[H, W]` int64 cell labels (0 = ignore or empty).
        point_uv, point_input, point_target: a random subset of the scan's labelled points for a point head
            (`[P, 2]` coordinates, `[P, C]` own input channels, `[P]` labels), or None without one.
    """

    input: torch.Tensor
    target: torch.Tensor
    point_uv: torch.Tensor | None = None
    point_input: torch.Tensor | None = None
    point_target: torch.Tensor | None = None


@dataclass(frozen=True, eq=False)
class TrainingBatch:
    """Scans stacked for one step: input `[B, C, H, W]`, target `[B, H, W]`, and for a point head the
    points of all scans (:class:`sphnet.nn.PointQueries`) with their labels `[M]`."""

    input: torch.Tensor
    target: torch.Tensor
    points: PointQueries | None = None
    point_target: torch.Tensor | None = None

    def to(self, device: torch.device) -> TrainingBatch:
        """The batch on ``device``."""
        return TrainingBatch(
            self.input.to(device, non_blocking=True),
            self.target.to(device, non_blocking=True),
            None if self.points is None else self.points.to(device),
            None if self.point_target is None else self.point_target.to(device, non_blocking=True),
        )


def collate_scans(scans: Sequence[TrainingScan]) -> TrainingBatch:
    """Stack inputs and targets; concatenate the point subsets (when the scans carry them)."""
    batch = TrainingBatch(torch.stack([s.input for s in scans]), torch.stack([s.target for s in scans]))
    if scans[0].point_uv is None:
        return batch
    points = PointQueries.concat([(s.point_uv, s.point_input) for s in scans])  # type: ignore[misc]
    return dataclasses.replace(batch, points=points, point_target=torch.cat([s.point_target for s in scans]))  # type: ignore[misc]


class TrainingScans(Dataset):
    """(epoch, flat index) -> :class:`TrainingScan` for training.

    Each cloud is augmented before projection by :class:`~sphnet.training.augment.Augmentation` of
    ``augmentation`` (default: none). With ``point_samples`` > 0 each scan also carries that many of its
    labelled points (all when it has fewer; drawn with ``default_rng([seed, epoch, flat, 1])``) for a point
    head's loss. With ``cache_dir`` (no random augmentation, no point samples), projected inputs are stored
    as ``<sha1>.pt`` and re-read.
    """

    def __init__(
        self,
        datasets: Sequence[LidarDataset],
        projection: Projection,
        *,
        augmentation: AugmentationConfig | None = None,
        seed: int = 0,
        point_samples: int = 0,
        cache_dir: str | Path | None = None,
    ) -> None:
        self.data = _Datasets(datasets)
        self.projection = projection
        self.augment = Augmentation(augmentation or AugmentationConfig(), seed)
        self.seed = seed
        self.point_samples = point_samples
        static = not self.augment.random and point_samples == 0
        self.cache_dir = Path(cache_dir) if cache_dir is not None and static else None
        self._projection_key = json.dumps(projection.to_dict(), sort_keys=True)

    def __len__(self) -> int:
        return int(self.data.offsets[-1])

    def _cache_path(self, d: int, sample_id: str) -> Path:
        assert self.cache_dir is not None
        ds = self.data.datasets[d]
        key = json.dumps(
            [self._projection_key, ds.name, str(Path(ds.root).resolve()), ds.label_map.name, sample_id]
        )
        return self.cache_dir / f"{hashlib.sha1(key.encode()).hexdigest()}.pt"

    def __getitem__(self, item: tuple[int, int]) -> TrainingScan:
        epoch, flat = item
        d, local = self.data.locate(flat)
        dataset = self.data.datasets[d]
        if self.cache_dir is not None:
            # the scan id names the file; listing ids needs no read of the scan itself
            scan_id = str(dataset._items[local])
            path = self._cache_path(d, scan_id)
            if path.is_file():
                try:
                    cached = torch.load(path, weights_only=True)
                    return TrainingScan(cached["input"], cached["target"])
                except Exception:  # a damaged cache file is rebuilt
                    pass
        sample = dataset[local]
        if sample.labels is None:
            raise InputFileError(
                sample.scan.metadata.get("path", sample.scan_id),
                f"{dataset.name}: training scan {sample.scan_id} has no labels",
            )
        points, labels, intensity = self.augment(sample, epoch, flat)
        encoded = self.projection.encode(points, labels, intensity=intensity)
        assert encoded.target is not None and encoded.point_target is not None
        x, y = encoded.input.contiguous(), encoded.target.contiguous()
        if self.cache_dir is not None:
            with atomic_open(path, "wb") as fh:
                torch.save({"input": x, "target": y}, fh)
        if self.point_samples == 0:
            return TrainingScan(x, y)
        labelled = torch.nonzero(encoded.point_target > 0).squeeze(1).numpy()
        if labelled.size > self.point_samples:
            rng = np.random.default_rng([self.seed, epoch, flat, 1])
            labelled = np.sort(rng.choice(labelled, self.point_samples, replace=False))
        chosen = torch.from_numpy(labelled)
        return TrainingScan(
            x,
            y,
            encoded.point_uv[chosen].contiguous(),
            encoded.point_input[chosen].contiguous(),
            encoded.point_target[chosen].contiguous(),
        )


class ScanStatistics(Dataset):
    """flat index -> (sum r, sum r^2, occupied cells, labelled-cell counts `[C]`) of one scan.

    Ranges are those of the cells' closest points (what the network sees); counts are of the cell labels,
    C the classes of the datasets' taxonomy.
    """

    def __init__(self, datasets: Sequence[LidarDataset], projection: Projection, indices: np.ndarray) -> None:
        self.data = _Datasets(datasets)
        self.projection = projection
        self.indices = indices
        self.num_classes = datasets[0].taxonomy.num_classes

    def __len__(self) -> int:
        return int(self.indices.size)

    def __getitem__(self, index: int) -> tuple[float, float, int, torch.Tensor]:
        d, local = self.data.locate(int(self.indices[index]))
        dataset = self.data.datasets[d]
        sample = dataset[local]
        if sample.labels is None:  # found here, before the run writes anything, as TrainingScans would
            raise InputFileError(
                sample.scan.metadata.get("path", sample.scan_id),
                f"{dataset.name}: training scan {sample.scan_id} has no labels",
            )
        encoded = self.projection.encode(sample.points, sample.labels, intensity=sample.scan.intensity)
        total, total_sq, count = range_moments(encoded)
        targets = [] if encoded.target is None else [encoded.target]
        return total, total_sq, count, count_labels(targets, self.num_classes)
