"""Simulated datasets on disk: SemanticKITTI layout, byte round trip, determinism, resume, CLI."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from sphnet.cli import main
from sphnet.data.formats import read_scan
from sphnet.data.sensors import Mount, read_sensor_yaml
from sphnet.data.simulate import generate_scene, scan_scene, sensor_seed, write_dataset
from sphnet.errors import ConfigError


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_dataset_layout_and_sensor_yaml(tmp_path):
    seqs = write_dataset(
        tmp_path,
        ["vlp16", "hdl32e"],
        scans=2,
        seed=3,
        progress=False,
        mounts=[None, Mount(z=1.9, pitch=-4.0)],
    )
    assert [s.name for s in seqs] == ["00", "01"]
    for seq in seqs:
        assert sorted(p.name for p in (seq / "velodyne").iterdir()) == ["000000.bin", "000001.bin"]
        assert sorted(p.name for p in (seq / "labels").iterdir()) == ["000000.label", "000001.label"]
    text = (seqs[1] / "sensor.yaml").read_text()
    assert text.splitlines() == [
        "sensor: hdl32e      # profile name",
        "scene: urban",
        "seed: 3",
        "mount: {x: 0.0, y: 0.0, z: 1.9, roll_deg: 0.0, pitch_deg: -4.0, yaw_deg: 0.0}",
        "frame: sensor       # points in the .bin files are in the sensor frame",
    ]
    assert yaml.safe_load(text)["mount"]["pitch_deg"] == -4.0
    meta = read_sensor_yaml(seqs[1])
    assert meta["sensor"] == "hdl32e" and Mount.from_dict(meta["mount"]) == Mount(z=1.9, pitch=-4.0)


def test_written_scans_round_trip_through_the_kitti_byte_format(tmp_path):
    (seq,) = write_dataset(tmp_path, "hdl64e", scene="offroad", scans=1, seed=5, progress=False)
    expected = scan_scene(generate_scene("offroad", (5, 0)), "hdl64e", rng=sensor_seed((5, 0), "hdl64e"))
    rec = np.fromfile(seq / "velodyne" / "000000.bin", dtype="<f4").reshape(-1, 4)
    lab = np.fromfile(seq / "labels" / "000000.label", dtype="<u4")
    assert rec.shape == (len(expected), 4) and lab.shape == (len(expected),)
    assert rec[:, :3].tobytes() == expected.points.tobytes()
    assert rec[:, 3].tobytes() == expected.intensity.tobytes()
    assert np.array_equal(lab & 0xFFFF, expected.semantic)
    assert np.array_equal(lab >> 16, expected.instance)
    scan = read_scan(seq / "velodyne" / "000000.bin")  # the formats reader finds the labels
    assert np.array_equal(scan.labels, expected.semantic.astype(np.int64))
    assert len(scan) == len(expected)


def test_same_seed_gives_identical_bytes_on_disk(tmp_path):
    write_dataset(tmp_path / "a", ["vlp16"], scans=2, seed=9, progress=False)
    write_dataset(tmp_path / "b", ["vlp16"], scans=2, seed=9, progress=False)
    write_dataset(tmp_path / "c", ["vlp16"], scans=2, seed=10, progress=False)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
    assert _digest(tmp_path / "a") != _digest(tmp_path / "c")


def test_sequences_of_different_sensors_show_the_same_scenes(tmp_path):
    alone = write_dataset(tmp_path / "a", ["hdl32e"], scans=1, seed=2, progress=False)[0]
    pair = write_dataset(tmp_path / "b", ["vlp16", "hdl32e"], scans=1, seed=2, progress=False)[1]
    assert (alone / "velodyne/000000.bin").read_bytes() == (pair / "velodyne/000000.bin").read_bytes()


def test_interrupted_run_resumes_and_skips_complete_scans(tmp_path):
    (seq,) = write_dataset(tmp_path, "vlp16", scans=3, seed=1, progress=False)
    before = _digest(tmp_path)
    (seq / "labels" / "000001.label").unlink()  # scan 1 half written
    kept = (seq / "velodyne" / "000002.bin").stat().st_mtime_ns
    write_dataset(tmp_path, "vlp16", scans=3, seed=1, progress=False)
    assert _digest(tmp_path) == before
    assert (seq / "velodyne" / "000002.bin").stat().st_mtime_ns == kept


def test_resuming_with_other_settings_is_refused(tmp_path):
    write_dataset(tmp_path, "vlp16", scans=1, seed=1, progress=False)
    with pytest.raises(ConfigError, match="seed: 1"):
        write_dataset(tmp_path, "vlp16", scans=1, seed=2, progress=False)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scans": 0}, "scans"),
        ({"seed": -1}, "seed"),
        ({"scene": "moon"}, "unknown scene"),
        ({"sensors": ["vlp61"]}, "did you mean 'vlp16'"),
        ({"mounts": [None, None]}, "one mount per sensor"),
    ],
)
def test_bad_arguments_raise_config_error(tmp_path, kwargs, match):
    args = {"sensors": ["vlp16"], "scans": 1, "seed": 0, "progress": False, **kwargs}
    with pytest.raises(ConfigError, match=match):
        write_dataset(tmp_path, **args)


def test_cli_simulate_writes_one_sequence_per_sensor(tmp_path, capsys):
    rc = main(
        [
            "simulate",
            "--sensor",
            "vlp16,hdl32e",
            "--sensor",
            "pandora40",
            "--scans",
            "1",
            "--seed",
            "4",
            "--pitch-deg",
            "3",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out.split()
    assert [Path(p).name for p in out] == ["00", "01", "02"]
    assert Mount.from_dict(read_sensor_yaml(tmp_path / "sequences" / "02")["mount"]).pitch == 3.0
    assert (tmp_path / "sequences" / "02" / "velodyne" / "000000.bin").stat().st_size > 0


def test_cli_simulate_prints_one_line_for_bad_input(tmp_path, capsys):
    assert main(["simulate", "--sensor", "hdl46e", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'hdl64e'" in err
    assert main(["simulate", "--sensor", "vlp16", "--scans", "-3", "--out", str(tmp_path), "--quiet"]) == 2
    assert "scans must be a positive integer" in capsys.readouterr().err
