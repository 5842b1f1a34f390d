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
    for i, rec in enumerate(doc):
        if not isinstance(rec, dict):
            raise InputFileError(path, f"record {i}: expected a JSON object, got {type(rec).__name__}")
    return doc


def _field(path: Path, index: int, rec: dict[str, Any], key: str, kind: type | tuple[type, ...]) -> Any:
    """``rec[key]`` of record ``index`` of the table ``path``, checked to be of type ``kind``.

    Raises:
        InputFileError: the field is missing or of another type (naming the table, record and field).
    """
    names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
    if key not in rec:
        raise InputFileError(path, f"record {index} has no '{key}' field (expected {names})")
    value = rec[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise InputFileError(
            path, f"record {index}: field '{key}' must be {names}, got {type(value).__name__} {value!r}"
        )
    return value


def _column(path: Path, key: str, value_key: str) -> dict[str, Any]:
    """``{rec[key]: rec[value_key]}`` over the table ``path`` (both fields strings)."""
    return {
        _field(path, i, r, key, str): _field(path, i, r, value_key, str)
        for i, r in enumerate(_load_table(path))
    }


class NuScenesDataset(LidarDataset):
    """nuScenes LIDAR_TOP keyframes with lidarseg labels.

    Args:
        root: the nuScenes dataroot.
        split: ``all`` (every keyframe of ``version`` with a lidarseg file), or an official split name
            (``train``, ``val``, ``test``, ``mini_train``, ``mini_val``) when the nuScenes devkit is
            installed (its scene lists are not shipped with sphnet); otherwise pass ``scenes=``.
        version: table folder; when None, the first of v1.0-trainval, v1.0-mini, v1.0-test present (with
            ``labelled_only``, the first of them that holds ``lidarseg.json``, if any does).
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
            present = [v for v in _VERSIONS if (self.root / v).is_dir()]
            labelled = [v for v in present if (self.root / v / "lidarseg.json").is_file()]
            version = next(iter(labelled if labelled_only and labelled else present), None)
            if version is None:
                raise InputFileError(
                    self.root, f"nuScenes: no table folder ({', '.join(_VERSIONS)}) in the root"
                )
        self.version = version
        tables = self.root / version
        sample_data_path = tables / "sample_data.json"
        sample_data = _load_table(sample_data_path)
        lidarseg_path = tables / "lidarseg.json"
        lidarseg = _column(lidarseg_path, "sample_data_token", "filename") if lidarseg_path.is_file() else {}
        if labelled_only and not lidarseg:
            raise InputFileError(
                lidarseg_path,
                "nuScenes: no lidarseg table (install the lidarseg expansion, or pass labelled_only=False)",
            )
        self._check_categories(tables / "category.json")
        keep_scenes = self._scene_filter(tables, split, scenes)
        sample_scene: dict[str, str] = {}
        if keep_scenes is not None:
            scene_name = _column(tables / "scene.json", "token", "name")
            sample_scene = {
                token: scene_name.get(scene, "")
                for token, scene in _column(tables / "sample.json", "token", "scene_token").items()
            }
        rows = []
        for i, rec in enumerate(sample_data):
            filename = str(rec.get("filename", ""))
            if not (rec.get("is_key_frame") and filename.startswith("samples/LIDAR_TOP/")):
                continue
            token = _field(sample_data_path, i, rec, "token", str)
            timestamp = _field(sample_data_path, i, rec, "timestamp", int) if "timestamp" in rec else 0
            if labelled_only and token not in lidarseg:
                continue
            if keep_scenes is not None and sample_scene.get(rec.get("sample_token", "")) not in keep_scenes:
                continue
            label = lidarseg.get(token)
            rows.append(
                (
                    timestamp,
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
