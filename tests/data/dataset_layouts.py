"""Fake dataset roots in official release layouts, shared by the dataset tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

WAYMO_SEGMENT = "segment-123_with_camera_labels"


def write_waymo(root: Path) -> dict[str, np.ndarray]:
    """One Waymo v2 segment of ``root/training`` (:data:`WAYMO_SEGMENT`): frames 1000 and 2000 of the TOP and
    a second laser, labels for frame 1000 only, a calibration per laser; the TOP frame 1000's range image,
    labels, extrinsic and inclinations."""
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    rng = np.random.default_rng(0)
    h, w = 4, 8
    base = root / "training"
    seg = WAYMO_SEGMENT
    lidar_rows, seg_rows = [], []
    ranges = {}
    for ts in (1000, 2000):
        for laser in (1, 2):
            ri = np.zeros((h, w, 4), dtype=np.float32)
            ri[..., 0] = rng.uniform(2, 50, (h, w))
            ri[0, 0, 0] = -1.0  # no return
            ri[..., 1] = rng.random((h, w))
            if laser == 1:
                ranges[ts] = ri
            lidar_rows.append(
                {
                    "key.segment_context_name": seg,
                    "key.frame_timestamp_micros": ts,
                    "key.laser_name": laser,
                    "[LiDARComponent].range_image_return1.values": ri.ravel().tolist(),
                    "[LiDARComponent].range_image_return1.shape": [h, w, 4],
                }
            )
    lab = np.zeros((h, w, 2), dtype=np.int32)
    lab[..., 1] = np.arange(h * w).reshape(h, w) % 23
    lab[..., 0] = 5
    seg_rows.append(
        {
            "key.segment_context_name": seg,
            "key.frame_timestamp_micros": 1000,
            "key.laser_name": 1,
            "[LiDARSegmentationLabelComponent].range_image_return1.values": lab.ravel().tolist(),
            "[LiDARSegmentationLabelComponent].range_image_return1.shape": [h, w, 2],
        }
    )
    yaw = 0.3
    ext = np.eye(4)
    ext[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    ext[:3, 3] = [1.4, 0.0, 2.1]
    incl = np.deg2rad([-17.6, -10.0, -2.0, 2.4])
    cal_rows = [
        {
            "key.segment_context_name": seg,
            "key.laser_name": laser,
            "[LiDARCalibrationComponent].extrinsic.transform": ext.ravel().tolist(),
            "[LiDARCalibrationComponent].beam_inclination.values": incl.tolist() if laser == 1 else None,
            "[LiDARCalibrationComponent].beam_inclination.min": float(incl[0]),
            "[LiDARCalibrationComponent].beam_inclination.max": float(incl[-1]),
        }
        for laser in (1, 2)
    ]
    for folder, rows in (
        ("lidar", lidar_rows),
        ("lidar_segmentation", seg_rows),
        ("lidar_calibration", cal_rows),
    ):
        (base / folder).mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(rows), base / folder / f"{seg}.parquet")
    return {"range": ranges[1000], "labels": lab, "extrinsic": ext, "incl": incl}
