"""SemanticKITTI-layout datasets: SemanticKITTI, SemanticPOSS, SemanticUSL and sphnet's simulator.

Layout: ``ROOT/sequences/NN/velodyne/XXXXXX.bin`` (float32 x 4: x, y, z, remission; sensor frame) and
``ROOT/sequences/NN/labels/XXXXXX.label`` (uint32: semantic id in the lower 16 bits). A sequence may hold
a ``sensor.yaml`` (written by sphnet's simulator) whose ``sensor`` key names the sensor profile; the whole
file is kept in ``scan.metadata["sensor_config"]``. Simulated sequences whose scans differ in their sensors
(``sensor: random``: a sensor drawn per scan; ``rig``: several sensors merged in the vehicle frame) hold one
record per scan, ``sensors/XXXXXX.yaml``; it is read into ``scan.metadata["scan_sensors"]`` (a tuple of
:class:`sphnet.data.sensors.ScanSensor`: profile, mount, point count).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any, ClassVar

from sphnet.data.datasets._base import LidarDataset, PathLike, visible_files
from sphnet.data.formats import Scan, read_scan
from sphnet.data.sensors import read_scan_sensors, read_sensor_yaml
from sphnet.data.taxonomy import LabelMap
from sphnet.errors import ConfigError, InputFileError

__all__ = ["SemanticKittiDataset", "SemanticPossDataset", "SemanticUslDataset", "SimulatedDataset"]


def _seq_names(ids: Iterable[int | str]) -> list[str]:
    return [f"{s:02d}" if isinstance(s, int) else str(s) for s in ids]


def _match_sequences(wanted: list[str], present: list[str]) -> list[str]:
    """The present folder of every wanted sequence name: the folder of that name, else the one with the
    same number (``8`` for ``08``, ``08`` for ``8``). A name without such a folder is kept as it is."""
    by_number = {int(p): p for p in present if p.isdigit()}
    return [w if w in present or not w.isdigit() else by_number.get(int(w), w) for w in wanted]


def _sequence_root(root: Path) -> Path | None:
    """The folder holding the sequence folders: ``ROOT/sequences`` or ``ROOT/dataset/sequences`` (the
    official zip's layout); None when there is neither."""
    for candidate in (root / "sequences", root / "dataset" / "sequences"):
        if candidate.is_dir():
            return candidate
    return None


def _root_hint(root: Path) -> str:
    """What to pass instead when ``root`` is a level of the SemanticKITTI tree below the dataset root."""
    if (root / "velodyne").is_dir():
        return (
            f"; {root} is one sequence folder: pass the folder holding sequences/ "
            f"({root.parent.parent}) with --split or sequences=['{root.name}']"
        )
    if root.is_dir() and any((p / "velodyne").is_dir() for p in root.iterdir() if p.is_dir()):
        return f"; {root} holds the sequence folders: pass the folder holding it ({root.parent})"
    return ""


class KittiLayoutDataset(LidarDataset):
    """Scans in ``ROOT/sequences/<seq>/velodyne/*.bin``, labels in ``.../labels/*.label``.

    Args:
        root: dataset root (the folder holding ``sequences/``; ``ROOT/dataset/sequences`` also works). The
            ``sequences`` folder itself or one sequence folder is refused with the root to pass instead.
        split: a named split of ``split_sequences`` or ``"all"`` (every sequence folder present).
        sequences: explicit sequence folder names (ints are written ``%02d``) or ``"all"``; overrides
            ``split``. Any folder name is accepted; a number also finds a folder written without (or
            with) the leading zero (``08`` finds ``8``).
        label_map: raw -> class map (name, YAML path or LabelMap).
        require_labels: raise if a listed scan has no label file (default False: such scans, e.g. the
            test split, yield ``labels=None``).
    """

    split_sequences: ClassVar[dict[str, tuple[str, ...]]] = {}

    def __init__(
        self,
        root: PathLike,
        split: str = "all",
        *,
        sequences: Iterable[int | str] | str | None = None,
        label_map: str | PathLike | LabelMap | None = None,
        require_labels: bool = False,
    ) -> None:
        super().__init__(root, split, label_map=label_map)
        seq_root = _sequence_root(self.root)
        if seq_root is None:
            raise InputFileError(
                self.root,
                f"{self.name}: no 'sequences' folder (expected ROOT/sequences/NN/velodyne/*.bin)"
                + _root_hint(self.root),
            )
        present = sorted(p.name for p in seq_root.iterdir() if (p / "velodyne").is_dir())
        if sequences is not None:
            listed = [sequences] if isinstance(sequences, str | int) else sequences
            wanted = present if sequences == "all" else _seq_names(listed)
            self.split = "custom" if sequences != "all" else "all"
        elif split == "all":
            wanted = present
        elif split in self.split_sequences:
            wanted = list(self.split_sequences[split])
        else:
            raise ConfigError(
                f"{self.name}: unknown split '{split}'; known: "
                f"{', '.join(['all', *self.split_sequences])}, or pass sequences=[...]"
            )
        wanted = _match_sequences(wanted, present)
        missing = [s for s in wanted if s not in present]
        if missing:
            shown = ", ".join(present) or "none"
            raise InputFileError(
                seq_root,
                f"{self.name}: sequence folder(s) {', '.join(missing)} with a "
                f"velodyne/ folder are missing (present: {shown}); pass "
                "sequences=[...] to choose others",
            )
        self.sequences = wanted
        self._sensor_config: dict[str, dict[str, Any] | None] = {}
        for seq in wanted:
            folder = seq_root / seq
            config = folder / "sensor.yaml"
            self._sensor_config[seq] = read_sensor_yaml(config) if config.is_file() else None
            for scan in visible_files(folder / "velodyne", "*.bin"):
                label = folder / "labels" / (scan.stem + ".label")
                if require_labels and not label.is_file():
                    raise InputFileError(label, f"{self.name}: label file missing for scan {scan}")
                self._items.append((seq, scan, label if label.is_file() else None))

    def sensors(self) -> tuple[str, ...]:
        """The sensors named by the sequences' sensor.yaml files (the default sensor where there is none)."""
        names = (cfg["sensor"] if cfg else self.default_sensor for cfg in self._sensor_config.values())
        return tuple(dict.fromkeys(n for n in names if n))

    def _read(self, item: object) -> tuple[Scan, str, str]:
        seq, scan_path, label_path = item  # type: ignore[misc]
        scan = read_scan(scan_path, "kitti", label_path, find_labels=False)
        config = self._sensor_config.get(seq)
        sensor = config["sensor"] if config else self.default_sensor
        scan.metadata.update(sensor=sensor, sequence=seq, sensor_config=config)
        record = scan_path.parent.parent / "sensors" / f"{scan_path.stem}.yaml"
        if config and record.is_file():
            scan.metadata["scan_sensors"] = read_scan_sensors(record)
        return scan, sensor, f"{seq}/{scan_path.stem}"


class SemanticKittiDataset(KittiLayoutDataset):
    """SemanticKITTI (Velodyne HDL-64E). Splits: train 00-07, 09, 10; val 08; test 11-21; all."""

    name = "semantickitti"
    default_sensor = "hdl64e"
    default_label_map = "semantickitti"
    split_sequences: ClassVar[dict[str, tuple[str, ...]]] = {
        "train": ("00", "01", "02", "03", "04", "05", "06", "07", "09", "10"),
        "val": ("08",),
        "test": tuple(f"{i:02d}" for i in range(11, 22)),
    }


class SemanticPossDataset(KittiLayoutDataset):
    """SemanticPOSS (Hesai Pandora / Pandar40), sequences 00-05. No official split was found: ``all``
    (default) lists every sequence present; choose others with ``sequences=``."""

    name = "semanticposs"
    default_sensor = "pandora40"
    default_label_map = "semanticposs"


class SemanticUslDataset(KittiLayoutDataset):
    """SemanticUSL (Ouster OS1-64, SemanticKITTI ids). ``all`` lists every sequence folder present;
    ``s2ae`` the four labelled sequences the original SphNet used (03, 12, 21, 32)."""

    name = "semanticusl"
    default_sensor = "os1_64"
    default_label_map = "semanticusl"
    split_sequences: ClassVar[dict[str, tuple[str, ...]]] = {"s2ae": ("03", "12", "21", "32")}


class SimulatedDataset(KittiLayoutDataset):
    """Scans written by sphnet's simulator (SemanticKITTI layout, ids and a ``sensor.yaml`` per sequence);
    ``all`` (default) lists every sequence folder."""

    name = "simulated"
    default_sensor = "hdl64e"
    default_label_map = "semantickitti"
