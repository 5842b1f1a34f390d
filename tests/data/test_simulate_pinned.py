"""The simulator's output is pinned: a seed gives the same scenes, scans and dataset bytes forever.

The SHA-256 digests below were last changed on purpose when people got articulated bodies (legs, arms,
torso, head) and the streets more of them, nearer the sensor; before that when the HDL-64E profile got
irregular per-laser elevations and the scenes got porous foliage, parked-car rows, front gardens and the
offroad meadows. A refactor must keep every one of them: the scenes a seed gives are part of the project's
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
    ("urban", 0): "7adf73615e69e0f04d935e29c201ff3fb6d3daf7fa44d61cab7f1a3b2566299b",
    ("urban", 1): "af9d7b68b9a34d7dd4ac970b4efb4fc6ae056158a3fbfa80e518638734e6fc9a",
    ("urban", 2): "7075f26753ae9f6c7be636f7e8de12729bc96c270a0b6d15e95f8cb42129ec94",
    ("urban", 3): "775ef1ba818d5c605936ecb7e6b457fd36a7d9f5867f689569fb05dda0db8e5d",
    ("urban", (7, 0)): "c9a0e4ec2590978d118ba37c894043609518ed433c2b9591f077245fee4743c0",
    ("urban", (7, 1)): "b49d0a81b450e88ecde08e8bd0dd44c1a93414e961ff29756ee4ef50bc569b5c",
    ("offroad", 0): "f758139afa72e75912ceabaa3f87408b1a11ac1f08654349d36eb8cd644cc8a6",
    ("offroad", 1): "edcf9640a9d63ebee96ed88ab42a2a8cb2e0d79fd50b46f1451cc72b4c730138",
    ("offroad", 2): "db492ef8122504812c05e623aae847550506f22fe7f8cbcd0b2f3b9ed0b69106",
    ("offroad", (5, 0)): "211636aa5977a80f7b3904ba24d5a95bfe5c8ccd1ba4efe3f45ff9b4269910e1",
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
        "eb45375163a853f673b102ced5fcbc4f2f4311277c4c55a568c6c352b01ce48a",
        "2e97bb9a01e97728802f33e51f321a8e8d70a28f07f11f4d09d6904678fd8cc1",
        "00d1f1d6c392c7301d4e6137a1f0e8d5330c292442834a822998b162433441db",
    ),
    "urban-vlp16": (
        "9370ee524946577814478341a7d8a847e62593c3fb02e0af3e92b025245e86f9",
        "eb2906e0d15daa8406f17336c78b55ddabe9dea61c49c9080252d32356338ff1",
        "38193e7c8532c36f58579f5d4ba4c621783fd9977dfd27c0b25c78c776e3461c",
    ),
    "urban-os1_64": (
        "7e0696671b107944a1a89ffd7c625136ca59e84ff57f0624ed337c2929cf4eec",
        "ef1433aa32d904c274a532b5e48790cf8ea95394dd0d1ceb459c03546cd1e0a6",
        "370127437e3e279e71b53a6053bf36981b399b2d692d986ee03f19e3e152260c",
    ),
    "offroad-os1_64": (
        "b006f7e1163a083ba045832402ae2a9731a738bac911e4edb3dcc03d1a4e19a2",
        "d6d8990c2f1040e4e183c6095447d58394e9cb5c3f9956579a5fc0396fef0025",
        "0c2cf8638c5e6e4e693819440bb9e6015f89bacf4fc8adb296af19b8b2ba921d",
    ),
    "offroad-hdl64e": (
        "ac892a450a45fdb0f68506a75400ae29bc5190a2029a073667d7e34270bf07d0",
        "c5a0d89bf0d19e90ecfb08be1a627dd826041a1bc8ba4859895bd52e5dfc849c",
        "b1eaa10897da31077c6234f0d624758ae2384cadb45274775fff2f5ab180c4a0",
    ),
    "urban-hdl64e-tilted": (
        "466c30f7a04926fde587b88ba301b190bb1c562a751521afab4202ff9e122370",
        "d8daba367299c626f09d212a924cf02f38ddef26ca4ae44cd4a341505956763c",
        "27f2dbc8d05f6a630f8678b1560fd4e35dc68a6a337dc7dce5592b2f25abe8c9",
    ),
    "offroad-vlp16-pitched": (
        "cf01119986063d31211c2615bea3ab5355df3568245dd30ed16f1a78b376fd42",
        "3d9bc019e4a2e4175a3917b5771a7a400bd12a6949255938771e3a5b9a75f471",
        "1fcd0accfc4d982e7a78c847e03db6c0a459d8efe93defc2e397e31d0afffb6d",
    ),
    "urban-vlp16-moving": (
        "5fe8c70adaf3e7421ba0d5de149af1f6c462d65322ee855dcadcaa82aec514df",
        "0d9ea4a5b586cc72d76821e2afe0961bf44f6a625d94afed4ef5e32607a9b08b",
        "7fdd2b980fd8ee8d860e783f675b5663954cff8f986b40f2a2f5b621d9023b11",
    ),
    "urban-vlp16-moving-compensated": (
        "2662e77530684e27e5837d89b614867d9afb8230d53aacc5151fe809541ef989",
        "0d9ea4a5b586cc72d76821e2afe0961bf44f6a625d94afed4ef5e32607a9b08b",
        "7fdd2b980fd8ee8d860e783f675b5663954cff8f986b40f2a2f5b621d9023b11",
    ),
    "offroad-os1_64-moving-pitched": (
        "7443a10d2202e6b4b6be4555acd97d10bc69c9633ec142f30545d46e4b791a56",
        "7356734844b6cbf6d3271bf17f7152d8854134e20a7bb46bf9a34813eda8e851",
        "912b130ccdba733a62c491a29d3eaf3c538e32b99e812c8142325db1daf0d510",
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
    "urban-two-sensors": "8e7a097c83a1fbd3a68fbb7ba3b88b6947e94f6acb77f1f3e5f9d429bc22d9b6",
    "offroad-cli-pose": "8fb9d70eaffd606dc0816b4fb0f365f244ed0f93645415f33a21c9bd209383c4",
    "urban-random-sensor-mount": "1affa6a1502a82ee9615d3aca091b4b2bbc6416e963108528c3234db76690363",
    "offroad-random-rig": "2f47c8ca73c17fb03a97f6d7fc1afd3397130e70f8afc674eef75cbfc4cc7491",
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
