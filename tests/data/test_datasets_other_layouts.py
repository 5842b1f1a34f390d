"""nuScenes-lidarseg, A2D2, PC-Urban and Waymo v2 adapters on tiny fixtures in their official layouts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dataset_layouts import write_waymo

from sphnet.data import formats as F
from sphnet.data.datasets import A2D2Dataset, NuScenesDataset, PcUrbanDataset, open_dataset
from sphnet.data.datasets.a2d2 import distort_pixels
from sphnet.errors import ConfigError, InputFileError, LabelMapError

# ---- nuScenes-lidarseg

NUSC_CATEGORIES = ["noise", "animal", "human.pedestrian.adult"]


def _nuscenes(root: Path, version: str = "v1.0-mini") -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    tables = root / version
    tables.mkdir(parents=True)
    sample_data, lidarseg, labels = [], [], {}
    for k, (token, ts, key) in enumerate(
        [("sd2", 200, True), ("sd1", 100, True), ("sd3", 300, True), ("sweep", 150, False)]
    ):
        folder = "samples" if key else "sweeps"
        fname = f"{folder}/LIDAR_TOP/n015__LIDAR_TOP__{ts}.pcd.bin"
        n = 10 + k
        F.write_nuscenes_bin(
            root / fname, (rng.normal(size=(n, 3)) * 5).astype(np.float32), rng.random(n), np.arange(n) % 32
        )
        sample_data.append(
            {
                "token": token,
                "sample_token": f"s_{token}",
                "filename": fname,
                "fileformat": "pcd",
                "is_key_frame": key,
                "timestamp": ts,
            }
        )
        if token in ("sd1", "sd2"):
            lab = np.array([17, 24, 30, 28, 2, 0, 9, 27, 14, 31, 26, 23][:n])
            F.write_lidarseg_label(root / "lidarseg" / version / f"{token}_lidarseg.bin", lab)
            lidarseg.append(
                {
                    "token": f"ls_{token}",
                    "sample_data_token": token,
                    "filename": f"lidarseg/{version}/{token}_lidarseg.bin",
                }
            )
            labels[token] = lab
    sample_data.append(
        {
            "token": "cam",
            "sample_token": "s_sd1",
            "filename": "samples/CAM_FRONT/x.jpg",
            "fileformat": "jpg",
            "is_key_frame": True,
            "timestamp": 100,
        }
    )
    (tables / "sample_data.json").write_text(json.dumps(sample_data))
    (tables / "lidarseg.json").write_text(json.dumps(lidarseg))
    (tables / "category.json").write_text(
        json.dumps([{"token": f"c{i}", "name": n, "index": i} for i, n in enumerate(NUSC_CATEGORIES)])
    )
    (tables / "scene.json").write_text(
        json.dumps([{"token": "scA", "name": "scene-0001"}, {"token": "scB", "name": "scene-0002"}])
    )
    (tables / "sample.json").write_text(
        json.dumps(
            [
                {"token": "s_sd1", "scene_token": "scA"},
                {"token": "s_sd2", "scene_token": "scB"},
                {"token": "s_sd3", "scene_token": "scB"},
            ]
        )
    )
    return labels


def test_nuscenes_lists_labelled_keyframes_in_time_order(tmp_path: Path) -> None:
    labels = _nuscenes(tmp_path)
    ds = open_dataset("nuscenes", tmp_path)
    assert ds.version == "v1.0-mini" and [s.scan_id for s in ds] == ["sd1", "sd2"]
    s = ds[0]
    assert s.sensor == "hdl32e" and s.dataset == "nuscenes"
    np.testing.assert_array_equal(s.scan.labels, labels["sd1"])
    np.testing.assert_array_equal(s.labels, [1, 3, 5, 4, 2, 0, 4, 3, 1, 0, 3, 1][: len(s.labels)])
    assert "ring" in s.scan.features and s.scan.metadata["sample_data_token"] == "sd1"


def test_nuscenes_unlabelled_keyframes_and_scene_filter(tmp_path: Path) -> None:
    _nuscenes(tmp_path)
    every = NuScenesDataset(tmp_path, labelled_only=False)
    assert [s.scan_id for s in every] == ["sd1", "sd2", "sd3"] and every[2].labels is None
    only_b = NuScenesDataset(tmp_path, scenes=["scene-0002"], labelled_only=False)
    assert [s.scan_id for s in only_b] == ["sd2", "sd3"]


def test_nuscenes_official_split_without_devkit_asks_for_scenes(tmp_path: Path) -> None:
    _nuscenes(tmp_path)
    import importlib.util

    if importlib.util.find_spec("nuscenes") is not None:
        pytest.skip("nuscenes-devkit installed: the official split is available")
    with pytest.raises(ConfigError, match="scenes="):
        NuScenesDataset(tmp_path, "train")


def test_nuscenes_category_table_disagreeing_with_map_is_refused(tmp_path: Path) -> None:
    _nuscenes(tmp_path)
    (tmp_path / "v1.0-mini" / "category.json").write_text(
        json.dumps([{"name": "vehicle.car", "index": 1}, {"name": "some.new.name", "index": 2}])
    )
    with pytest.raises(LabelMapError, match=r"'vehicle\.car': table index 1, map index 17"):
        NuScenesDataset(tmp_path)


def test_nuscenes_missing_tables_raise(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no table folder"):
        NuScenesDataset(tmp_path)
    (tmp_path / "v1.0-mini").mkdir()
    with pytest.raises(InputFileError, match=r"sample_data\.json: nuScenes table is missing"):
        NuScenesDataset(tmp_path)
    (tmp_path / "v1.0-mini" / "sample_data.json").write_text("[{")
    with pytest.raises(InputFileError, match="not valid JSON"):
        NuScenesDataset(tmp_path)


# ---- A2D2

CAMERA = {
    "CamMatrix": [[100.0, 0.0, 32.0], [0.0, 100.0, 24.0], [0.0, 0.0, 1.0]],
    "CamMatrixOriginal": [[100.0, 0.0, 32.0], [0.0, 100.0, 24.0], [0.0, 0.0, 1.0]],
    "Distortion": [[0.0, 0.0, 0.0, 0.0, 0.0]],
    "Lens": "Telecam",
    "Resolution": [64, 48],
}


def _a2d2(root: Path) -> None:
    from PIL import Image

    (root / "cams_lidars.json").write_text(json.dumps({"cameras": {"front_center": CAMERA}}))
    (root / "class_list.json").write_text(
        json.dumps(
            {
                "#ff0000": "Car 1",
                "#00ff00": "Nature object",
                "#0000ff": "RD normal street",
                "#ffff00": "Buildings",
            }
        )
    )
    img = np.zeros((48, 64, 3), dtype=np.uint8)
    img[:, :16] = [255, 0, 0]
    img[:, 16:32] = [0, 255, 0]
    img[:, 32:48] = [0, 0, 255]
    img[:, 48:56] = [255, 255, 0]
    img[:, 56:] = [12, 34, 56]  # a colour missing from class_list.json
    label_dir = root / "20180807_145028" / "label" / "cam_front_center"
    label_dir.mkdir(parents=True)
    Image.fromarray(img).save(label_dir / "20180807145028_label_frontcenter_000000091.png")
    lidar = root / "20180807_145028" / "lidar" / "cam_front_center"
    lidar.mkdir(parents=True)
    cols = np.array([5.2, 20.0, 40.4, 50.0, 60.0, 10.0])
    rows = np.array([10.0, 30.0, 47.2, 3.0, 20.0, 80.0])  # the last one is below the image
    np.savez(
        lidar / "20180807145028_lidar_frontcenter_000000091.npz",
        points=np.array(
            [[5, 1, 0], [6, 0, 1], [7, -1, 0], [8, 0, 2], [9, 0, 0], [10, 1, 1]], dtype=np.float64
        ),
        reflectance=np.linspace(0, 1, 6),
        row=rows,
        col=cols,
    )


def test_a2d2_labels_come_from_the_label_image_colours(tmp_path: Path) -> None:
    _a2d2(tmp_path)
    ds = A2D2Dataset(tmp_path)
    s = ds[0]
    assert len(ds) == 1 and s.sensor == "vlp16" and s.scan.metadata["camera"] == "front_center"
    np.testing.assert_array_equal(s.scan.labels, [0, 43, 50, 52, 255, 255])
    np.testing.assert_array_equal(s.labels, [1, 5, 3, 4, 0, 0])  # road -> ground, buildings -> man-made
    parity = A2D2Dataset(tmp_path, label_map="a2d2-s2ae")[0]
    np.testing.assert_array_equal(parity.labels, [1, 5, 4, 0, 1, 1])  # the original's bugs
    np.testing.assert_allclose(s.scan.features["intensity"], np.linspace(0, 1, 6), rtol=1e-6)


def test_a2d2_camera_filter_and_unknown_class_name(tmp_path: Path) -> None:
    _a2d2(tmp_path)
    assert len(A2D2Dataset(tmp_path, cameras=["side_left"])) == 0
    (tmp_path / "class_list.json").write_text(json.dumps({"#ff0000": "Spaceship"}))
    with pytest.raises(InputFileError, match="unknown A2D2 class name 'Spaceship'"):
        A2D2Dataset(tmp_path)


def test_distort_pixels_is_identity_without_distortion_and_matches_closed_forms() -> None:
    cols, rows = np.array([0.0, 32.0, 50.5]), np.array([3.0, 24.0, 40.0])
    c, r = distort_pixels(cols, rows, CAMERA)
    np.testing.assert_allclose(c, cols, atol=1e-12)
    np.testing.assert_allclose(r, rows, atol=1e-12)
    # radial k1 only, point on the horizontal axis at normalised x = 0.5: x_d = x (1 + k1 x^2)
    tele = {**CAMERA, "Distortion": [0.2, 0, 0, 0, 0]}
    c, r = distort_pixels(np.array([82.0]), np.array([24.0]), tele)
    np.testing.assert_allclose(c, 32 + 100 * 0.5 * (1 + 0.2 * 0.25), atol=1e-9)
    np.testing.assert_allclose(r, 24.0, atol=1e-9)
    # tangential p1 only, on the vertical axis at y = 0.5: y_d = y + p1 (r2 + 2 y^2) = 0.5 + p1 * 0.75
    tang = {**CAMERA, "Distortion": [0, 0, 0.1, 0, 0]}
    _, r = distort_pixels(np.array([32.0]), np.array([74.0]), tang)
    np.testing.assert_allclose(r, 24 + 100 * (0.5 + 0.1 * 0.75), atol=1e-9)
    # equidistant fisheye, k = 0: r = 1 -> theta_d = atan(1) = pi/4
    fish = {**CAMERA, "Distortion": [0, 0, 0, 0], "Lens": "Fisheye"}
    c, _ = distort_pixels(np.array([132.0]), np.array([24.0]), fish)
    np.testing.assert_allclose(c, 32 + 100 * np.pi / 4, atol=1e-9)


# ---- PC-Urban


def test_pc_urban_reads_ply_with_label_txt(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    for seg in ("seg1", "seg2"):
        F.write_ply(tmp_path / seg / "PLY" / "pcu.7.ply", (rng.normal(size=(6, 3)) * 5).astype(np.float32))
        (tmp_path / seg / "Label").mkdir(parents=True)
        np.savetxt(
            tmp_path / seg / "Label" / "pcu.7Label.txt",
            np.array([[1, 0], [3, 1], [11, 0], [10, 2], [8, 0], [0, 0]]),
            fmt="%d",
        )
    ds = PcUrbanDataset(tmp_path)
    assert [s.scan_id for s in ds] == ["seg1/pcu.7", "seg2/pcu.7"]
    s = ds[0]
    assert s.sensor == "os1_64"
    np.testing.assert_array_equal(s.labels, [1, 2, 3, 4, 5, 0])
    np.testing.assert_array_equal(s.scan.instances, [0, 1, 0, 2, 0, 0])
    assert len(PcUrbanDataset(tmp_path, segments=["seg2"])) == 1
    with pytest.raises(InputFileError, match="seg9"):
        PcUrbanDataset(tmp_path, segments=["seg9"])


def test_pc_urban_label_count_mismatch_raises(tmp_path: Path) -> None:
    F.write_ply(tmp_path / "s" / "PLY" / "a.ply", np.ones((3, 3), dtype=np.float32))
    (tmp_path / "s" / "Label").mkdir(parents=True)
    (tmp_path / "s" / "Label" / "aLabel.txt").write_text("1 0\n2 0\n")
    with pytest.raises(InputFileError, match="2 labels but the scan"):
        PcUrbanDataset(tmp_path)[0]


# ---- Waymo v2


def test_waymo_decodes_top_lidar_range_image_and_labels(tmp_path: Path) -> None:
    ref = write_waymo(tmp_path)
    ds = open_dataset("waymo", tmp_path, split="train")
    assert len(ds) == 1 and ds[0].scan_id.endswith("/1000")
    s = ds[0]
    rng = ref["range"][..., 0]
    valid = rng.ravel() > 0
    assert len(s.scan) == valid.sum() == 31 and s.sensor == "waymo_top"
    np.testing.assert_allclose(np.linalg.norm(s.points, axis=1), rng.ravel()[valid], rtol=1e-6)
    rows = np.divmod(np.flatnonzero(valid), 8)[0]
    elev = np.arcsin(s.points[:, 2] / np.linalg.norm(s.points, axis=1))
    np.testing.assert_allclose(elev, ref["incl"][::-1][rows], atol=1e-5)  # row 0 = top beam
    np.testing.assert_array_equal(s.scan.labels, ref["labels"][..., 1].ravel()[valid])
    np.testing.assert_array_equal(s.scan.instances, np.full(31, 5))
    np.testing.assert_array_equal(s.labels, ds.label_map.map(s.scan.labels))


def test_waymo_middle_column_faces_forward_in_the_vehicle_frame(tmp_path: Path) -> None:
    ref = write_waymo(tmp_path)
    sensor = open_dataset("waymo", tmp_path)[0]
    vehicle = open_dataset("waymo", tmp_path, frame="vehicle")[0]
    e = ref["extrinsic"]
    np.testing.assert_allclose(
        vehicle.points, sensor.points.astype(np.float64) @ e[:3, :3].T + e[:3, 3], atol=1e-4
    )
    # pixel (row 3, column W/2): azimuth -pi/W in the vehicle frame, just right of straight ahead
    idx = np.flatnonzero(ref["range"][..., 0].ravel() > 0).tolist().index(3 * 8 + 4)
    d = vehicle.points[idx] - e[:3, 3]
    assert np.isclose(np.arctan2(d[1], d[0]), -np.pi / 8, atol=1e-5)


def test_waymo_unlabelled_frames_and_bad_split(tmp_path: Path) -> None:
    write_waymo(tmp_path)
    every = open_dataset("waymo", tmp_path, labelled_only=False)
    assert len(every) == 2 and every[1].labels is None
    with pytest.raises(ConfigError, match="unknown split"):
        open_dataset("waymo", tmp_path, split="dev")


def test_waymo_without_pyarrow_raises_optional_dependency_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import builtins

    from sphnet.errors import OptionalDependencyError

    real_import = builtins.__import__

    def no_pyarrow(name: str, *args: object, **kwargs: object) -> object:
        if name.startswith("pyarrow"):
            raise ImportError("no pyarrow")
        return real_import(name, *args, **kwargs)

    (tmp_path / "training" / "lidar").mkdir(parents=True)
    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    with pytest.raises(OptionalDependencyError, match=r"sphnet\[waymo\]"):
        open_dataset("waymo", tmp_path)
