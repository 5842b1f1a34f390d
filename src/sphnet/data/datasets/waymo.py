"""Waymo Open Dataset v2 (parquet) 3-D semantic segmentation, TOP lidar, first return.

Layout: ``ROOT/<split>/lidar/<segment>.parquet`` (range images), ``ROOT/<split>/lidar_segmentation/
<segment>.parquet`` (labels, only some frames) and ``ROOT/<split>/lidar_calibration/<segment>.parquet``,
split folders ``training``, ``validation``, ``testing``. Needs pyarrow (extra ``waymo``).

Decoding (the conventions of the Waymo toolkit, re-derived): the range image is `[H, W, 4]` (range,
intensity, elongation, in-no-label-zone); row ``i`` has inclination ``incl[H - 1 - i]`` (the calibrated
``beam_inclination.values``, ascending, or ``H`` values evenly spaced in ``[min, max]`` at
``min + (i + 0.5) (max - min) / H``), column ``j`` has azimuth
``az_j = pi (2 (W - j - 0.5) / W - 1) - atan2(E[1, 0], E[0, 0])`` with ``E`` the 4x4 sensor->vehicle
extrinsic. A pixel with range ``r > 0`` is the point ``r (cos incl cos az, cos incl sin az, sin incl)``
in the sensor frame, ``E`` applied for the vehicle frame. Labels are `[H, W, 2]` int32 (instance id,
semantic type). Not applied: the per-pixel ego-motion correction of the toolkit (``lidar_pose``, a few
centimetres at speed), so points agree with the toolkit's to that level. The other four lidars have no
labels and are not read.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np

from sphnet.data.datasets._base import LidarDataset, PathLike, visible_files
from sphnet.data.formats import DecodedScan, Scan, finish_scan
from sphnet.data.taxonomy import LabelMap
from sphnet.errors import ConfigError, InputFileError, OptionalDependencyError

__all__ = ["WaymoDataset", "range_image_to_points"]

TOP_LASER = 1
_KEY_SEG = "key.segment_context_name"
_KEY_TS = "key.frame_timestamp_micros"
_KEY_LASER = "key.laser_name"
_RI = "[LiDARComponent].range_image_return1"
_SEG = "[LiDARSegmentationLabelComponent].range_image_return1"
_CAL = "[LiDARCalibrationComponent]"
_SPLITS = {
    "train": "training",
    "training": "training",
    "val": "validation",
    "validation": "validation",
    "test": "testing",
    "testing": "testing",
}


def _pyarrow() -> Any:
    try:
        import pyarrow.parquet as pq
    except ImportError as err:
        raise OptionalDependencyError("pyarrow", "waymo", "reading Waymo Open v2 parquet files") from err
    return pq


def _read_parquet(path: Path, columns: list[str], filters: list[tuple[str, str, int]] | None = None) -> Any:
    """The ``columns`` of the Waymo v2 parquet file ``path`` (rows matching ``filters``) as a table.

    Raises:
        InputFileError: the file is missing, is not a readable parquet file, or lacks one of ``columns``
            (naming the file and the columns it was expected to hold).
    """
    pq = _pyarrow()
    if not path.is_file():
        raise InputFileError(path, "waymo: no such parquet file (expected beside the lidar/ file)")
    try:
        names = set(pq.read_schema(path).names)
    except (OSError, ValueError) as err:
        raise InputFileError(path, f"waymo parquet cannot be read ({err})") from err
    absent = [c for c in columns if c not in names]
    if absent:
        raise InputFileError(
            path, f"waymo: not a Waymo v2 {path.parent.name} file, no column(s) {', '.join(absent)}"
        )
    try:
        return pq.read_table(path, columns=columns, filters=filters)
    except (OSError, KeyError, ValueError) as err:
        raise InputFileError(path, f"waymo parquet cannot be read ({err})") from err


def range_image_to_points(
    range_image: np.ndarray,
    inclinations: np.ndarray,
    extrinsic: np.ndarray,
    frame: Literal["sensor", "vehicle"] = "sensor",
) -> tuple[np.ndarray, np.ndarray]:
    """Points of a Waymo range image.

    Args:
        range_image: `[H, W, C]` with channel 0 the range in metres (<= 0: no return).
        inclinations: `[H]` beam inclinations in radians, ascending (bottom beam first), as calibrated.
        extrinsic: `[4, 4]` sensor -> vehicle transform.
        frame: ``sensor`` (origin at the lidar) or ``vehicle``.

    Returns:
        points `[M, 3]` float64 of the pixels with a return, and their flat pixel indices `[M]`
        (row-major into `[H, W]`). Formulas in the module docstring.
    """
    h, w = range_image.shape[:2]
    if inclinations.shape != (h,):
        raise ValueError(f"expected {h} inclinations, got {inclinations.shape}")
    incl = inclinations[::-1]  # row 0 is the top beam
    az_corr = np.arctan2(extrinsic[1, 0], extrinsic[0, 0])
    az = np.pi * (2.0 * (w - np.arange(w) - 0.5) / w - 1.0) - az_corr
    rng = range_image[..., 0].astype(np.float64)
    valid = np.flatnonzero(rng.ravel() > 0)
    rows, cols = np.divmod(valid, w)
    r = rng.ravel()[valid]
    ci = np.cos(incl[rows])
    pts = np.stack([r * ci * np.cos(az[cols]), r * ci * np.sin(az[cols]), r * np.sin(incl[rows])], axis=1)
    if frame == "vehicle":
        pts = pts @ extrinsic[:3, :3].T + extrinsic[:3, 3]
    elif frame != "sensor":
        raise ValueError(f"frame must be 'sensor' or 'vehicle', got {frame!r}")
    return pts, valid


class WaymoDataset(LidarDataset):
    """Frames of the TOP lidar that have segmentation labels (Waymo Open v2 parquet).

    Args:
        root: the folder holding ``training/``, ``validation/``, ``testing/``.
        split: ``train``/``training``, ``val``/``validation`` or ``test``/``testing``.
        frame: ``sensor`` (default; origin at the TOP lidar, as the spherical projection expects) or
            ``vehicle`` (Waymo's frame, what the original SphNet used).
        labelled_only: list only frames with segmentation labels (default True).
        label_map: raw -> class map (default ``waymo``).
    """

    name = "waymo"
    default_sensor = "waymo_top"
    default_label_map = "waymo"
    splits = tuple(_SPLITS)

    def __init__(
        self,
        root: PathLike,
        split: str = "training",
        *,
        frame: Literal["sensor", "vehicle"] = "sensor",
        labelled_only: bool = True,
        label_map: str | PathLike | LabelMap | None = None,
    ) -> None:
        super().__init__(root, split, label_map=label_map)
        if split not in _SPLITS:
            raise ConfigError(f"waymo: unknown split '{split}'; known: {', '.join(_SPLITS)}")
        if frame not in ("sensor", "vehicle"):
            raise ConfigError(f"waymo: frame must be 'sensor' or 'vehicle', got {frame!r}")
        self.frame = frame
        _pyarrow()
        base = self.root / _SPLITS[split]
        lidar_dir = base / "lidar"
        if not lidar_dir.is_dir():
            raise InputFileError(lidar_dir, "waymo: no lidar/ folder of parquet files")
        for lidar_file in visible_files(lidar_dir, "*.parquet"):
            seg_file = base / "lidar_segmentation" / lidar_file.name
            source = seg_file if labelled_only else lidar_file
            if labelled_only and not seg_file.is_file():
                continue
            table = _read_parquet(source, [_KEY_TS, _KEY_LASER])
            ts = np.asarray(table.column(_KEY_TS).to_numpy())
            laser = np.asarray(table.column(_KEY_LASER).to_numpy())
            for t in sorted(set(ts[laser == TOP_LASER].tolist())):
                self._items.append((lidar_file.stem, base, int(t)))

    def _row(self, path: Path, timestamp: int, columns: list[str]) -> dict[str, Any]:
        table = _read_parquet(
            path, columns, filters=[(_KEY_TS, "=", timestamp), (_KEY_LASER, "=", TOP_LASER)]
        )
        if table.num_rows != 1:
            raise InputFileError(
                path, f"waymo: expected one TOP-lidar row at {timestamp}, found {table.num_rows}"
            )
        return {c: table.column(c)[0].as_py() for c in columns}

    def _read(self, item: object) -> tuple[Scan, str, str]:
        segment, base, ts = item  # type: ignore[misc]
        lidar_path = base / "lidar" / f"{segment}.parquet"
        row = self._row(lidar_path, ts, [f"{_RI}.values", f"{_RI}.shape"])
        ri = np.asarray(row[f"{_RI}.values"], dtype=np.float32).reshape(row[f"{_RI}.shape"])
        cal_path = base / "lidar_calibration" / f"{segment}.parquet"
        cols = [
            f"{_CAL}.extrinsic.transform",
            f"{_CAL}.beam_inclination.values",
            f"{_CAL}.beam_inclination.min",
            f"{_CAL}.beam_inclination.max",
        ]
        cal = _read_parquet(cal_path, cols, filters=[(_KEY_LASER, "=", TOP_LASER)])
        if cal.num_rows < 1:
            raise InputFileError(cal_path, "waymo: no TOP-lidar calibration")
        c = {k: cal.column(k)[0].as_py() for k in cols}
        extrinsic = np.asarray(c[cols[0]], dtype=np.float64).reshape(4, 4)
        h = ri.shape[0]
        if c[cols[1]]:
            incl = np.asarray(c[cols[1]], dtype=np.float64)
        else:
            lo, hi = float(c[cols[2]]), float(c[cols[3]])
            incl = lo + (np.arange(h) + 0.5) * (hi - lo) / h
        pts, pix = range_image_to_points(ri, incl, extrinsic, self.frame)
        flat = ri.reshape(-1, ri.shape[-1])[pix]
        features = {"intensity": flat[:, 1].astype(np.float32)}
        if ri.shape[-1] > 3:
            features["elongation"] = flat[:, 2].astype(np.float32)
            features["no_label_zone"] = flat[:, 3] > 0
        labels = instances = None
        seg_path = base / "lidar_segmentation" / f"{segment}.parquet"
        if seg_path.is_file():
            pq_seg = _read_parquet(
                seg_path,
                [f"{_SEG}.values", f"{_SEG}.shape"],
                filters=[(_KEY_TS, "=", ts), (_KEY_LASER, "=", TOP_LASER)],
            )
            if pq_seg.num_rows:
                seg = np.asarray(pq_seg.column(f"{_SEG}.values")[0].as_py(), dtype=np.int64)
                seg = seg.reshape(pq_seg.column(f"{_SEG}.shape")[0].as_py())
                if seg.shape[:2] != ri.shape[:2]:
                    raise InputFileError(
                        seg_path, f"label image {seg.shape[:2]} != range image {ri.shape[:2]}"
                    )
                seg_flat = seg.reshape(-1, seg.shape[-1])[pix]
                instances, labels = seg_flat[:, 0], seg_flat[:, 1]
        meta = {
            "path": str(lidar_path),
            "format": "waymo-v2",
            "label_path": str(seg_path) if labels is not None else None,
            "sensor": self.default_sensor,
            "frame": self.frame,
            "extrinsic": extrinsic.tolist(),
            "segment": segment,
            "timestamp_micros": ts,
            "range_image_shape": list(ri.shape),
        }
        scan = finish_scan(lidar_path, DecodedScan(pts, features, labels, instances, meta))
        return scan, self.default_sensor, f"{segment}/{ts}"
