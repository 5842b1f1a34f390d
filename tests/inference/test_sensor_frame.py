"""The sensor-frame rule: a georeferenced cloud (x ~ 5e5, y ~ 5e6) is refused by segment and evaluate with a
message naming ``--sensor-origin``, and with the sensor's position it gets the labels of the same scan
written around its sensor."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sphnet.cli import main
from sphnet.data.formats import read_scan, write_kitti_bin
from sphnet.data.formats.core import SENSOR_FRAME_MAX_M, to_sensor_frame
from sphnet.errors import InputFileError

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SENSOR = np.array([512345.0, 5012345.0, 312.0])  # UTM-like position of the sensor


def _scan(tmp_path: Path, simulated_dataset) -> np.ndarray:
    """A simulated scan's points `[N, 3]`, on the LAS file's 1 cm grid (so both copies hold equal points)."""
    root = simulated_dataset(["vlp16"], scans=1, seed=4)
    points = read_scan(root / "sequences" / "00" / "velodyne" / "000000.bin").points.astype(np.float64)
    return np.round(points, 2)


def _write_las(path: Path, points: np.ndarray) -> None:
    laspy = pytest.importorskip("laspy")
    las = laspy.create(point_format=0, file_version="1.2")
    las.header.scales = [0.01, 0.01, 0.01]
    las.header.offsets = [0.0, 0.0, 0.0]  # georeferenced with no offset: the case float32 cannot hold
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.write(str(path))


def test_a_georeferenced_las_is_refused_then_segmented_like_its_sensor_centred_copy(
    tmp_path: Path, simulated_dataset, tiny_checkpoint, capsys: pytest.CaptureFixture[str]
) -> None:
    points = _scan(tmp_path, simulated_dataset)
    _write_las(tmp_path / "geo.las", points + SENSOR)
    write_kitti_bin(tmp_path / "local.bin", points.astype(np.float32), np.zeros(len(points), np.float32))
    common = ["--model", str(tiny_checkpoint()), "--quiet", "--label-ids", "class"]
    assert main(["segment", str(tmp_path / "geo.las"), "--out", str(tmp_path / "o1"), *common]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "geo.las" in err and "--sensor-origin X Y Z" in err
    assert "sensor's frame" in err and "median is at 5123" in err
    assert not list((tmp_path / "o1").glob("*.label"))
    origin = [str(v) for v in SENSOR]
    assert (
        main(
            [
                "segment",
                str(tmp_path / "geo.las"),
                "--out",
                str(tmp_path / "o2"),
                *common,
                "--sensor-origin",
                *origin,
            ]
        )
        == 0
    )
    assert main(["segment", str(tmp_path / "local.bin"), "--out", str(tmp_path / "o3"), *common]) == 0
    geo = np.fromfile(tmp_path / "o2" / "geo.label", dtype="<u4")
    local = np.fromfile(tmp_path / "o3" / "local.label", dtype="<u4")
    assert (geo == local).mean() > 0.999  # the same scan, up to float32 rounding at cell borders


def test_to_sensor_frame_recentres_in_float64_and_refuses_an_origin_outside_the_cloud(tmp_path: Path) -> None:
    points = np.random.default_rng(0).normal(size=(400, 3)) * 10
    _write_las(tmp_path / "geo.las", np.round(points, 2) + SENSOR)
    scan = read_scan(tmp_path / "geo.las")
    assert np.abs(scan.points).max() < 100  # read with a precision shift, not as float32 at 5e6 m
    with pytest.raises(InputFileError, match="from the file's origin"):
        to_sensor_frame(scan)
    centred = to_sensor_frame(scan, SENSOR)
    np.testing.assert_allclose(centred.points, np.round(points, 2), atol=1e-4)
    assert centred.metadata["origin"] == SENSOR.tolist()
    with pytest.raises(InputFileError, match="from the sensor origin 0 0 0 given"):
        to_sensor_frame(scan, [0.0, 0.0, 0.0])
    near = read_scan(tmp_path / "geo.las")
    near.points[:] = 0.5 * SENSOR_FRAME_MAX_M
    near.metadata.pop("origin")
    assert to_sensor_frame(near) is near  # half a kilometre from its sensor: still a sensor's scan


def test_evaluate_refuses_a_far_dataset_and_scores_it_with_the_sensor_origin(
    tmp_path: Path, simulated_dataset, tiny_checkpoint, capsys: pytest.CaptureFixture[str]
) -> None:
    root = simulated_dataset(["vlp16"], scans=1, seed=4)
    far = tmp_path / "far"
    shutil.copytree(root, far)
    scan = far / "sequences" / "00" / "velodyne" / "000000.bin"
    record = np.fromfile(scan, dtype="<f4").reshape(-1, 4)
    record[:, :3] += np.float32(3000.0)  # 5 km off, still precise in float32
    record.tofile(scan)
    args = ["evaluate", str(far), "--model", str(tiny_checkpoint()), "--quiet"]
    assert main([*args, "--out", str(tmp_path / "e1")]) == 2
    assert "--sensor-origin" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "e2"), "--sensor-origin", "3000", "3000", "3000"]) == 0
    assert (
        main(
            [
                "evaluate",
                str(root),
                "--model",
                str(tiny_checkpoint()),
                "--quiet",
                "--out",
                str(tmp_path / "e3"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    shifted, plain = ((tmp_path / e / "metrics.json").read_text() for e in ("e2", "e3"))
    a, b = (json.loads(t)["combined"]["overall"]["point"] for t in (shifted, plain))
    assert abs(a["accuracy"] - b["accuracy"]) < 1e-3
