"""nuScenes-lidarseg, read from its JSON tables without the devkit.

Layout (``ROOT`` = the dataroot): ``ROOT/<version>/{sample_data,lidarseg,sample,scene,category}.json``,
``ROOT/samples/LIDAR_TOP/*.pcd.bin`` (float32 x 5: x, y, z, intensity, ring; sensor frame, HDL-32E) and
``ROOT/lidarseg/<version>/<token>_lidarseg.bin`` (uint8 category index per point).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from sphnet.data.datasets._base import LidarDataset, PathLike
from sphnet.data.formats import Scan, read_scan
from sphnet.data.taxonomy import LabelMap
from sphnet.errors import ConfigError, InputFileError, LabelMapError

__all__ = ["NuScenesDataset"]

_VERSIONS = ("v1.0-trainval", "v1.0-mini", "v1.0-test")


def _load_table(path: Path) -> list[dict[str, Any]]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise InputFileError(path, "nuScenes table is missing") from err
    except (OSError, json.JSONDecodeError) as err:
        raise InputFileError(path, f"nuScenes table is not valid JSON ({err})") from err
    if not isinstance(doc, list):
        raise InputFileError(path, "nuScenes table must be a JSON list of records")
    return doc


class NuScenesDataset(LidarDataset):
    """nuScenes LIDAR_TOP keyframes with lidarseg labels.

    Args:
        root: the nuScenes dataroot.
        split: ``all`` (every keyframe of ``version`` with a lidarseg file), or an official split name
            (``train``, ``val``, ``test``, ``mini_train``, ``mini_val``) when the nuScenes devkit is
            installed (its scene lists are not shipped with sphnet); otherwise pass ``scenes=``.
        version: table folder; the first of v1.0-trainval, v1.0-mini, v1.0-test present when None.
        scenes: scene names (``scene-0061``) to keep; overrides ``split``.
        labelled_only: list only keyframes that have a lidarseg file (default True); with False, every
            LIDAR_TOP keyframe is listed and unlabelled ones yield ``labels=None``.
        label_map: raw -> class map (default ``nuscenes``).
    """

    name = "nuscenes"
    default_sensor = "hdl32e"
    default_label_map = "nuscenes"
    splits = ("all", "train", "val", "test", "mini_train", "mini_val")

    def __init__(
        self,
        root: PathLike,
        split: str = "all",
        *,
        version: str | None = None,
        scenes: Iterable[str] | None = None,
        labelled_only: bool = True,
        label_map: str | PathLike | LabelMap | None = None,
    ) -> None:
        super().__init__(root, split, label_map=label_map)
        if version is None:
            version = next((v for v in _VERSIONS if (self.root / v).is_dir()), None)
            if version is None:
                raise InputFileError(
                    self.root, f"nuScenes: no table folder ({', '.join(_VERSIONS)}) in the root"
                )
        self.version = version
        tables = self.root / version
        sample_data = _load_table(tables / "sample_data.json")
        lidarseg_path = tables / "lidarseg.json"
        lidarseg = (
            {r["sample_data_token"]: r["filename"] for r in _load_table(lidarseg_path)}
            if lidarseg_path.is_file()
            else {}
        )
        if labelled_only and not lidarseg:
            raise InputFileError(
                lidarseg_path,
                "nuScenes: no lidarseg table (install the lidarseg expansion, or pass labelled_only=False)",
            )
        self._check_categories(tables / "category.json")
        keep_scenes = self._scene_filter(tables, split, scenes)
        sample_scene: dict[str, str] = {}
        if keep_scenes is not None:
            scene_name = {r["token"]: r["name"] for r in _load_table(tables / "scene.json")}
            sample_scene = {
                r["token"]: scene_name.get(r["scene_token"], "") for r in _load_table(tables / "sample.json")
            }
        rows = []
        for rec in sample_data:
            filename = str(rec.get("filename", ""))
            if not (rec.get("is_key_frame") and filename.startswith("samples/LIDAR_TOP/")):
                continue
            token = rec["token"]
            if labelled_only and token not in lidarseg:
                continue
            if keep_scenes is not None and sample_scene.get(rec.get("sample_token", "")) not in keep_scenes:
                continue
            label = lidarseg.get(token)
            rows.append(
                (
                    int(rec.get("timestamp", 0)),
                    token,
                    self.root / filename,
                    None if label is None else self.root / label,
                )
            )
        rows.sort()
        self._items = [(token, scan, label) for _, token, scan, label in rows]

    def _check_categories(self, path: Path) -> None:
        """The lidarseg files store category.json 'index'; refuse a map that names a category of the table
        under another index (a renumbered table). Names the map does not know are not checked."""
        if not path.is_file() or not self.label_map.raw_names:
            return
        known = self.label_map.raw_names
        index_of = {name: idx for idx, name in known.items()}
        wrong = []
        for rec in _load_table(path):
            idx, name = rec.get("index"), rec.get("name")
            if isinstance(idx, int) and name in index_of and index_of[name] != idx:
                wrong.append(f"'{name}': table index {idx}, map index {index_of[name]}")
        if wrong:
            raise LabelMapError(
                f"{path}: category indices disagree with label map '{self.label_map.name}': "
                + "; ".join(wrong[:10])
            )

    @staticmethod
    def _scene_filter(tables: Path, split: str, scenes: Iterable[str] | None) -> set[str] | None:
        if scenes is not None:
            return set(scenes)
        if split == "all":
            return None
        if split not in NuScenesDataset.splits:
            raise ConfigError(
                f"nuscenes: unknown split '{split}'; known: {', '.join(NuScenesDataset.splits)}"
            )
        try:
            from nuscenes.utils.splits import create_splits_scenes  # type: ignore[import-not-found]
        except ImportError as err:
            raise ConfigError(
                f"nuscenes: split '{split}' needs the official scene lists of the nuScenes "
                "devkit (pip install nuscenes-devkit); or pass scenes=[...] / "
                "split='all'"
            ) from err
        return set(create_splits_scenes()[split])

    def _read(self, item: object) -> tuple[Scan, str, str]:
        token, scan_path, label_path = item  # type: ignore[misc]
        scan = read_scan(scan_path, "nuscenes", label_path, label_format="lidarseg", find_labels=False)
        scan.metadata.update(sensor=self.default_sensor, sample_data_token=token)
        return scan, self.default_sensor, token
