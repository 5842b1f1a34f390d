"""ROS1 and ROS2 bags: written with rosbags, read back as scans, segmented message by message, copied with a
labelled PointCloud2 topic."""

from __future__ import annotations

import builtins
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbag_helpers import odd_cloud, plain_cloud, write_bag
from sphnet.cli import main
from sphnet.data.formats import read_labels, read_scan
from sphnet.data.formats.rosbag import (
    is_bag,
    iter_bag_clouds,
    labelled_bag_path,
    pointcloud_topics,
    read_bag_scans,
)
from sphnet.errors import ConfigError, OptionalDependencyError, UnknownFormatError
from sphnet.inference import Segmenter, find_scans


@pytest.fixture(scope="module")
def sim_scan(simulated_dataset) -> tuple[np.ndarray, np.ndarray]:
    root = simulated_dataset(["vlp16"], scans=2, seed=5)
    scan = read_scan(sorted(root.rglob("*.bin"))[0])
    return scan.points[:4000], scan.intensity[:4000]


def _clouds(points: np.ndarray, intensity: np.ndarray) -> list:
    odd_points = points[:1000].copy()
    odd_points[[3, 500]] = np.nan  # rows without a point, as organised clouds have
    return [
        plain_cloud(points, intensity, stamp_ns=5 * 10**9),
        odd_cloud(odd_points, intensity[:1000], stamp_ns=5 * 10**9 + 100_000_000),
        plain_cloud(points[:1500], intensity[:1500], stamp_ns=5 * 10**9 + 200_000_000),
    ]


# a ROS2 bag folder, a lone MCAP file of one, a ROS1 bag
@pytest.mark.parametrize("name", ["run", "run/run.mcap", "run.bag"])
def test_bag_round_trip_any_field_order_step_and_endianness(tmp_path: Path, sim_scan, name: str) -> None:
    points, intensity = sim_scan
    write_bag(tmp_path / name.split("/")[0], _clouds(points, intensity), mcap=name.endswith(".mcap"))
    bag = tmp_path / name
    assert is_bag(bag) and pointcloud_topics(bag) == {"/points": 3}
    clouds = list(iter_bag_clouds(bag))  # the only PointCloud2 topic
    assert [c.index for c in clouds] == [0, 1, 2]
    assert [c.stamp for c in clouds] == [5 * 10**9, 5 * 10**9 + 100_000_000, 5 * 10**9 + 200_000_000]
    assert clouds[1].frame_id == "lidar" and clouds[0].name == f"{bag}#000000"
    scans = list(read_bag_scans(bag, "/points"))
    np.testing.assert_array_equal(scans[0].points, points)
    np.testing.assert_array_equal(scans[0].intensity, intensity)
    odd = scans[1]  # big-endian float64 coordinates: the same float32 points, NaN rows dropped
    keep = np.setdiff1d(np.arange(1000), [3, 500])
    np.testing.assert_array_equal(odd.points, points[keep])
    np.testing.assert_array_equal(odd.intensity, intensity[keep])
    np.testing.assert_array_equal(odd.features["ring"], keep % 16)
    assert odd.metadata["points_read"] == 1000 and odd.metadata["dropped_nonfinite"] == 2
    assert odd.metadata["pointcloud2_fields"] == ["intensity", "ring", "z", "x", "y"]
    assert odd.metadata["format"] == "rosbag" and odd.metadata["message"] == 1
    assert len(scans[2]) == 1500


def test_topic_errors_and_read_scan_of_a_bag(tmp_path: Path, sim_scan) -> None:
    points, intensity = sim_scan
    bag = write_bag(tmp_path / "two", [plain_cloud(points[:100], intensity[:100])], topic="/a")
    with pytest.raises(
        ConfigError, match=r"topic /chatter is not a PointCloud2 topic; PointCloud2 topics: /a"
    ):
        next(iter_bag_clouds(bag, "/chatter"))
    with pytest.raises(ConfigError, match=r"topic /b is not in the bag"):
        next(iter_bag_clouds(bag, "/b"))
    with pytest.raises(UnknownFormatError, match=r"holding many scans.*--topic"):
        read_scan(write_bag(tmp_path / "one.bag", [plain_cloud(points[:10], intensity[:10])]))


def test_without_rosbags_the_error_names_the_bag_and_the_extra(
    tmp_path: Path, sim_scan, monkeypatch: pytest.MonkeyPatch
) -> None:
    points, intensity = sim_scan
    bag = write_bag(tmp_path / "x.bag", [plain_cloud(points[:10], intensity[:10])])
    real_import = builtins.__import__

    def no_rosbags(name: str, *args: object, **kwargs: object) -> object:
        if name.startswith("rosbags"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rosbags)
    with pytest.raises(OptionalDependencyError, match=r"x\.bag \(ROS bag\).*'rosbags'.*sphnet\[ros\]"):
        next(iter_bag_clouds(bag))


def test_a_folder_finds_bags_as_single_entries(tmp_path: Path, sim_scan) -> None:
    points, intensity = sim_scan
    write_bag(tmp_path / "data" / "drive", [plain_cloud(points[:10], intensity[:10])])  # ROS2 folder
    write_bag(tmp_path / "data" / "old.bag", [plain_cloud(points[:10], intensity[:10])])
    from sphnet.data.formats import write_kitti_bin

    write_kitti_bin(tmp_path / "data" / "velodyne" / "000000.bin", points[:10], intensity[:10])
    found = find_scans([tmp_path / "data"])
    assert [(p.name, str(rel)) for p, rel in found] == [
        ("drive", "drive"),
        ("old.bag", "old"),
        ("000000.bin", "velodyne/000000"),
    ]


@pytest.mark.parametrize("name", ["run", "run.bag"])
def test_segment_a_bag_message_by_message_and_write_a_labelled_copy(
    tmp_path: Path, sim_scan, tiny_checkpoint, one_torch_thread, name: str
) -> None:
    from rosbags.highlevel import AnyReader

    points, intensity = sim_scan
    bag = write_bag(tmp_path / name, _clouds(points, intensity), mcap=name == "run")
    out = tmp_path / "out"
    ckpt = tiny_checkpoint()
    argv = ["segment", str(bag), "--topic", "/points", "--out", str(out), "--model", str(ckpt)]
    assert main([*argv, "--labelled-bag", "--quiet"]) == 0
    segmenter = Segmenter.from_checkpoint(ckpt)
    labels = []
    for i, scan in enumerate(read_bag_scans(bag)):
        got = read_labels(out / "run" / f"{i:06d}.label").semantic
        expected = np.zeros(scan.metadata["points_read"], dtype=np.int64)  # dropped rows get 0
        rows = scan.metadata.get("kept_rows", np.arange(len(scan)))
        expected[rows] = segmenter.segment(scan.points)
        np.testing.assert_array_equal(got, expected)
        assert (out / "run" / f"{i:06d}.ply").is_file() and (out / "run" / f"{i:06d}.png").is_file()
        labels.append(got)
    stamps = (out / "run" / "messages.txt").read_text().splitlines()
    assert stamps[1:] == [
        f"00000{i} {10**9 + i * 10**7} {5 * 10**9 + i * 100_000_000} lidar" for i in range(3)
    ]
    copy = labelled_bag_path(bag, out)
    assert copy.name == ("run_labelled.bag" if name.endswith(".bag") else "run_labelled") and is_bag(copy)
    if copy.is_dir():  # a ROS2 copy keeps the storage of its source
        assert [p.suffix for p in copy.iterdir() if p.name != "metadata.yaml"] == [".mcap"]
    assert pointcloud_topics(copy) == {"/points": 3, "/points/labelled": 3}
    for i, scan in enumerate(read_bag_scans(copy, "/points/labelled")):
        assert scan.metadata["pointcloud2_fields"][-1] == "label"
        np.testing.assert_array_equal(scan.labels, labels[i][scan.metadata.get("kept_rows", slice(None))])
    with AnyReader([bag]) as src, AnyReader([copy]) as dst:
        original = [(c.topic, t, bytes(raw)) for c, t, raw in src.messages()]
        copied = [(c.topic, t, bytes(raw)) for c, t, raw in dst.messages() if c.topic != "/points/labelled"]
        assert copied == original  # every other message as it was, /chatter included
    # a second run replaces the copy
    assert main([*argv, "--labelled-bag", "--quiet"]) == 0
    assert pointcloud_topics(copy) == {"/points": 3, "/points/labelled": 3}


def test_cli_refuses_a_wrong_topic_before_the_model_loads(tmp_path: Path, sim_scan, capsys) -> None:
    points, intensity = sim_scan
    bag = write_bag(tmp_path / "run.bag", [plain_cloud(points[:10], intensity[:10])])
    missing_model = str(tmp_path / "no-model.pt")  # never opened: the topic is checked first
    assert (
        main(
            ["segment", str(bag), "--topic", "/nope", "--out", str(tmp_path / "o"), "--model", missing_model]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"sphnet segment: error: {bag}: topic /nope is not in the bag; "
        "PointCloud2 topics: /points (1 message)"
    ]
    scan = tmp_path / "a.npy"
    np.save(scan, points[:10])
    assert (
        main(
            [
                "segment",
                str(scan),
                "--topic",
                "/points",
                "--out",
                str(tmp_path / "o"),
                "--model",
                missing_model,
            ]
        )
        == 2
    )
    assert "no ROS bag among the inputs" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_an_unreadable_bag_is_listed_and_the_others_are_segmented(
    tmp_path: Path, sim_scan, tiny_checkpoint, capsys, one_torch_thread
) -> None:
    points, intensity = sim_scan
    good = write_bag(tmp_path / "good.bag", [plain_cloud(points[:300], intensity[:300])])
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\nnot really")
    out = tmp_path / "out"
    argv = ["segment", str(bad), str(good), "--out", str(out), "--model", str(tiny_checkpoint()), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"sphnet segment: error: {bad}: cannot be read as a ROS bag" in err
    assert (out / "good" / "000000.label").is_file() and not (out / "bad").exists()
