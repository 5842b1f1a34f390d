"""Dataset adapters on the variations real copies of the official releases have: macOS AppleDouble
files, roots at another level of the SemanticKITTI tree, sequence folders without the leading zero,
nuScenes roots with several table versions or malformed records, damaged Waymo parquet files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dataset_layouts import WAYMO_SEGMENT, write_waymo

from sphnet.data import formats as F
from sphnet.data.datasets import (
    A2D2Dataset,
    NuScenesDataset,
    PcUrbanDataset,
    SemanticKittiDataset,
    open_dataset,
)
from sphnet.errors import InputFileError

#: The first bytes macOS writes into an AppleDouble ``._NAME`` file (not a scan of any format).
APPLEDOUBLE = b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        " + b"\x00" * 4066


def _appledouble_beside(files: list[Path]) -> None:
    for f in files:
        (f.parent / f"._{f.name}").write_bytes(APPLEDOUBLE)


def _kitti_sequence(seq_dir: Path, scans: int, seed: int, ids: tuple[int, ...] = (10, 40, 50, 70)) -> None:
    rng = np.random.default_rng(seed)
    for k in range(scans):
        n = 20 + k
        F.write_kitti_bin(
            seq_dir / "velodyne" / f"{k:06d}.bin",
            (rng.normal(size=(n, 3)) * 10).astype(np.float32),
            rng.random(n).astype(np.float32),
        )
        F.write_kitti_label(seq_dir / "labels" / f"{k:06d}.label", rng.choice(ids, n))
    (seq_dir / "calib.txt").write_text("Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    (seq_dir / "poses.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * scans)
    (seq_dir / "times.txt").write_text("".join(f"{0.1 * k:e}\n" for k in range(scans)))


# ---- SemanticKITTI layout


def test_kitti_appledouble_files_beside_scans_and_labels_are_not_listed(tmp_path: Path) -> None:
    seq = tmp_path / "dataset" / "sequences" / "08"
    _kitti_sequence(seq, 2, seed=0)
    _appledouble_beside([*seq.glob("velodyne/*.bin"), *seq.glob("labels/*.label")])
    (seq / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1")
    ds = SemanticKittiDataset(tmp_path, "val")
    assert [s.scan_id for s in ds] == ["08/000000", "08/000001"]
    assert all(s.labels is not None for s in ds)


def test_kitti_root_at_the_sequences_or_a_sequence_folder_is_refused_naming_the_root_to_pass(
    tmp_path: Path,
) -> None:
    sequences = tmp_path / "dataset" / "sequences"
    _kitti_sequence(sequences / "08", 1, seed=2)
    assert [s.scan_id for s in SemanticKittiDataset(tmp_path / "dataset", "val")] == ["08/000000"]
    with pytest.raises(InputFileError, match="holds the sequence folders") as err:
        SemanticKittiDataset(sequences)
    assert f"pass the folder holding it ({tmp_path / 'dataset'})" in str(err.value)
    with pytest.raises(InputFileError, match="is one sequence folder") as err:
        SemanticKittiDataset(sequences / "08", "val")
    assert f"({tmp_path / 'dataset'}) with --split or sequences=['08']" in str(err.value)


def test_kitti_split_finds_sequence_folders_written_without_the_leading_zero(tmp_path: Path) -> None:
    _kitti_sequence(tmp_path / "sequences" / "8", 2, seed=3)
    _kitti_sequence(tmp_path / "sequences" / "0", 1, seed=4)
    assert [s.scan_id for s in SemanticKittiDataset(tmp_path, "val")] == ["8/000000", "8/000001"]
    assert len(SemanticKittiDataset(tmp_path, sequences=[0, 8])) == 3
    assert len(SemanticKittiDataset(tmp_path, sequences=["08"])) == 2
    with pytest.raises(InputFileError, match=r"09.*present: 0, 8"):
        SemanticKittiDataset(tmp_path, "train")


# ---- PC-Urban and A2D2


def test_pcurban_appledouble_files_beside_the_ply_clouds_are_not_listed(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    ply = tmp_path / "Seg1" / "PLY" / "pcurban.0.ply"
    F.write_ply(ply, (rng.normal(size=(4, 3)) * 5).astype(np.float32))
    (tmp_path / "Seg1" / "Label").mkdir()
    (tmp_path / "Seg1" / "Label" / "pcurban.0Label.txt").write_text("1 0\n3 0\n11 0\n8 0\n")
    _appledouble_beside([ply])
    ds = PcUrbanDataset(tmp_path)
    assert [s.scan_id for s in ds] == ["Seg1/pcurban.0"]
    np.testing.assert_array_equal(ds[0].labels, [1, 2, 3, 5])


def test_a2d2_appledouble_files_beside_the_lidar_npz_are_not_listed(tmp_path: Path) -> None:
    (tmp_path / "cams_lidars.json").write_text(json.dumps({"cameras": {}}))
    (tmp_path / "class_list.json").write_text(json.dumps({"#ff0000": "Car 1"}))
    lidar = tmp_path / "20180807_145028" / "lidar" / "cam_front_center"
    lidar.mkdir(parents=True)
    npz = lidar / "20180807145028_lidar_frontcenter_000000091.npz"
    np.savez(npz, points=np.ones((3, 3)), reflectance=np.zeros(3), row=np.zeros(3), col=np.zeros(3))
    _appledouble_beside([npz])
    ds = A2D2Dataset(tmp_path, undistort=False)
    assert [s.scan_id for s in ds] == ["20180807_145028/front_center/" + npz.stem]


# ---- nuScenes-lidarseg


def _nuscenes_tables(root: Path, version: str, *, lidarseg: bool) -> None:
    """Two LIDAR_TOP keyframes of v1.0 tables, labelled (lidarseg.json, uint8 .bin) when ``lidarseg``."""
    rng = np.random.default_rng(6)
    tables = root / version
    tables.mkdir(parents=True)
    sample_data, records = [], []
    for k, ts in enumerate((1532402927647951, 1532402928147847)):
        token = f"{k:032x}"
        filename = f"samples/LIDAR_TOP/n015-2018-07-24-11-22-45+0800__LIDAR_TOP__{ts}.pcd.bin"
        n = 12
        F.write_nuscenes_bin(
            root / filename,
            (rng.normal(size=(n, 3)) * 5).astype(np.float32),
            rng.random(n),
            np.arange(n) % 32,
        )
        sample_data.append(
            {
                "token": token,
                "sample_token": f"s{k}",
                "ego_pose_token": token,
                "calibrated_sensor_token": "cs",
                "timestamp": ts,
                "fileformat": "pcd",
                "is_key_frame": True,
                "height": 0,
                "width": 0,
                "filename": filename,
                "prev": "",
                "next": "",
            }
        )
        if lidarseg:
            label = f"lidarseg/{version}/{token}_lidarseg.bin"
            F.write_lidarseg_label(root / label, np.array([17, 24, 30, 28, 2, 0, 9, 27, 14, 31, 26, 23]))
            records.append({"token": token, "sample_data_token": token, "filename": label})
    (tables / "sample_data.json").write_text(json.dumps(sample_data))
    if lidarseg:
        (tables / "lidarseg.json").write_text(json.dumps(records))


def test_nuscenes_chooses_the_table_version_that_has_lidarseg(tmp_path: Path) -> None:
    _nuscenes_tables(tmp_path, "v1.0-trainval", lidarseg=False)  # metadata only, the expansion not added
    _nuscenes_tables(tmp_path, "v1.0-mini", lidarseg=True)
    ds = NuScenesDataset(tmp_path)
    assert ds.version == "v1.0-mini" and len(ds) == 2
    np.testing.assert_array_equal(ds[0].labels, [1, 3, 5, 4, 2, 0, 4, 3, 1, 0, 3, 1])
    assert NuScenesDataset(tmp_path, labelled_only=False).version == "v1.0-trainval"


@pytest.mark.parametrize(
    ("table", "field", "value", "expected"),
    [
        ("lidarseg.json", "filename", None, r"record 0 has no 'filename' field \(expected str\)"),
        ("lidarseg.json", "sample_data_token", 7, r"record 0: field 'sample_data_token' must be str"),
        ("sample_data.json", "token", None, r"record 1 has no 'token' field"),
        ("sample_data.json", "timestamp", "soon", r"record 0: field 'timestamp' must be int"),
    ],
)
def test_nuscenes_record_with_a_missing_or_mistyped_field_is_named_in_an_input_file_error(
    tmp_path: Path, table: str, field: str, value: object, expected: str
) -> None:
    _nuscenes_tables(tmp_path, "v1.0-mini", lidarseg=True)
    path = tmp_path / "v1.0-mini" / table
    records = json.loads(path.read_text())
    index = 1 if field == "token" else 0
    if value is None:
        del records[index][field]
    else:
        records[index][field] = value
    path.write_text(json.dumps(records))
    with pytest.raises(InputFileError, match=expected) as err:
        NuScenesDataset(tmp_path)
    assert str(path) in str(err.value)


# ---- Waymo v2


def test_waymo_appledouble_parquet_files_are_not_listed(tmp_path: Path) -> None:
    write_waymo(tmp_path)
    base, seg = tmp_path / "training", WAYMO_SEGMENT
    _appledouble_beside(
        [base / f / f"{seg}.parquet" for f in ("lidar", "lidar_segmentation", "lidar_calibration")]
    )
    ds = open_dataset("waymo", tmp_path)
    assert [s.scan_id for s in ds] == [f"{seg}/1000"]


def test_waymo_unreadable_segmentation_parquet_is_an_input_file_error_naming_it(tmp_path: Path) -> None:
    write_waymo(tmp_path)
    base, seg = tmp_path / "training", WAYMO_SEGMENT
    path = base / "lidar_segmentation" / f"{seg}.parquet"
    path.write_bytes(path.read_bytes()[:200])  # a truncated download
    with pytest.raises(InputFileError, match="waymo parquet cannot be read") as err:
        open_dataset("waymo", tmp_path)
    assert str(path) in str(err.value)


def test_waymo_missing_calibration_file_is_named_with_the_reason(tmp_path: Path) -> None:
    write_waymo(tmp_path)
    base, seg = tmp_path / "training", WAYMO_SEGMENT
    ds = open_dataset("waymo", tmp_path)
    (base / "lidar_calibration" / f"{seg}.parquet").unlink()
    with pytest.raises(InputFileError, match=r"lidar_calibration/.*\.parquet: waymo: no such parquet file"):
        ds[0]


def test_waymo_file_without_a_range_image_column_names_the_column(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    write_waymo(tmp_path)
    base, seg = tmp_path / "training", WAYMO_SEGMENT
    path = base / "lidar" / f"{seg}.parquet"
    pq.write_table(pq.read_table(path).drop(["[LiDARComponent].range_image_return1.shape"]), path)
    with pytest.raises(
        InputFileError, match=r"no column\(s\) \[LiDARComponent\]\.range_image_return1\.shape"
    ):
        open_dataset("waymo", tmp_path)[0]
