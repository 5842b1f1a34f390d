"""The simulator's output is pinned: a seed gives the same scenes, scans and dataset bytes forever.

The SHA-256 digests below were last changed on purpose when the HDL-64E profile got irregular per-laser
elevations and the scenes got porous foliage, parked-car rows, front gardens and the offroad meadows
(before that: when the scene code was restructured, which kept every digest). A refactor must keep every
one of them: the scenes a seed gives are part of the project's
reproducibility (published datasets and the bundled model's demo scans are made from them). A change
that is *meant* to alter the output (a new scene step, another random draw) updates these literals in
the same commit and says so.

Scene digests are taken over the public, representation-independent view of a scene (bounding boxes,
per-primitive label / instance / reflectivity, ground plane and ground labels on a grid), so they do
not depend on how the primitives are stored.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from sphnet.data.sensors import Mount, load_sensor
from sphnet.data.simulate import (
    RANDOM_SENSOR,
    MountRanges,
    Randomization,
    SensorRanges,
    SimulationOptions,
    generate_scene,
    scan_scene,
    write_dataset,
)
from sphnet.data.simulate.writer import simulate_dataset


def _sha(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def scene_digest(kind: str, seed: int | tuple[int, ...]) -> str:
    """SHA-256 of a scene's primitives and ground labels (independent of the storage layout)."""
    scene = generate_scene(kind, seed)
    center, half, yaw = scene.bounding_boxes()
    n_box, n_cyl = len(scene.primitives["box"]), len(scene.primitives["cylinder"])
    counts = np.array([n_box, n_cyl, scene.n_primitives], dtype=np.int64)
    gx, gy = np.meshgrid(np.linspace(-120.0, 120.0, 241), np.linspace(-120.0, 120.0, 241))
    g_label, g_refl = scene.ground_labels(gx.ravel(), gy.ravel())
    ground = np.array([*scene.ground, scene.ground_label, scene.ground_reflectivity], dtype=np.float64)
    return _sha(
        counts,
        center.astype(np.float64),
        half.astype(np.float64),
        yaw.astype(np.float64),
        scene.label.astype(np.int32),
        scene.instance.astype(np.int32),
        scene.reflectivity.astype(np.float64),
        ground,
        g_label.astype(np.int32),
        g_refl.astype(np.float64),
    )


SCENES: dict[tuple[str, int | tuple[int, ...]], str] = {
    ("urban", 0): "d990ae742f8d1a635767abd65e177578cb1597431c7ea5d1391ad5e47385b735",
    ("urban", 1): "b9a167e66c968e75e497487a2ad2bd11f57d6ade77ea5c13575f15a0140d35d9",
    ("urban", 2): "cc88351b9df70fcf7fa6908be6f0d061780419f8980b8b2a23a1404205fb3043",
    ("urban", 3): "5330a098987cc546ac6e21bbe9ff187d5a44ab96d7a066befc538d92909dc7e8",
    ("urban", (7, 0)): "bf87328c113e702e85a7ac7f496351b621f716be1c6e82cec6b2daa53ae33751",
    ("urban", (7, 1)): "86ed44a23058829e59a0fe431a14eb24efc0d86197b827b214b6464768fc963d",
    ("offroad", 0): "f91f9c18976902731fe037bdbc584b788775bc10214653c5fc1fafc3036390ae",
    ("offroad", 1): "44c06a400dec130052ea30c83b78e0cc25150f55ad9b1f640c50779969bc4ce4",
    ("offroad", 2): "a0300dce12a9774204d3efb6b713abe03ba36d478bf21f06061e4ad2edb063fb",
    ("offroad", (5, 0)): "63dc21d35a57fe6d081d4f472d300e3943742b6342e73f62175d4beddac90d57",
}


@pytest.mark.parametrize(("kind", "seed"), list(SCENES))
def test_scene_digest_is_pinned(kind, seed):
    assert scene_digest(kind, seed) == SCENES[(kind, seed)]


# (scene kind, seed, sensor, mount overrides, ego velocity m/s, compensate ego motion)
SCAN_CASES: dict[str, tuple[str, int, str, dict[str, float], tuple[float, float, float], bool]] = {
    "urban-hdl64e": ("urban", 0, "hdl64e", {}, (0.0, 0.0, 0.0), False),
    "urban-vlp16": ("urban", 1, "vlp16", {}, (0.0, 0.0, 0.0), False),
    "urban-os1_64": ("urban", 2, "os1_64", {}, (0.0, 0.0, 0.0), False),
    "offroad-os1_64": ("offroad", 2, "os1_64", {}, (0.0, 0.0, 0.0), False),
    "offroad-hdl64e": ("offroad", 3, "hdl64e", {}, (0.0, 0.0, 0.0), False),
    "urban-hdl64e-tilted": (
        "urban",
        3,
        "hdl64e",
        {"x": 0.4, "pitch": 8.0, "roll": -3.0, "yaw": 15.0},
        (0.0, 0.0, 0.0),
        False,
    ),
    "offroad-vlp16-pitched": ("offroad", 4, "vlp16", {"z": 1.2, "pitch": -6.0}, (0.0, 0.0, 0.0), False),
    "urban-vlp16-moving": ("urban", 5, "vlp16", {}, (12.0, 0.5, 0.0), False),
    "urban-vlp16-moving-compensated": ("urban", 5, "vlp16", {}, (12.0, 0.5, 0.0), True),
    "offroad-os1_64-moving-pitched": ("offroad", 6, "os1_64", {"pitch": 5.0}, (6.0, 0.0, 0.1), False),
}

# case: (points, intensity, labels = semantic | instance << 16) digests
SCANS: dict[str, tuple[str, str, str]] = {
    "urban-hdl64e": (
        "feb6a3265e8698ca3c34c44079a0702305453ea7a98a3298a54ee08f218c10b0",
        "e60666d7785309c20c79d0b99aaf242d6d08e1b4ac8c6fd056da4900cd373775",
        "83a673ed71ae858fbe288427a34b530c963e532e1d3bb830eb2654f7093a92ab",
    ),
    "urban-vlp16": (
        "86860ebe56521ef1a84c5f199e6576de9dc00c2c3f904504aba21d4d60d04d27",
        "02c58280400b2653a9695c1fa90b638a59e0a1076cf50d74c980628aeb95f62e",
        "df67976fea2390f7835daf849418b4b05067ab38e70972758b685c51bbedddcf",
    ),
    "urban-os1_64": (
        "084bac5f938e7ba0d482a7f75ee39e9624a55ff3a5573cfaac2bab6ba1e3e805",
        "39fa387e8901cd3b63c49845ac401c17fe2fa0db508a14828345e3af15052165",
        "c4e69819120a9fca15339c71e0ede71f1e068bb2d04584f38d73562a43728879",
    ),
    "offroad-os1_64": (
        "103b447d3c811db8ed86e81e501fd79791db637e662c42f4e284c09d4fb8f854",
        "e12c90052f9cb935740c1b3ffea7ed9a8ec3edcfaddf8a255c803bbbc2dd1eeb",
        "7970a9665cd3c22ad21c7e6330645b428fa5a67b3dc4ea61e3e59caa5cd55b75",
    ),
    "offroad-hdl64e": (
        "afc645edbd1275b77e83ee2be08b14b53b0b5eb3d496f48c7cbfeb958944cac0",
        "77a9d264f549e404a2a4ccfd42e113c86937a17b8e6a1c419ac15a691c2b336f",
        "5518bd4753db49f1e354caf2fe75ebf2b62743eaaaed2a6281c218848ba746ed",
    ),
    "urban-hdl64e-tilted": (
        "455b36213c8fa75f9d1deda3dea0df7bb83dbf1191395668177a739b9e448d13",
        "c8e31df6f4aaa9bb0104fc0d64fec1d29d826b862b362f4831af625ebb0f8cdf",
        "a51adfa508fa80d4b3ab0b65bdbc655ba66b34d910fb9b096a709da4caf073de",
    ),
    "offroad-vlp16-pitched": (
        "c736d5502592741df50dc25ac108a59348a80f80ffaf37e99ee2a90b5dc3cdeb",
        "5c0b334c78becce37f6721c385a3de581a6a1ac4da102657324e5187223cacb4",
        "1a1af504762c95965ba0957079fb0836ef32bec8dbda9d16ecff29adddd0ef74",
    ),
    "urban-vlp16-moving": (
        "ca3694be5445348e5366cc5c1d17f4cd76706b171e26059d06a9b01e882d4607",
        "27255d30c8203c4fbd91e5ac5853427cf65b6a7ffa64fe763dd42585807eb5d0",
        "4286ab19f512105f8de480f89d3163485d5d41055a438702ae07ccde195b1c79",
    ),
    "urban-vlp16-moving-compensated": (
        "5438631f3013c136eadbbc37f033e0c8a4d127421949b468eece2b6ea574ca02",
        "27255d30c8203c4fbd91e5ac5853427cf65b6a7ffa64fe763dd42585807eb5d0",
        "4286ab19f512105f8de480f89d3163485d5d41055a438702ae07ccde195b1c79",
    ),
    "offroad-os1_64-moving-pitched": (
        "666c03179a8c1b47e51c3a3bc8c44ad830db0795842d4a9023097261af69cf1d",
        "faf193bbe239bdf4e187ee5dd0a8a041296dd88c187ccefd2a626f9edcb4f774",
        "07de2e6cba5d33861ad8d37977ff4520562e2b86ed8967b0ad0616ecbbd785f8",
    ),
}


def scan_digests(name: str) -> tuple[str, str, str]:
    kind, seed, sensor, pose, velocity, compensate = SCAN_CASES[name]
    profile = load_sensor(sensor)
    options = SimulationOptions(ego_velocity=velocity, compensate_ego_motion=compensate)
    scan = scan_scene(generate_scene(kind, seed), profile, Mount.for_sensor(profile, **pose), options)
    labels = scan.semantic.astype(np.uint32) | (scan.instance.astype(np.uint32) << 16)
    return _sha(scan.points), _sha(scan.intensity), _sha(labels)


@pytest.mark.parametrize("name", list(SCAN_CASES))
def test_scan_digests_are_pinned(name):
    points, intensity, labels = scan_digests(name)
    want = SCANS[name]
    assert points == want[0], f"{name}: points changed"
    assert intensity == want[1], f"{name}: intensity changed"
    assert labels == want[2], f"{name}: labels changed"


def dataset_digest(root: Path) -> str:
    """SHA-256 over every file under ``root``: relative path and bytes, in sorted path order."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode() + b"\0")
            h.update(p.read_bytes())
    return h.hexdigest()


DATASETS: dict[str, str] = {
    "urban-two-sensors": "99298431a6b8094cd60e5fa9d99345bc6a7a53ae9953fd3716fba61741586278",
    "offroad-cli-pose": "23381a939e0eb0cef8161dc638018cec122af0b3543b13e5ba65d40ef8aaf8ef",
    "urban-random-sensor-mount": "3647c9603fe5cf4ecd13aabb49acecf7460437fa0c1e74576f127d81acb50e4b",
    "offroad-random-rig": "2702b4187bb32d59305167d442646b5bb94d2ce56e72e17c6fe6c8cd06b1117d",
}


def test_write_dataset_bytes_are_pinned(tmp_path):
    write_dataset(
        tmp_path / "a",
        ["hdl64e", "vlp16"],
        scene="urban",
        scans=2,
        seed=3,
        mounts=[None, Mount(z=1.9, pitch=-4.0)],
        progress=False,
    )
    assert dataset_digest(tmp_path / "a") == DATASETS["urban-two-sensors"]
    # the `sphnet simulate` path: one pose for every sensor and a forward ego speed
    simulate_dataset(
        tmp_path / "b",
        ["os1_64"],
        scene="offroad",
        scans=2,
        seed=4,
        pitch_deg=6.0,
        ego_speed=9.0,
        progress=False,
    )
    assert dataset_digest(tmp_path / "b") == DATASETS["offroad-cli-pose"]


def test_randomised_and_rig_dataset_bytes_are_pinned(tmp_path):
    """Random sensors on random mounts, and a rig of a random and a named sensor on random mounts
    (small ranges keep it fast): the draws, the scans and the per-scan records are pinned too."""
    draws = Randomization(
        sensor=SensorRanges(beams=(8, 24), columns=(128, 360)), mount=MountRanges(max_xy_m=1.0)
    )
    write_dataset(tmp_path / "a", [RANDOM_SENSOR], scans=2, seed=6, randomize=draws, progress=False)
    assert dataset_digest(tmp_path / "a") == DATASETS["urban-random-sensor-mount"]
    write_dataset(
        tmp_path / "b",
        [RANDOM_SENSOR, "vlp16"],
        scene="offroad",
        scans=2,
        seed=7,
        randomize=draws,
        rig=True,
        progress=False,
    )
    assert dataset_digest(tmp_path / "b") == DATASETS["offroad-random-rig"]
