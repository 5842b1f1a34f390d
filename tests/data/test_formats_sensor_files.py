"""Scan files as LiDAR drivers and point-cloud tools write them, beyond sphnet's own writers: PCL's padded
binary PCD, big-endian doubles (PLY ``binary_big_endian``, ``.npy`` / ``.npz`` of ``>f8`` arrays)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sphnet.cli import main
from sphnet.data.formats import read_scan
from sphnet.data.formats.core import to_sensor_frame
from sphnet.errors import InputFileError

# an Ouster OS1-style record: mixed sizes and types, as the ouster-ros driver's clouds are saved
_OUSTER = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("intensity", "<f4"),
        ("t", "<u4"),
        ("reflectivity", "<u2"),
        ("ring", "<u2"),
        ("ambient", "<u2"),
        ("range", "<u4"),
    ]
)
_OUSTER_HEADER = (
    "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
    "FIELDS x y z intensity t reflectivity ring ambient range\n"
    "SIZE 4 4 4 4 4 2 2 2 4\nTYPE F F F F U U U U U\nCOUNT 1 1 1 1 1 1 1 1 1\n"
    "WIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
)


def _ouster_records(width: int, height: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """An organised cloud `[height * width]` of Ouster records, no-return pixels at 0, 0, 0; and the mask
    of the no-return pixels."""
    rng = np.random.default_rng(seed)
    n = width * height
    az, el, r = rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.3, 0.3, n), rng.uniform(2.0, 60.0, n)
    rec = np.zeros(n, dtype=_OUSTER)
    rec["x"], rec["y"], rec["z"] = r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)
    rec["intensity"] = rng.uniform(0.0, 3000.0, n)
    rec["t"] = np.tile(np.arange(width, dtype=np.uint32) * 48_828, height)
    rec["reflectivity"] = rng.integers(0, 65_535, n)
    rec["ring"] = np.repeat(np.arange(height, dtype=np.uint16), width)
    rec["ambient"] = rng.integers(0, 65_535, n)
    rec["range"] = (r * 1000.0).astype(np.uint32)
    no_return = rng.random(n) < 0.2
    for axis in ("x", "y", "z", "range"):
        rec[axis][no_return] = 0
    return rec, no_return


def _pcl_binary_pcd(path: Path, rec: np.ndarray, width: int, height: int, page: int = 4096) -> None:
    """A binary PCD as PCL's ``PCDWriter::writeBinary`` leaves it: the file stretched to one page plus the
    records (``lseek(getpagesize() + data_size - 1)``), so zero bytes follow the records."""
    header = _OUSTER_HEADER.format(w=width, h=height, n=width * height).encode("ascii")
    data = rec.tobytes()
    path.write_bytes(header + data + b"\0" * (page - len(header)))


@pytest.mark.parametrize("page", [4096, 16384, 65536])
def test_pcl_binary_pcd_with_page_padding_reads_every_record_and_field(tmp_path: Path, page: int) -> None:
    rec, no_return = _ouster_records(64, 16, seed=1)
    path = tmp_path / "os1.pcd"
    _pcl_binary_pcd(path, rec, 64, 16, page=page)
    assert path.stat().st_size == page + rec.nbytes
    scan = read_scan(path)
    keep = ~no_return
    assert scan.metadata["points_read"] == rec.shape[0]
    assert scan.metadata["dropped_zero_range"] == int(no_return.sum())
    np.testing.assert_array_equal(scan.metadata["kept_rows"], np.flatnonzero(keep))
    np.testing.assert_array_equal(scan.points, np.stack([rec[a][keep] for a in "xyz"], axis=1))
    for name in ("intensity", "t", "reflectivity", "ring", "ambient", "range"):
        np.testing.assert_array_equal(scan.features[name], rec[name][keep])
        assert scan.features[name].dtype == rec.dtype[name].newbyteorder("=")


def test_pcd_binary_body_with_other_bytes_after_the_records_is_refused_naming_the_header_fields(
    tmp_path: Path,
) -> None:
    rec, _ = _ouster_records(8, 4, seed=2)
    header = _OUSTER_HEADER.format(w=8, h=4, n=32).encode("ascii")
    path = tmp_path / "junk.pcd"
    path.write_bytes(header + rec.tobytes() + b"\0\0\1\0")  # not zero padding: a header that lies
    with pytest.raises(InputFileError, match=r"expected POINTS 32 x 30 = 960; the 4 bytes after") as err:
        read_scan(path)
    assert str(err.value).startswith(str(path)) and "SIZE, COUNT or POINTS" in str(err.value)
    path.write_bytes(header + rec.tobytes() + b"\0" * 65_536)  # longer than any page: not padding
    with pytest.raises(InputFileError, match="not the zero padding"):
        read_scan(path)
    path.write_bytes(header + rec.tobytes()[:-1])  # one byte short: still a truncated file
    with pytest.raises(InputFileError, match="truncated file"):
        read_scan(path)


def test_cli_segments_a_pcl_padded_pcd_with_one_label_per_file_row(
    tmp_path: Path, tiny_checkpoint, one_torch_thread, capsys: pytest.CaptureFixture[str]
) -> None:
    rec, no_return = _ouster_records(32, 8, seed=3)
    scan = tmp_path / "os1.pcd"
    _pcl_binary_pcd(scan, rec, 32, 8)
    out = tmp_path / "out"
    argv = ["segment", str(scan), "--model", str(tiny_checkpoint()), "--out", str(out), "--threads", "1"]
    assert main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    labels = np.fromfile(out / "os1.label", dtype="<u4")
    assert labels.shape == (rec.shape[0],)
    assert (labels[no_return] == 0).all() and (labels[~no_return] > 0).all()


def _far_cloud(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points `[n, 3]` float64 around a sensor at :data:`_SENSOR` (UTM-like), and the same relative to it."""
    rel = np.random.default_rng(seed).normal(0.0, 20.0, (n, 3))
    return rel + _SENSOR, rel


_SENSOR = np.array([512_345.678, 5_012_345.678, 300.25])


@pytest.mark.parametrize("suffix", [".npy", ".npz"])
def test_big_endian_float64_clouds_keep_double_precision(tmp_path: Path, suffix: str) -> None:
    stored, rel = _far_cloud(500, seed=4)
    path = tmp_path / f"utm{suffix}"
    if suffix == ".npy":
        np.save(path, stored.astype(">f8"))
    else:
        np.savez(path, points=stored.astype(">f8"), intensity=np.ones(500, ">f4"))
    scan = read_scan(path)
    assert scan.metadata.get("origin") is not None  # shifted like a native double cloud, not cast first
    frame = to_sensor_frame(scan, _SENSOR.tolist())
    assert np.abs(frame.points - rel).max() < 1e-3


def test_big_endian_ply_double_feature_stays_float64_in_native_byte_order(tmp_path: Path) -> None:
    from plyfile import PlyData, PlyElement

    stored, rel = _far_cloud(300, seed=5)
    vertex = np.zeros(
        300, dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("gps_time", ">f8"), ("ring", ">u2")]
    )
    for i, axis in enumerate("xyz"):
        vertex[axis] = stored[:, i]
    vertex["gps_time"] = 1.7e9 + np.arange(300) * 1e-5  # 10 us apart: float32 keeps 128 s here
    vertex["ring"] = np.arange(300) % 32
    path = tmp_path / "be.ply"
    PlyData([PlyElement.describe(vertex, "vertex")], byte_order=">").write(str(path))
    scan = read_scan(path)
    assert scan.features["gps_time"].dtype == np.float64
    np.testing.assert_array_equal(scan.features["gps_time"], vertex["gps_time"])
    assert scan.features["ring"].dtype == np.dtype("=u2")
    np.testing.assert_array_equal(scan.features["ring"], vertex["ring"])
    assert np.abs(to_sensor_frame(scan, _SENSOR.tolist()).points - rel).max() < 1e-3
