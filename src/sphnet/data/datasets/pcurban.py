"""PC-Urban: ``ROOT/<segment>/PLY/<name>.ply`` (x, y, z; Ouster OS1-64) with
``ROOT/<segment>/Label/<name>Label.txt`` (one row per point: class id, instance id)."""

from __future__ import annotations

from sphnet.data.datasets._base import LidarDataset, PathLike, visible_files
from sphnet.data.formats import Scan, read_scan
from sphnet.data.taxonomy import LabelMap
from sphnet.errors import InputFileError

__all__ = ["PcUrbanDataset"]


class PcUrbanDataset(LidarDataset):
    """PC-Urban clouds of every segment folder (``split='all'``; no official split), or ``segments=``."""

    name = "pcurban"
    default_sensor = "os1_64"
    default_label_map = "pcurban"

    def __init__(
        self,
        root: PathLike,
        split: str = "all",
        *,
        segments: list[str] | None = None,
        label_map: str | PathLike | LabelMap | None = None,
    ) -> None:
        super().__init__(root, split, label_map=label_map)
        self._check_split(split)
        present = sorted(p.name for p in self.root.iterdir() if (p / "PLY").is_dir())
        wanted = present if segments is None else list(segments)
        missing = [s for s in wanted if s not in present]
        if missing or not wanted:
            raise InputFileError(
                self.root,
                f"pcurban: segment folder(s) with PLY/ missing: {', '.join(missing) or '(none present)'}",
            )
        for seg in wanted:
            for ply in visible_files(self.root / seg / "PLY", "*.ply"):
                label = self.root / seg / "Label" / f"{ply.stem}Label.txt"
                self._items.append((seg, ply, label if label.is_file() else None))

    def _read(self, item: object) -> tuple[Scan, str, str]:
        seg, ply, label = item  # type: ignore[misc]
        scan = read_scan(ply, "ply", label, label_format="txt", find_labels=False)
        scan.metadata["sensor"] = self.default_sensor
        return scan, self.default_sensor, f"{seg}/{ply.stem}"
