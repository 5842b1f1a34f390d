"""SemanticKITTI-layout adapters (SemanticKITTI, SemanticPOSS, SemanticUSL, simulator) on tiny fixtures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sphnet.data import formats as F
from sphnet.data.datasets import (
    DATASETS,
    SemanticKittiDataset,
    SemanticPossDataset,
    SemanticUslDataset,
    open_dataset,
)
from sphnet.errors import ConfigError, InputFileError, LabelMapError

KITTI_RAW = np.array([0, 10, 30, 40, 44, 50, 70, 252])  # -> 0 1 2 3 3 4 5 1 with the default map


def _write_scan(seq_dir: Path, stem: str, n: int, seed: int, labels: np.ndarray | None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = (rng.normal(size=(n, 3)) * 10).astype(np.float32)
    F.write_kitti_bin(seq_dir / "velodyne" / f"{stem}.bin", pts, rng.random(n))
    if labels is not None:
        F.write_kitti_label(seq_dir / "labels" / f"{stem}.label", labels)
    return pts


@pytest.fixture
def kitti_root(tmp_path: Path) -> Path:
    """Sequences 00-21, one scan each (two in 08); labels for 00-10 only, as in SemanticKITTI."""
    root = tmp_path / "kitti"
    for i in range(22):
        seq = root / "sequences" / f"{i:02d}"
        labels = np.resize(KITTI_RAW, 16) if i <= 10 else None
        for k in range(2 if i == 8 else 1):
            _write_scan(seq, f"{k:06d}", 16, seed=i * 10 + k, labels=labels)
    return root


def test_semantickitti_official_splits(kitti_root: Path) -> None:
    train = SemanticKittiDataset(kitti_root, "train")
    val = SemanticKittiDataset(kitti_root, "val")
    test = SemanticKittiDataset(kitti_root, "test")
    assert train.sequences == ["00", "01", "02", "03", "04", "05", "06", "07", "09", "10"]
    assert len(train) == 10 and len(val) == 2 and len(test) == 11
    assert [s.scan_id for s in val] == ["08/000000", "08/000001"]
    assert len(SemanticKittiDataset(kitti_root, "all")) == 23


def test_semantickitti_sample_has_five_class_labels_and_default_sensor(kitti_root: Path) -> None:
    s = open_dataset("semantickitti", kitti_root, split="val")[0]
    assert s.dataset == "semantickitti" and s.sensor == "hdl64e"
    assert s.labels.dtype == np.uint8 and s.labels.shape == (16,)
    np.testing.assert_array_equal(s.labels[:8], [0, 1, 2, 3, 3, 4, 5, 1])  # parking 44 -> ground
    np.testing.assert_array_equal(s.scan.labels[:8], KITTI_RAW)
    assert s.points.shape == (16, 3) and s.scan.metadata["sequence"] == "08"


def test_test_split_scans_have_no_labels(kitti_root: Path) -> None:
    s = SemanticKittiDataset(kitti_root, "test")[0]
    assert s.labels is None and s.scan.labels is None
    with pytest.raises(InputFileError, match="label file missing"):
        SemanticKittiDataset(kitti_root, "test", require_labels=True)


def test_label_map_override_by_name_reproduces_s2ae(kitti_root: Path) -> None:
    s = SemanticKittiDataset(kitti_root, "val", label_map="semantickitti-s2ae")[0]
    np.testing.assert_array_equal(s.labels[:8], [0, 1, 2, 3, 0, 4, 5, 1])  # parking 44 -> ignore


def test_label_map_override_by_user_yaml(kitti_root: Path, tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text("name: m\ndefault: ignore\nclasses: {vegetation: [70, 40]}\n")
    s = SemanticKittiDataset(kitti_root, "val", label_map=tmp_path / "m.yaml")[0]
    np.testing.assert_array_equal(s.labels[:8], [0, 0, 0, 5, 0, 0, 5, 0])


def test_unknown_raw_id_raises_label_map_error_naming_the_label_file(tmp_path: Path) -> None:
    seq = tmp_path / "sequences" / "08"
    _write_scan(seq, "000000", 4, 0, np.array([10, 10, 77, 40]))
    ds = SemanticKittiDataset(tmp_path, "val")
    with pytest.raises(LabelMapError, match=r"000000\.label: .*77 \(1 points\)"):
        ds[0]


def test_explicit_sequences_any_names_and_all(kitti_root: Path) -> None:
    assert SemanticKittiDataset(kitti_root, sequences=[8, "09"]).sequences == ["08", "09"]
    assert len(SemanticKittiDataset(kitti_root, sequences="all")) == 23
    assert SemanticKittiDataset(kitti_root, sequences="08").sequences == ["08"]


def test_missing_split_sequences_raise_naming_them(tmp_path: Path) -> None:
    _write_scan(tmp_path / "sequences" / "08", "000000", 4, 0, np.zeros(4, dtype=np.int64))
    with pytest.raises(InputFileError, match="00, 01"):
        SemanticKittiDataset(tmp_path, "train")
    with pytest.raises(ConfigError, match="unknown split 'dev'"):
        SemanticKittiDataset(tmp_path, "dev")
    with pytest.raises(InputFileError, match="no 'sequences' folder"):
        SemanticKittiDataset(tmp_path / "sequences", "all")


def test_dataset_subfolder_layout_is_accepted(tmp_path: Path) -> None:
    _write_scan(tmp_path / "dataset" / "sequences" / "08", "000000", 4, 0, np.zeros(4, dtype=np.int64))
    assert len(SemanticKittiDataset(tmp_path, "val")) == 1


def test_sensor_yaml_names_the_sensor_and_is_kept_in_metadata(tmp_path: Path) -> None:
    seq = tmp_path / "sequences" / "urban_a"
    _write_scan(seq, "000000", 8, 0, np.full(8, 40))
    (seq / "sensor.yaml").write_text(
        "sensor: vlp16      # profile name\nscene: urban\nseed: 0\n"
        "mount: {x: 0.0, y: 0.0, z: 1.73, roll_deg: 0.0, pitch_deg: 0.0, yaw_deg: 0.0}\n"
        "frame: sensor       # points in the .bin files are in the sensor frame\n"
    )
    _write_scan(tmp_path / "sequences" / "plain", "000000", 8, 1, np.full(8, 40))
    ds = open_dataset("semantickitti", tmp_path, sequences="all")
    by_seq = {s.scan.metadata["sequence"]: s for s in ds}
    assert by_seq["urban_a"].sensor == "vlp16" and by_seq["plain"].sensor == "hdl64e"
    cfg = by_seq["urban_a"].scan.metadata["sensor_config"]
    assert cfg["mount"]["z"] == 1.73 and cfg["frame"] == "sensor" and cfg["seed"] == 0
    assert by_seq["plain"].scan.metadata["sensor_config"] is None
    assert by_seq["urban_a"].scan_id == "urban_a/000000"


def test_malformed_sensor_yaml_raises(tmp_path: Path) -> None:
    seq = tmp_path / "sequences" / "00"
    _write_scan(seq, "000000", 4, 0, None)
    (seq / "sensor.yaml").write_text("scene: urban\n")
    with pytest.raises(InputFileError, match="sensor: <profile name>"):
        SemanticKittiDataset(tmp_path, sequences="all")


def test_semanticposs_and_semanticusl_use_their_sensors_and_maps(tmp_path: Path) -> None:
    _write_scan(tmp_path / "poss" / "sequences" / "01", "000000", 6, 0, np.array([0, 4, 6, 9, 15, 22]))
    poss = SemanticPossDataset(tmp_path / "poss")
    s = poss[0]
    assert s.sensor == "pandora40" and s.dataset == "semanticposs"
    np.testing.assert_array_equal(s.labels, [0, 2, 1, 5, 4, 3])
    for seq in ("03", "12", "21", "32", "40"):
        _write_scan(tmp_path / "usl" / "sequences" / seq, "000000", 4, 0, np.array([44, 10, 70, 50]))
    usl = SemanticUslDataset(tmp_path / "usl", "s2ae")
    assert usl.sequences == ["03", "12", "21", "32"] and len(SemanticUslDataset(tmp_path / "usl")) == 5
    assert usl[0].sensor == "os1_64"
    np.testing.assert_array_equal(usl[0].labels, [3, 1, 5, 4])


def test_open_dataset_knows_every_adapter_and_aliases(kitti_root: Path) -> None:
    assert set(DATASETS) == {
        "semantickitti",
        "semanticposs",
        "semanticusl",
        "simulated",
        "nuscenes",
        "a2d2",
        "pcurban",
        "waymo",
    }
    assert isinstance(open_dataset("KITTI", kitti_root, split="val"), SemanticKittiDataset)
    with pytest.raises(ConfigError, match="unknown dataset 'modelnet'"):
        open_dataset("modelnet", kitti_root)


def test_indexing_and_iteration(kitti_root: Path) -> None:
    ds = SemanticKittiDataset(kitti_root, "val")
    assert ds[-1].scan_id == "08/000001"
    with pytest.raises(IndexError):
        ds[2]
    assert [s.scan_id for s in ds] == [ds[0].scan_id, ds[1].scan_id]
    assert "scans=2" in repr(ds)


def test_simulator_output_reads_back_with_sensor_and_labels(tmp_path: Path) -> None:
    sim = pytest.importorskip("sphnet.data.simulate")
    sim.write_dataset(tmp_path / "sim", ["vlp16"], scans=1, progress=False)
    ds = open_dataset("simulated", tmp_path / "sim")
    s = ds[0]
    assert len(ds) == 1 and s.sensor == "vlp16" and s.scan.metadata["sensor_config"]["frame"] == "sensor"
    assert s.labels is not None and s.labels.shape == (len(s.scan),) and s.labels.max() <= 5
    same = open_dataset("semantickitti", tmp_path / "sim", sequences="all")[0]
    np.testing.assert_array_equal(same.labels, s.labels)
