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
        "068a9cfcfe0423d103d07cf86f782df5ee1a9c5cb6adafc5824757b5ae752b26",
        "f1116232cd1c7e0700889e58d1973b66a6757decb604b4527155a3101007e508",
        "b3db4ce6fadfa743348b4562832944aabeb9b38942dd77dff87d30d8b4235074",
    ),
    "urban-vlp16": (
        "3c6ec4e30ee5a0d1a798f07a78729a7d7f706bdc445023c11fba9111977d279d",
        "34db1564e572b214de5110afc5170c239e36a4760e5e927f6957e386aede94ad",
        "b6da1cc8050038f4c42b82fd8408aeefeed9639289630ad3492c872376222718",
    ),
    "urban-os1_64": (
        "699c57e8d4d809762ebb65dbb84d759e0b8c455da72b299dbb61d26339993927",
        "c871fd2bb3480f25703e0de5d3f69b556330aa0b26b2c5349cec0275fb19cee5",
        "1eb33411a60fe32542d8c02e87dce1f95c7ec1061ce106585eff501cdadb789a",
    ),
    "offroad-os1_64": (
        "ab51933cb27829859086b07de331801a4ee0cca7ea281f3eef47960ffa222a76",
        "3a7a8df19870389e48eb1560d592f105fc8787a6456ac11f727508bbd697ff63",
        "9ddd1769fc905ac7621baac8ac73e024276f28e5a7f0a14984d6b6f24ac55751",
    ),
    "offroad-hdl64e": (
        "150ecc6b2125b7e4363ae5e76b8e5eaea1f8f1de127a4af12bb44436037364d4",
        "8a426f90458e1011b39ef5c11c21c87d3dcb31872fb3d5a04eb9e85ba381bc19",
        "1a3b417056b8f93ed36c8097235899c37cce7e9cc7a3003dc9c2164b5e1b3f90",
    ),
    "urban-hdl64e-tilted": (
        "213409e8be0159a231083010b812f216e04b3342ec4ee7e301aece17973f554a",
        "06086a62480abf691c2f5cad03b15b14e553f407bd26a3616d61a09e3afbfc16",
        "3bd592aa341b1681fc66234117af278e17a0ff9f4e651fa6eb69df28ffa51f54",
    ),
    "offroad-vlp16-pitched": (
        "617b3997e3835b9cde3b69cc287dd9ea671f4515bf50463702031e1357cb6fd0",
        "e03c26f7501ac55280b981a055683df08d652afc88430df40391f65b8048a47c",
        "a3a73ff42fa4a7aa0883eec5de1b4f1b966213114ba867e92aed150539c60038",
    ),
    "urban-vlp16-moving": (
        "ef2a66317c68465dd525d7b17d41eaa72780bb44b00683b060203dc1766fd180",
        "6ce94c9482701b8b4046ff0b53d0133201722ea4faaf58602fdae9d9ad0e5b82",
        "23aa3e2fe4ba8c7a79388e13ea3dd87e1a8d1abb41e02f19f68a7a7c6ad7bb67",
    ),
    "urban-vlp16-moving-compensated": (
        "3d85271fea636a540c53a238d1fa8cc8d4fabf8903d85068e0f94eb08cc9f6bc",
        "6ce94c9482701b8b4046ff0b53d0133201722ea4faaf58602fdae9d9ad0e5b82",
        "23aa3e2fe4ba8c7a79388e13ea3dd87e1a8d1abb41e02f19f68a7a7c6ad7bb67",
    ),
    "offroad-os1_64-moving-pitched": (
        "4895bedcd65f39a4cf42865e2c9eb256eb6e04a007593a84d31caaa6d94b943e",
        "78d10858928a8326ad38906f5b254612402a3fcad0089ff2de63d7db585d8f3b",
        "c0359c73f097aeb38241e0ba33a333426ed854504304b92da2776e2214d64627",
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
    "urban-two-sensors": "237d4fcde87a75176f0e4124800cc15ebb8a976443c6e5f6d171e3053a1848bd",
    "offroad-cli-pose": "12809c41354ba5e8ae0db4ec7a281fa56d314dd04fe80f3765ec47baf53643e9",
    "urban-random-sensor-mount": "414665273004e219d0ef2abd94d470cf0a3996fda1af46f45ba55de5cd049600",
    "offroad-random-rig": "4712e26297806871a15feb4510ee3e14c6eeb69c21e705753644d1a2a5ddcd68",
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
