"""Common base of the dataset adapters: an indexable list of scans with class labels of one taxonomy."""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from sphnet.data.formats import Scan
from sphnet.data.taxonomy import LabelMap, Taxonomy, load_label_map
from sphnet.errors import ConfigError, InputFileError

PathLike = str | os.PathLike[str]


def visible_files(folder: Path, pattern: str) -> list[Path]:
    """The files of ``folder`` matching the glob ``pattern``, sorted, without hidden ones.

    Names starting with ``.`` are left out: macOS writes an AppleDouble ``._NAME`` beside every file it
    copies to a non-Apple file system (``._000000.bin``), and such files are not scans.
    """
    return sorted(p for p in folder.glob(pattern) if not p.name.startswith(".") and p.is_file())


@dataclass
class Sample:
    """One scan of a dataset, ready for projection.

    Attributes:
        scan: the scan as read (points `[N, 3]` float32, features, raw labels, metadata).
        labels: `[N]` uint8 class ids of the label map's taxonomy (``sphnet5`` by default: 0 ignore ..
            5 vegetation), or None for unlabelled scans.
        sensor: sensor profile name (``hdl64e``, ``hdl32e``, ``pandora40``, ``os1_64``, ``vlp16``,
            ``waymo_top``, or what a simulated sequence's ``sensor.yaml`` names).
        dataset: adapter name (``semantickitti``, ``nuscenes``, ...).
        scan_id: identifier unique within the dataset (``"08/000123"``, a sample-data token, ...).
    """

    scan: Scan
    labels: np.ndarray | None
    sensor: str
    dataset: str
    scan_id: str

    @property
    def points(self) -> np.ndarray:
        """`[N, 3]` float32 points of the scan."""
        return self.scan.points


class LidarDataset(ABC):
    """A dataset root in its official layout, listed once at construction; items are :class:`Sample`.

    Subclasses set ``name``, ``default_sensor`` and ``default_label_map`` and implement ``_list`` (the
    scan ids and whatever ``_read`` needs) and ``_read`` (one :class:`Scan` with raw labels).

    Args:
        root: dataset root folder.
        split: which part of the dataset (adapter-specific; ``"all"`` lists everything).
        label_map: name or YAML path of the raw -> class map, or a :class:`LabelMap`; the dataset's
            corrected default map into ``sphnet5`` when None (:func:`~sphnet.data.datasets.open_dataset`
            chooses the map into another taxonomy).
    """

    name: ClassVar[str] = ""
    default_sensor: ClassVar[str] = ""
    default_label_map: ClassVar[str] = ""
    splits: ClassVar[tuple[str, ...]] = ("all",)

    def __init__(
        self, root: PathLike, split: str = "all", *, label_map: str | PathLike | LabelMap | None = None
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputFileError(self.root, f"{self.name} dataset root is not a folder")
        self.split = split
        self.label_map = load_label_map(label_map if label_map is not None else self.default_label_map)
        self._items: list = []

    @property
    def taxonomy(self) -> Taxonomy:
        """The classes of the labels (the label map's taxonomy)."""
        return self.label_map.taxonomy

    def _check_split(self, split: str) -> None:
        if split not in self.splits:
            raise ConfigError(f"{self.name}: unknown split '{split}'; known: {', '.join(self.splits)}")

    @abstractmethod
    def _read(self, item: object) -> tuple[Scan, str, str]:
        """Read one listed item: (scan with raw labels, sensor name, scan id)."""

    def __len__(self) -> int:
        return len(self._items)

    def sensors(self) -> tuple[str, ...]:
        """Names of the sensors whose scans the dataset lists, known without reading any scan."""
        return (self.default_sensor,) if self.default_sensor else ()

    def __getitem__(self, index: int) -> Sample:
        if not -len(self) <= index < len(self):
            raise IndexError(f"{self.name}: index {index} out of range for {len(self)} scans")
        scan, sensor, scan_id = self._read(self._items[index])
        labels = None
        if scan.labels is not None:
            where = scan.metadata.get("label_path") or scan.metadata.get("path")
            labels = self.label_map.map(scan.labels, where=where)
        return Sample(scan=scan, labels=labels, sensor=sensor, dataset=self.name, scan_id=scan_id)

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield self[i]

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(root={str(self.root)!r}, split={self.split!r}, scans={len(self)}, "
            f"label_map={self.label_map.name!r})"
        )
