"""Write-then-read round trips for every point-cloud and label format of sphnet.data.formats."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sphnet.data import formats as F
from sphnet.data.formats import read_labels, read_scan
from sphnet.errors import OptionalDependencyError


def _cloud(n: int = 200, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    points = (rng.normal(size=(n, 3)) * 10).astype(np.float32)
    intensity = rng.random(n).astype(np.float32)
    labels = rng.choice([0, 10, 40, 44, 70, 252], size=n).astype(np.int64)
    return points, intensity, labels


def test_kitti_bin_and_label_round_trip_bit_exact(tmp_path: Path) -> None:
    points, intensity, labels = _cloud()
    inst = np.arange(len(labels)) % 7
    F.write_kitti_bin(tmp_path / "velodyne" / "000001.bin", points, intensity)
    F.write_kitti_label(tmp_path / "labels" / "000001.label", labels, inst)
    scan = read_scan(tmp_path / "velodyne" / "000001.bin")
    assert scan.metadata["format"] == "kitti"
    assert scan.metadata["label_path"] == str(tmp_path / "labels" / "000001.label")  # found by itself
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.features["intensity"], intensity)
    np.testing.assert_array_equal(scan.labels, labels)
    np.testing.assert_array_equal(scan.instances, inst)
    assert scan.points.dtype == np.float32 and scan.labels.dtype == np.int64
    assert scan.metadata["dropped_nonfinite"] == 0 and scan.metadata["dropped_zero_range"] == 0


def test_kitti_label_packs_semantic_low_and_instance_high_16_bits(tmp_path: Path) -> None:
    F.write_kitti_label(tmp_path / "a.label", np.array([40, 10]), np.array([0, 3]))
    words = np.fromfile(tmp_path / "a.label", dtype="<u4")
    np.testing.assert_array_equal(words, [40, 10 | (3 << 16)])
    sem, inst = read_labels(tmp_path / "a.label")
    np.testing.assert_array_equal(sem, [40, 10])
    np.testing.assert_array_equal(inst, [0, 3])


def test_explicit_label_path_overrides_discovery(tmp_path: Path) -> None:
    points, intensity, labels = _cloud(50)
    F.write_kitti_bin(tmp_path / "scan.bin", points, intensity)
    F.write_kitti_label(tmp_path / "other" / "x.label", labels)
    scan = read_scan(tmp_path / "scan.bin", label_path=tmp_path / "other" / "x.label")
    np.testing.assert_array_equal(scan.labels, labels)


def test_scan_without_label_file_has_no_labels(tmp_path: Path) -> None:
    points, intensity, _ = _cloud(30)
    F.write_kitti_bin(tmp_path / "velodyne" / "000000.bin", points, intensity)
    scan = read_scan(tmp_path / "velodyne" / "000000.bin")
    assert scan.labels is None and scan.instances is None and scan.metadata["label_path"] is None


def test_nuscenes_pcd_bin_and_lidarseg_round_trip(tmp_path: Path) -> None:
    points, intensity, _ = _cloud(120)
    ring = np.arange(120) % 32
    lab = np.arange(120) % 32
    F.write_nuscenes_bin(tmp_path / "n015__LIDAR_TOP__1.pcd.bin", points, intensity, ring)
    F.write_lidarseg_label(tmp_path / "tok_lidarseg.bin", lab)
    scan = read_scan(tmp_path / "n015__LIDAR_TOP__1.pcd.bin", label_path=tmp_path / "tok_lidarseg.bin")
    assert scan.metadata["format"] == "nuscenes" and scan.metadata["sensor"] == "hdl32e"
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.features["ring"], ring)
    np.testing.assert_array_equal(scan.labels, lab)


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip_every_encoding(tmp_path: Path, data: str) -> None:
    points, intensity, labels = _cloud(300)
    ring = (np.arange(300) % 64).astype(np.uint16)
    F.write_pcd(tmp_path / "a.pcd", points, {"intensity": intensity, "ring": ring}, labels=labels, data=data)
    scan = read_scan(tmp_path / "a.pcd")
    assert scan.metadata["pcd_data"] == data
    np.testing.assert_array_equal(scan.points, points)  # ascii writes repr(float): exact for float32
    np.testing.assert_array_equal(scan.features["intensity"], intensity)
    np.testing.assert_array_equal(scan.features["ring"], ring)
    np.testing.assert_array_equal(scan.labels, labels)


def test_pcd_reads_pcl_style_header_with_comments_and_multi_count_field(tmp_path: Path) -> None:
    body = np.zeros(2, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("h", "<f4", (3,)), ("label", "<u4")])
    body["x"] = [1, 2]
    body["h"] = [[1, 2, 3], [4, 5, 6]]
    body["label"] = [7, 8]
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z h label\nSIZE 4 4 4 4 4\n"
        "TYPE F F F F U\nCOUNT 1 1 1 3 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\n"
        "DATA binary\n"
    )
    (tmp_path / "m.pcd").write_bytes(header.encode() + body.tobytes())
    scan = read_scan(tmp_path / "m.pcd")
    np.testing.assert_array_equal(scan.features["h"], [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(scan.labels, [7, 8])


def test_pcd_interoperates_with_pypcd4(tmp_path: Path) -> None:
    pypcd4 = pytest.importorskip("pypcd4")
    points, intensity, _ = _cloud(100)
    xyzi = np.concatenate([points, intensity[:, None]], axis=1)
    for enc in ("ascii", "binary", "binary_compressed"):
        path = tmp_path / f"theirs_{enc}.pcd"
        pypcd4.PointCloud.from_xyzi_points(xyzi).save(path, encoding=pypcd4.Encoding(enc))
        scan = read_scan(path)
        np.testing.assert_allclose(scan.points, points, rtol=0, atol=1e-6 if enc == "ascii" else 0)
        ours = tmp_path / f"ours_{enc}.pcd"
        F.write_pcd(ours, points, {"intensity": intensity}, data=enc)
        back = pypcd4.PointCloud.from_path(ours).numpy(("x", "y", "z", "intensity"))
        np.testing.assert_allclose(back, xyzi, rtol=0, atol=1e-6 if enc == "ascii" else 0)


@pytest.mark.parametrize("text", [False, True])
def test_ply_round_trip_with_label_colour_and_intensity(tmp_path: Path, text: bool) -> None:
    points, intensity, _ = _cloud(80)
    classes = np.arange(80) % 6
    F.write_ply(tmp_path / "a.ply", points, labels=classes, features={"intensity": intensity}, text=text)
    scan = read_scan(tmp_path / "a.ply")
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.labels, classes)
    np.testing.assert_array_equal(scan.features["intensity"], intensity)
    from sphnet.data.taxonomy import CLASS_COLORS

    rgb = np.stack([scan.features[c] for c in ("red", "green", "blue")], axis=1)
    np.testing.assert_array_equal(rgb, CLASS_COLORS[classes])


def test_ply_header_is_binary_little_endian_with_standard_vertex_properties(tmp_path: Path) -> None:
    points, _, _ = _cloud(5)
    F.write_ply(tmp_path / "a.ply", points, labels=np.array([0, 1, 2, 3, 4]))
    head = (tmp_path / "a.ply").read_bytes().split(b"end_header")[0].decode()
    assert "format binary_little_endian 1.0" in head
    for prop in ("float x", "float y", "float z", "uchar red", "uchar green", "uchar blue", "int label"):
        assert f"property {prop}" in head


def test_ply_raw_ids_get_distinct_stable_colours(tmp_path: Path) -> None:
    points, _, _ = _cloud(4)
    F.write_ply(tmp_path / "a.ply", points, labels=np.array([10, 40, 10, 70]))
    scan = read_scan(tmp_path / "a.ply")
    rgb = np.stack([scan.features[c] for c in ("red", "green", "blue")], axis=1)
    np.testing.assert_array_equal(rgb[0], rgb[2])
    assert len({tuple(c) for c in rgb.tolist()}) == 3


def test_las_round_trip_classification_and_intensity(tmp_path: Path) -> None:
    laspy = pytest.importorskip("laspy")
    points, _, _ = _cloud(60)
    las = laspy.create(point_format=1, file_version="1.2")
    las.header.scales = [0.001, 0.001, 0.001]
    las.header.offsets = [0.0, 0.0, 0.0]
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.intensity = np.arange(60, dtype=np.uint16)
    las.classification = (np.arange(60) % 10).astype(np.uint8)
    las.write(str(tmp_path / "a.las"))
    scan = read_scan(tmp_path / "a.las")
    np.testing.assert_allclose(scan.points, points, atol=0.0006)  # 1 mm LAS scale
    np.testing.assert_array_equal(scan.labels, np.arange(60) % 10)
    np.testing.assert_array_equal(scan.features["intensity"], np.arange(60))


def test_laz_round_trip_and_far_clouds_are_shifted_by_the_header_offset(tmp_path: Path) -> None:
    laspy = pytest.importorskip("laspy")
    pytest.importorskip("lazrs")
    points, _, _ = _cloud(40)
    las = laspy.create(point_format=0, file_version="1.2")
    las.header.scales = [0.001, 0.001, 0.001]
    las.header.offsets = [500000.0, 5000000.0, 0.0]  # UTM-like
    p64 = points.astype(np.float64)
    las.x = p64[:, 0] + 500000.0
    las.y = p64[:, 1] + 5000000.0
    las.z = p64[:, 2]
    las.write(str(tmp_path / "a.laz"))
    scan = read_scan(tmp_path / "a.laz")
    assert scan.metadata["origin"] == [500000.0, 5000000.0, 0.0]
    np.testing.assert_allclose(scan.points, points, atol=0.0006)


def test_npy_round_trip_s2ae_five_column_layout(tmp_path: Path) -> None:
    points, intensity, labels = _cloud(50)
    F.write_npy(tmp_path / "a.npy", points, intensity, labels)
    scan = read_scan(tmp_path / "a.npy")
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.features["intensity"], intensity)
    np.testing.assert_array_equal(scan.labels, labels)
    F.write_npy(tmp_path / "b.npy", points)
    assert read_scan(tmp_path / "b.npy").labels is None


def test_npz_round_trip_named_features(tmp_path: Path) -> None:
    points, intensity, labels = _cloud(50)
    F.write_npz(
        tmp_path / "a.npz",
        points,
        {"intensity": intensity, "row": np.arange(50.0)},
        labels=labels,
        instances=np.arange(50),
    )
    scan = read_scan(tmp_path / "a.npz")
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.features["row"], np.arange(50.0))
    np.testing.assert_array_equal(scan.labels, labels)
    np.testing.assert_array_equal(scan.instances, np.arange(50))


def test_npz_a2d2_reflectance_becomes_intensity(tmp_path: Path) -> None:
    points, intensity, _ = _cloud(20)
    np.savez(tmp_path / "x.npz", points=points.astype(np.float64), reflectance=intensity.astype(np.float64))
    scan = read_scan(tmp_path / "x.npz")
    np.testing.assert_allclose(scan.features["intensity"], intensity)


def test_label_txt_pc_urban_style_found_beside_ply(tmp_path: Path) -> None:
    points, _, _ = _cloud(10)
    F.write_ply(tmp_path / "seg" / "PLY" / "cloud.3.ply", points)
    (tmp_path / "seg" / "Label").mkdir()
    np.savetxt(
        tmp_path / "seg" / "Label" / "cloud.3Label.txt",
        np.stack([np.arange(10) % 4, np.arange(10)], axis=1),
        fmt="%d",
    )
    scan = read_scan(tmp_path / "seg" / "PLY" / "cloud.3.ply")
    np.testing.assert_array_equal(scan.labels, np.arange(10) % 4)
    np.testing.assert_array_equal(scan.instances, np.arange(10))


def test_writes_are_atomic_no_temporary_files_left(tmp_path: Path) -> None:
    points, _, labels = _cloud(10)
    F.write_pcd(tmp_path / "a.pcd", points, data="binary_compressed")
    F.write_ply(tmp_path / "a.ply", points, labels=labels)
    F.write_npz(tmp_path / "a.npz", points)
    F.write_npy(tmp_path / "a.npy", points)
    F.write_lidarseg_label(tmp_path / "a.bin", labels % 32)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "a.npy", "a.npz", "a.pcd", "a.ply"]


# ---- LZF


def test_lzf_decoder_handles_literal_runs_and_overlapping_back_references() -> None:
    # "abc" literal, then a back-reference of length 9 at distance 3 (overlapping): "abcabcabcabc"
    stream = bytes([2]) + b"abc" + bytes([(7 << 5) | 0, 9 - 2 - 7, 2])
    assert F.lzf_decompress(stream, 12) == b"abcabcabcabc"
    with pytest.raises(ValueError, match="13 bytes"):
        F.lzf_decompress(stream, 13)  # a stream shorter than the size it should have
    with pytest.raises(ValueError):
        F.lzf_decompress(stream, 11)  # one that does not fit


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.binary(min_size=1, max_size=3000)
    | st.lists(st.sampled_from([b"ab", b"xyz", b"\0" * 7]), min_size=1, max_size=400).map(b"".join)
)
def test_lzf_compress_decompress_is_identity(data: bytes) -> None:
    comp = F.lzf_compress(data)
    assert len(comp) <= len(data) + len(data) // 32 + 1  # incompressible data grows by its literal runs
    assert F.lzf_decompress(comp, len(data)) == data


# ---- property-based round trips


finite_f32 = st.floats(min_value=-200, max_value=200, allow_nan=False, width=32).filter(
    lambda v: abs(v) > 1e-3
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    points=hnp.arrays(
        np.float32,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=40).map(lambda s: (s[0], 3)),
        elements=finite_f32,
    ),
    data=st.sampled_from(["ascii", "binary", "binary_compressed"]),
)
def test_random_clouds_round_trip_through_pcd_and_kitti(
    tmp_path: Path, points: np.ndarray, data: str
) -> None:
    labels = np.arange(points.shape[0]) % 5
    F.write_pcd(tmp_path / "p.pcd", points, labels=labels, data=data)
    scan = read_scan(tmp_path / "p.pcd")
    np.testing.assert_array_equal(scan.points, points)
    np.testing.assert_array_equal(scan.labels, labels)
    F.write_kitti_bin(tmp_path / "k.bin", points, np.zeros(points.shape[0]))
    np.testing.assert_array_equal(read_scan(tmp_path / "k.bin").points, points)


def test_pcd_binary_compressed_without_the_lzf_module_names_the_file_and_the_package(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import builtins

    points, intensity, labels = _cloud(500)
    F.write_pcd(tmp_path / "a.pcd", points, {"intensity": intensity}, labels=labels, data="binary_compressed")
    F.write_pcd(tmp_path / "b.pcd", points, data="binary")
    real_import = builtins.__import__

    def no_lzf(name: str, *args: object, **kwargs: object) -> object:
        if name == "lzf":
            raise ImportError("no lzf")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_lzf)
    with pytest.raises(OptionalDependencyError, match=r"a\.pcd \(PCD binary_compressed\).*python-neo-lzf"):
        read_scan(tmp_path / "a.pcd")
    with pytest.raises(OptionalDependencyError, match=r"c\.pcd.*python-neo-lzf"):
        F.write_pcd(tmp_path / "c.pcd", points, data="binary_compressed")
    assert not (tmp_path / "c.pcd").exists()
    np.testing.assert_array_equal(read_scan(tmp_path / "b.pcd").points, points)  # other bodies need no lzf


def test_far_float64_cloud_is_shifted_by_a_recorded_origin_not_refused(tmp_path: Path) -> None:
    points, _, _ = _cloud(30)
    utm = points.astype(np.float64) + np.array([500000.0, 5000000.0, 300.0])
    (tmp_path / "utm64.pcd").write_bytes(
        (
            b"VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 30\nHEIGHT 1\n"
            b"POINTS 30\nDATA binary\n"
        )
        + utm.astype("<f8").tobytes()
    )
    scan = read_scan(tmp_path / "utm64.pcd")
    origin = np.asarray(scan.metadata["origin"])
    np.testing.assert_allclose(origin, np.round(np.median(utm, axis=0)))
    np.testing.assert_allclose(scan.points + origin, utm, atol=1e-5)


def test_ply_cloudcompare_scalar_fields_are_recognised(tmp_path: Path) -> None:
    points, intensity, _ = _cloud(6)
    F.write_ply(
        tmp_path / "cc.ply",
        points,
        features={"scalar_Intensity": intensity, "scalar_Label": np.arange(6, dtype=np.int32)},
    )
    scan = read_scan(tmp_path / "cc.ply")
    np.testing.assert_array_equal(scan.labels, np.arange(6))
    np.testing.assert_array_equal(scan.features["intensity"], intensity)
