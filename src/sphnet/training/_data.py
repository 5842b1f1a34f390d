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
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from sphnet._io import atomic_open
from sphnet.data.datasets import LidarDataset, Sample
from sphnet.errors import ConfigError, InputFileError
from sphnet.nn import PointQueries
from sphnet.projection import Projection, range_moments
from sphnet.training.augment import Augmentation
from sphnet.training.config import AugmentationConfig
from sphnet.training.losses import class_weights, count_labels

__all__ = [
    "EpochSubsetSampler",
    "ScanStatistics",
    "TrainingBatch",
    "TrainingScan",
    "TrainingScans",
    "WeightClasses",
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


@dataclass(frozen=True)
class WeightClasses:
    """Raw classes weighed apart (``loss.own_weight_classes``), resolved against the training datasets.

    A labelled point of raw class ``names[j]`` gets the label C + j, its weight class, before augmentation
    and projection, so that the cell and point targets carry it; :class:`~sphnet.training.losses.
    SegmentationLoss` scores it as ``classes[j]`` and weighs it by the frequency of its own cells.

    Attributes:
        names: the raw class names, as the label maps name them.
        classes: `[J]` the class each name's raw ids map to (the same in every dataset).
        raw_ids: per training dataset, per name, the raw ids `[k]` int64 of that name (empty where the
            dataset's label map has no such name).
        num_classes: C, the taxonomy's classes (ignore included).
    """

    names: tuple[str, ...]
    classes: tuple[int, ...]
    raw_ids: tuple[tuple[np.ndarray, ...], ...]
    num_classes: int

    @classmethod
    def resolve(cls, names: Sequence[str], datasets: Sequence[LidarDataset]) -> WeightClasses | None:
        """The weight classes of ``names`` in ``datasets`` (None for no names).

        Raises:
            ConfigError: a name that no dataset's label map knows, or whose raw ids map to the ignore class
                or to different classes.
        """
        if not names:
            return None
        key = "config key 'loss.own_weight_classes'"
        taxonomy = datasets[0].taxonomy
        raw_ids: list[list[np.ndarray]] = [[] for _ in datasets]
        classes: list[int] = []
        for i, name in enumerate(names):
            found: dict[int, str] = {}  # class -> where it was found
            for d, dataset in enumerate(datasets):
                label_map = dataset.label_map
                ids = label_map.raw_ids_named(name)
                for other, earlier in zip(names, raw_ids[d], strict=False):
                    if np.intersect1d(ids, earlier).size:
                        raise ConfigError(f"{key}: '{names[i]}' and '{other}' name the same raw class")
                raw_ids[d].append(ids)
                for r in ids.tolist():
                    c = label_map.table.get(r, label_map.default)
                    where = f"data.train.{d} ({label_map.name}) raw id {r}"
                    found.setdefault(-1 if c is None else int(c), where)
            if not found:
                known = sorted({n for ds in datasets for n in ds.label_map.raw_names.values()})
                raise ConfigError(
                    f"{key}: no training label map names a raw class '{name}'; they name: {', '.join(known)}"
                )
            if len(found) > 1 or next(iter(found)) <= 0:
                where = "; ".join(
                    f"{w} -> {'ignore' if c <= 0 else taxonomy.class_names[c]}" for c, w in found.items()
                )
                raise ConfigError(
                    f"{key}: raw class '{name}' must map to one class other than ignore in every training "
                    f"dataset, got {where}"
                )
            classes.append(next(iter(found)))
        return cls(tuple(names), tuple(classes), tuple(tuple(ids) for ids in raw_ids), taxonomy.num_classes)

    @property
    def total(self) -> int:
        """C + J: the weight classes' count, those of the taxonomy included."""
        return self.num_classes + len(self.names)

    def weights(self, counts: torch.Tensor, mode: str) -> list[float]:
        """`[C + J]` loss weights from labelled-cell counts `[C + J]`: :func:`~sphnet.training.losses.
        class_weights` over the classes and the weight classes with cells; a weight class without cells
        (none in the scans counted) weighs as its class, as it would without ``loss.own_weight_classes``."""
        c = self.num_classes
        keep = [*range(c), *(c + j for j in range(len(self.names)) if int(counts[c + j]) > 0)]
        out = torch.zeros(self.total)
        out[keep] = class_weights(counts[keep], mode)
        for j, (name, cls) in enumerate(zip(self.names, self.classes, strict=True)):
            if c + j not in keep:
                warnings.warn(
                    f"class weights: raw class '{name}' has no labelled cell in the training counts; it "
                    "weighs as its class",
                    UserWarning,
                    stacklevel=2,
                )
                out[c + j] = out[cls]
        return [float(w) for w in out]

    def labels(self, sample: Sample, dataset: int) -> np.ndarray:
        """`[N]` int64: ``sample.labels`` with the labelled points of each named raw class as C + j."""
        assert sample.labels is not None and sample.scan.labels is not None
        out = sample.labels.astype(np.int64)
        for j, ids in enumerate(self.raw_ids[dataset]):
            if ids.size:
                out[np.isin(sample.scan.labels, ids) & (out > 0)] = self.num_classes + j
        return out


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
        weight_classes: WeightClasses | None = None,
    ) -> None:
        self.data = _Datasets(datasets)
        self.projection = projection
        self.weight_classes = weight_classes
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
        weighed_apart = [] if self.weight_classes is None else list(self.weight_classes.names)
        key = json.dumps(
            [self._projection_key, ds.name, str(Path(ds.root).resolve()), ds.label_map.name, sample_id]
            + ([weighed_apart] if weighed_apart else [])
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
        labels = sample.labels if self.weight_classes is None else self.weight_classes.labels(sample, d)
        points, labels, intensity = self.augment.apply(
            sample.points, labels, sample.scan.intensity, epoch, flat
        )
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
    C the classes of the datasets' taxonomy, `[C + J]` with ``weight_classes`` (:class:`WeightClasses`).
    """

    def __init__(
        self,
        datasets: Sequence[LidarDataset],
        projection: Projection,
        indices: np.ndarray,
        weight_classes: WeightClasses | None = None,
    ) -> None:
        self.data = _Datasets(datasets)
        self.projection = projection
        self.indices = indices
        self.weight_classes = weight_classes
        self.num_classes = (
            datasets[0].taxonomy.num_classes if weight_classes is None else weight_classes.total
        )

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
        labels = sample.labels if self.weight_classes is None else self.weight_classes.labels(sample, d)
        encoded = self.projection.encode(sample.points, labels, intensity=sample.scan.intensity)
        total, total_sq, count = range_moments(encoded)
        targets = [] if encoded.target is None else [encoded.target]
        return total, total_sq, count, count_labels(targets, self.num_classes)
