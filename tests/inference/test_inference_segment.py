"""Segmenter and ``sphnet segment``: one label per input row in order, PLY / PNG outputs, bad inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.cli import main
from sphnet.data.formats import read_scan, write_kitti_bin, write_npz
from sphnet.data.taxonomy import CLASS_NAMES, load_label_map
from sphnet.errors import CheckpointError, ConfigError, InputArrayError, InputFileError
from sphnet.inference import Segmenter, find_scans, scan_stem
from sphnet.models import create_model
from sphnet.projection import SphericalProjection
from sphnet.weights import bundled_weights_path

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def ckpt(tiny_checkpoint) -> Path:
    return tiny_checkpoint()


@pytest.fixture(scope="module")
def segmenter(ckpt: Path) -> Segmenter:
    return Segmenter.from_checkpoint(ckpt)


def _cloud(n: int, seed: int) -> np.ndarray:
    """`[n, 3]` points on a noisy shell 2..30 m around the sensor (ranges all distinct)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return (d * rng.uniform(2.0, 30.0, size=(n, 1))).astype(np.float32)


def _one_error_line(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"sphnet {command}: error: ")
    return err[0]


def test_segment_gives_one_five_class_label_per_point_that_follows_a_permutation(
    segmenter: Segmenter,
) -> None:
    points = _cloud(3000, 1)
    labels = segmenter.segment(points)
    assert labels.shape == (3000,) and labels.dtype == np.uint8
    assert labels.min() >= 1 and labels.max() <= 5  # class 0 (ignore) is never predicted
    perm = np.random.default_rng(2).permutation(3000)
    np.testing.assert_array_equal(segmenter.segment(points[perm]), labels[perm])


def test_predict_reports_grid_and_the_four_stage_timings(segmenter: Segmenter) -> None:
    points = _cloud(500, 3)
    pred = segmenter.predict(points, np.full(500, 3, dtype=np.uint8))
    assert pred.cell_labels.shape == (16, 16) and pred.occupancy.shape == (16, 16)
    assert pred.occupancy.sum() > 0 and set(np.unique(pred.cell_target)) <= {0, 3}
    t = pred.timings
    assert t.reading == 0.0 and min(t.sampling, t.network, t.back_projection) >= 0.0
    assert t.total == pytest.approx(t.sampling + t.network + t.back_projection)


def test_segment_of_an_empty_cloud_raises_input_array_error(segmenter: Segmenter) -> None:
    with pytest.raises(InputArrayError, match="empty"):
        segmenter.segment(np.zeros((0, 3), dtype=np.float32))
    with pytest.raises(InputArrayError, match=r"\[N, 3\]"):
        segmenter.segment(np.zeros((10, 4), dtype=np.float32))


def test_knn_off_gives_each_point_its_cell_label(ckpt: Path) -> None:
    plain = Segmenter.from_checkpoint(ckpt, decoder="cell")
    points = _cloud(2000, 4)
    pred = plain.predict(points)
    encoded = SphericalProjection(8).encode(points)
    np.testing.assert_array_equal(pred.labels, pred.cell_labels.reshape(-1)[encoded.point_cell.numpy()])


def test_cli_segment_writes_one_label_per_file_row_in_order_with_zero_for_nan_rows(
    tmp_path: Path, ckpt: Path, segmenter: Segmenter, capsys: pytest.CaptureFixture[str]
) -> None:
    points = _cloud(1200, 5)
    bad_rows = np.array([0, 17, 600, 1199])
    raw = points.copy()
    raw[bad_rows[:2], 1] = np.nan
    raw[bad_rows[2], 0] = np.inf
    raw[bad_rows[3]] = 0.0  # at the origin: dropped by the reader too
    scan = tmp_path / "scans" / "000042.bin"
    write_kitti_bin(scan, raw, np.linspace(0, 1, 1200, dtype=np.float32))
    out = tmp_path / "out"
    assert main(["segment", str(scan), "--model", str(ckpt), "--out", str(out), "--quiet"]) == 0
    assert "4 rows without valid coordinates got label 0" in capsys.readouterr().out
    words = np.fromfile(out / "000042.label", dtype="<u4")
    assert words.shape == (1200,)  # one entry per row of the input file
    np.testing.assert_array_equal(words[bad_rows], 0)
    keep = np.setdiff1d(np.arange(1200), bad_rows)
    np.testing.assert_array_equal(words[keep], segmenter.segment(points[keep]))


def test_cli_segment_ply_reads_back_with_the_labels_and_png_is_written(tmp_path: Path, ckpt: Path) -> None:
    points = _cloud(800, 6)
    scan = tmp_path / "cloud.npz"
    write_npz(scan, points, features={"intensity": np.full(800, 0.5, dtype=np.float32)})
    out = tmp_path / "out"
    assert main(["segment", str(scan), "--model", str(ckpt), "--out", str(out), "--quiet"]) == 0
    words = np.fromfile(out / "cloud.label", dtype="<u4")
    ply = read_scan(out / "cloud.ply")
    np.testing.assert_array_equal(ply.points, points)
    np.testing.assert_array_equal(ply.labels, words.astype(np.int64))
    assert (out / "cloud.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_segment_semantickitti_ids_map_back_to_the_five_classes(tmp_path: Path, ckpt: Path) -> None:
    points = _cloud(600, 7)
    scan = tmp_path / "a.bin"
    write_kitti_bin(scan, points, np.zeros(600, dtype=np.float32))
    args = ["segment", str(scan), "--model", str(ckpt), "--quiet"]
    assert main([*args, "--out", str(tmp_path / "five")]) == 0
    assert main([*args, "--out", str(tmp_path / "kitti"), "--label-ids", "semantickitti"]) == 0
    five = np.fromfile(tmp_path / "five" / "a.label", dtype="<u4")
    raw = np.fromfile(tmp_path / "kitti" / "a.label", dtype="<u4").astype(np.int64)
    assert set(np.unique(raw)) <= {0, 10, 30, 40, 50, 70}
    np.testing.assert_array_equal(load_label_map("semantickitti").map(raw), five)


def test_cli_segment_of_the_semantickitti_layout_writes_the_api_layout_so_sequences_keep_apart(
    tmp_path: Path, ckpt: Path
) -> None:
    data = tmp_path / "data"
    for seq, seed in (("00", 8), ("01", 9)):
        write_kitti_bin(
            data / "sequences" / seq / "velodyne" / "000000.bin",
            _cloud(300, seed),
            np.zeros(300, dtype=np.float32),
        )
    (data / "sequences" / "00" / "notes.txt").write_text("not a scan")
    out = tmp_path / "out"
    assert main(["segment", str(data), "--model", str(ckpt), "--out", str(out), "--quiet", "--no-knn"]) == 0
    for seq in ("00", "01"):
        base = out / "sequences" / seq / "predictions" / "000000"  # where semantic-kitti-api reads them
        words = np.fromfile(base.with_suffix(".label"), dtype="<u4")
        assert words.shape == (300,) and set(np.unique(words)) <= {10, 30, 40, 50, 70}  # raw ids by default
        assert base.with_suffix(".ply").is_file() and base.with_suffix(".png").is_file()
    assert (out / "semantic-kitti-api.yaml").is_file()


def test_find_scans_skips_label_files_and_the_output_folder(tmp_path: Path) -> None:
    write_kitti_bin(tmp_path / "x.bin", _cloud(10, 1), np.zeros(10, dtype=np.float32))
    (tmp_path / "x.label").write_bytes(b"\0" * 40)
    (tmp_path / "tok_lidarseg.bin").write_bytes(b"\0" * 10)
    write_kitti_bin(tmp_path / "out" / "y.bin", _cloud(10, 2), np.zeros(10, dtype=np.float32))
    found = find_scans([tmp_path], exclude=tmp_path / "out")
    assert [(p.name, str(rel)) for p, rel in found] == [("x.bin", "x")]
    assert scan_stem("a/b/n015.pcd.bin") == "n015"


@pytest.mark.parametrize("case", ["missing", "unknown_format", "empty_scan", "folder_without_scans"])
def test_cli_segment_bad_input_prints_one_line_and_exits_2(
    tmp_path: Path, ckpt: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    if case == "missing":
        target = tmp_path / "nope.bin"
    elif case == "unknown_format":
        target = tmp_path / "scan.xyz"
        target.write_text("1 2 3\n")
    elif case == "empty_scan":
        target = tmp_path / "empty.bin"
        target.write_bytes(b"")
    else:
        target = tmp_path / "folder"
        target.mkdir()
        (target / "readme.txt").write_text("x")
    code = main(["segment", str(target), "--model", str(ckpt), "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 2
    assert str(target) in _one_error_line(capsys, "segment")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("case", ["other_taxonomy", "other_model", "not_a_checkpoint", "missing"])
def test_cli_segment_unusable_checkpoint_prints_one_line_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, tiny_checkpoint
) -> None:
    path = tmp_path / "model.pt"
    if case == "other_taxonomy":
        tiny_checkpoint(path, taxonomy={"name": "kitti19", "class_names": [f"c{i}" for i in range(20)]})
    elif case == "other_model":
        state = create_model("sphnet_tiny").state_dict()
        tiny_checkpoint(path, model={"name": "sphnet_small", "kwargs": {}}, state_dict=state)
    elif case == "not_a_checkpoint":
        path.write_bytes(b"this is not a checkpoint" * 10)
    scan = tmp_path / "a.bin"
    write_kitti_bin(scan, _cloud(50, 1), np.zeros(50, dtype=np.float32))
    assert main(["segment", str(scan), "--model", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert str(path) in _one_error_line(capsys, "segment")


def test_checkpoint_whose_taxonomy_contradicts_the_shipped_one_raises_checkpoint_error(
    tmp_path: Path, tiny_checkpoint
) -> None:
    names = [*CLASS_NAMES[:-1], "tree"]
    path = tiny_checkpoint(tmp_path / "t.pt", taxonomy={"name": "sphnet5", "class_names": names})
    with pytest.raises(CheckpointError, match="taxonomy"):
        Segmenter.from_checkpoint(path)


def test_checkpoint_of_a_users_taxonomy_labels_in_its_classes(tmp_path: Path, tiny_checkpoint) -> None:
    names = [*CLASS_NAMES[:-1], "tree"]
    path = tiny_checkpoint(tmp_path / "t.pt", taxonomy={"name": "custom", "class_names": names})
    segmenter = Segmenter.from_checkpoint(path)
    assert segmenter.taxonomy.class_names == tuple(names) and segmenter.taxonomy.colors.shape == (6, 3)
    assert segmenter.segment(_cloud(300, 1)).max() <= 5


def test_missing_bundled_model_raises_checkpoint_error_that_names_the_fix() -> None:
    with pytest.raises(CheckpointError, match="--model"):
        bundled_weights_path("no_such_model")


def test_segment_file_of_an_empty_scan_raises_input_file_error(tmp_path: Path, segmenter: Segmenter) -> None:
    (tmp_path / "e.bin").write_bytes(b"")
    with pytest.raises(InputFileError, match="empty"):
        segmenter.segment_file(tmp_path / "e.bin")


def test_seen_sensors_come_from_the_checkpoint(tmp_path: Path, tiny_checkpoint) -> None:
    path = tiny_checkpoint(tmp_path / "c.pt", sensors=["os1_64", "vlp16"])
    assert Segmenter.from_checkpoint(path).seen_sensors == ("os1_64", "vlp16")
    assert Segmenter(create_model("sphnet_tiny"), SphericalProjection(8)).seen_sensors == ()


def test_find_scans_refuses_two_scans_that_would_write_the_same_outputs(tmp_path: Path) -> None:
    for folder in ("a", "b"):
        write_kitti_bin(tmp_path / folder / "000000.bin", _cloud(10, 1), np.zeros(10, dtype=np.float32))
    with pytest.raises(ConfigError, match=r"000000\.label"):
        find_scans([tmp_path / "a" / "000000.bin", tmp_path / "b" / "000000.bin"])


@pytest.mark.parametrize("device", ["tpu", "cuda"])
def test_cli_segment_unusable_device_prints_one_line_and_exits_2(
    tmp_path: Path, ckpt: Path, capsys: pytest.CaptureFixture[str], device: str
) -> None:
    if device == "cuda" and torch.cuda.is_available():
        pytest.skip("CUDA is available here, so 'cuda' is a usable device")
    scan = tmp_path / "a.bin"
    write_kitti_bin(scan, _cloud(50, 1), np.zeros(50, dtype=np.float32))
    args = ["segment", str(scan), "--model", str(ckpt), "--out", str(tmp_path / "o"), "--device", device]
    assert main(args) == 2
    assert "device" in _one_error_line(capsys, "segment")


def test_one_outlier_at_1e5_m_changes_no_other_label_and_is_counted(segmenter: Segmenter) -> None:
    points = _cloud(3000, 6)
    with_outlier = np.concatenate([points, np.array([[0.0, 0.0, 1e5]], np.float32)])
    plain, polluted = segmenter.predict(points), segmenter.predict(with_outlier)
    np.testing.assert_array_equal(polluted.labels[:-1], plain.labels)
    assert polluted.labels[-1] == 0 and polluted.beyond_range == 1 and plain.beyond_range == 0


def test_a_bundled_model_loads_by_its_name() -> None:
    segmenter = Segmenter.from_checkpoint("sphnet_small_sim")
    assert segmenter.source == str(bundled_weights_path("sphnet_small_sim"))
    with pytest.raises(CheckpointError, match="not found"):
        Segmenter.from_checkpoint("no_such_model")


def test_describe_names_a_bundled_model_by_name_and_other_checkpoints_by_path(tmp_path: Path) -> None:
    import shutil

    bundled = Segmenter.from_checkpoint("sphnet_small_sim").describe()
    assert "from the bundled model sphnet_small_sim on " in bundled
    assert str(bundled_weights_path("sphnet_small_sim").parent) not in bundled
    copy = tmp_path / "sphnet_small_sim.pt"  # the same name outside the package is the user's file
    shutil.copyfile(bundled_weights_path("sphnet_small_sim"), copy)
    assert f"from {copy} on " in Segmenter.from_checkpoint(copy).describe()
