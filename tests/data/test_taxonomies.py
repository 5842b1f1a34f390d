"""Taxonomies as data: the shipped ones against their official definitions, user YAML taxonomies and maps,
maps into the wrong taxonomy, the semantic-kitti-api config, and the checkpoint's taxonomy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sphnet.checkpoint import load_checkpoint, model_from_checkpoint, taxonomy_from_checkpoint
from sphnet.data.datasets import open_dataset
from sphnet.data.taxonomy import (
    CLASS_NAMES,
    SPHNET5,
    available_label_maps,
    available_taxonomies,
    dataset_raw_ids,
    load_label_map,
    load_taxonomy,
    semantic_kitti_api_config,
    unmapped_raw_ids,
)
from sphnet.errors import CheckpointError, LabelMapError

# semantic-kitti-api, config/semantic-kitti.yaml: learning_map, learning_map_inv and the BGR color_map of
# the raw ids that learning_map_inv names (written out here as the independent reference)
API_LEARNING_MAP = {
    0: 0, 1: 0, 10: 1, 11: 2, 13: 5, 15: 3, 16: 5, 18: 4, 20: 5, 30: 6, 31: 7, 32: 8, 40: 9, 44: 10,
    48: 11, 49: 12, 50: 13, 51: 14, 52: 0, 60: 9, 70: 15, 71: 16, 72: 17, 80: 18, 81: 19, 99: 0,
    252: 1, 253: 7, 254: 6, 255: 8, 256: 5, 257: 5, 258: 4, 259: 5,
}  # fmt: skip
API_LEARNING_MAP_INV = {
    0: 0, 1: 10, 2: 11, 3: 15, 4: 18, 5: 20, 6: 30, 7: 31, 8: 32, 9: 40, 10: 44, 11: 48, 12: 49,
    13: 50, 14: 51, 15: 70, 16: 71, 17: 72, 18: 80, 19: 81,
}  # fmt: skip
API_BGR = {
    0: [0, 0, 0], 10: [245, 150, 100], 11: [245, 230, 100], 15: [150, 60, 30], 18: [180, 30, 80],
    20: [255, 0, 0], 30: [30, 30, 255], 31: [200, 40, 255], 32: [90, 30, 150], 40: [255, 0, 255],
    44: [255, 150, 255], 48: [75, 0, 75], 49: [75, 0, 175], 50: [0, 200, 255], 51: [50, 120, 255],
    70: [0, 175, 0], 71: [0, 60, 135], 72: [80, 240, 150], 80: [150, 240, 255], 81: [0, 0, 255],
}  # fmt: skip
API_NAMES = (
    "unlabeled car bicycle motorcycle truck other-vehicle person bicyclist motorcyclist road parking "
    "sidewalk other-ground building fence vegetation trunk terrain pole traffic-sign"
).split()
# nuscenes-devkit, LidarsegClassMapper: the 32 general classes (category index) -> the challenge's 16
NUSCENES_COARSE = (
    "ignore barrier bicycle bus car construction_vehicle motorcycle pedestrian traffic_cone trailer truck "
    "driveable_surface other_flat sidewalk terrain manmade vegetation"
).split()
NUSCENES_FINE_TO_COARSE = {
    "noise": "ignore", "animal": "ignore", "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian", "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.personal_mobility": "ignore", "human.pedestrian.police_officer": "pedestrian",
    "human.pedestrian.stroller": "ignore", "human.pedestrian.wheelchair": "ignore",
    "movable_object.barrier": "barrier", "movable_object.debris": "ignore",
    "movable_object.pushable_pullable": "ignore", "movable_object.trafficcone": "traffic_cone",
    "static_object.bicycle_rack": "ignore", "vehicle.bicycle": "bicycle", "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus", "vehicle.car": "car", "vehicle.construction": "construction_vehicle",
    "vehicle.emergency.ambulance": "ignore", "vehicle.emergency.police": "ignore",
    "vehicle.motorcycle": "motorcycle", "vehicle.trailer": "trailer", "vehicle.truck": "truck",
    "flat.driveable_surface": "driveable_surface", "flat.other": "other_flat", "flat.sidewalk": "sidewalk",
    "flat.terrain": "terrain", "static.manmade": "manmade", "static.other": "ignore",
    "static.vegetation": "vegetation", "vehicle.ego": "ignore",
}  # fmt: skip


def test_three_taxonomies_ship_and_sphnet5_is_the_papers_five_classes() -> None:
    assert available_taxonomies() == ["nuscenes16", "semantickitti19", "sphnet5"]
    assert load_taxonomy() is SPHNET5 and SPHNET5.class_names == CLASS_NAMES
    assert load_taxonomy("semantickitti19").num_classes == 20
    assert load_taxonomy("nuscenes16").num_classes == 17
    assert available_label_maps("semantickitti19") == ["semantickitti", "semanticusl"]
    assert available_label_maps("nuscenes16") == ["nuscenes"]


@pytest.mark.parametrize("dataset", ["semantickitti", "semanticusl", "simulated"])
def test_semantickitti19_is_the_official_learning_map_with_its_inverse_and_colours(dataset: str) -> None:
    kitti = load_label_map(dataset, "semantickitti19")
    taxonomy = kitti.taxonomy
    assert list(taxonomy.class_names) == API_NAMES
    assert dict(kitti.table) == API_LEARNING_MAP and kitti.default is None
    assert dict(enumerate(kitti.inverse().tolist())) == API_LEARNING_MAP_INV
    np.testing.assert_array_equal(kitti.map(kitti.inverse()), np.arange(20))  # map(inverse) = identity
    for cls, raw in API_LEARNING_MAP_INV.items():
        assert taxonomy.colors[cls].tolist() == API_BGR[raw][::-1], API_NAMES[cls]  # BGR in the api


def test_nuscenes16_is_the_devkits_challenge_mapping() -> None:
    nuscenes = load_label_map("nuscenes", "nuscenes16")
    assert list(nuscenes.taxonomy.class_names) == NUSCENES_COARSE
    by_index = nuscenes.raw_names
    assert len(by_index) == 32 and set(by_index.values()) == set(NUSCENES_FINE_TO_COARSE)
    for index, fine in by_index.items():
        assert nuscenes.taxonomy.class_names[nuscenes.table[index]] == NUSCENES_FINE_TO_COARSE[fine], fine
    assert nuscenes.taxonomy.class_id("traffic-cone") == nuscenes.taxonomy.class_id("traffic_cone") == 8


def test_a_users_taxonomy_and_map_work_by_path_and_a_map_into_another_taxonomy_is_refused(
    tmp_path: Path,
) -> None:
    (tmp_path / "three.yaml").write_text(
        "name: three\nclasses:\n  - {name: void, color: [0, 0, 0]}\n  - {name: thing, color: [255, 0, 0]}\n"
        "  - {name: stuff}\n"
    )
    (tmp_path / "map.yaml").write_text(
        "name: kitti-three\ntaxonomy: three.yaml\ndefault: void\n"
        "classes: {thing: [10, 30], stuff: [40, 70]}\n"
    )
    three = load_taxonomy(tmp_path / "three.yaml")
    assert three.class_names == ("void", "thing", "stuff") and three.colors.shape == (3, 3)
    mapping = load_label_map(tmp_path / "map.yaml")  # its taxonomy path is relative to the map's folder
    assert mapping.taxonomy == three
    np.testing.assert_array_equal(mapping.map(np.array([10, 40, 99])), [1, 2, 0])
    assert load_label_map(tmp_path / "map.yaml", three).taxonomy == three
    with pytest.raises(LabelMapError, match=r"for taxonomy 'three\.yaml'.*the run uses 'semantickitti19'"):
        load_label_map(tmp_path / "map.yaml", "semantickitti19")
    with pytest.raises(LabelMapError, match="for taxonomy 'sphnet5' \\(no taxonomy key\\)"):
        load_label_map(Path(__file__).parents[2] / "src/sphnet/data/label_maps/waymo.yaml", "nuscenes16")
    with pytest.raises(
        LabelMapError, match="no shipped label map of 'waymo' into taxonomy 'semantickitti19'"
    ):
        load_label_map("waymo", "semantickitti19")
    (tmp_path / "bad.yaml").write_text("name: bad\nclasses: [{name: a}, {name: A}]\n")
    with pytest.raises(LabelMapError, match="occurs twice"):
        load_taxonomy(tmp_path / "bad.yaml")


def test_unmapped_raw_ids_are_named_with_their_raw_class() -> None:
    assert dataset_raw_ids("semantickitti")[252] == "moving-car"
    kitti = load_label_map("semantickitti", "semantickitti19")
    assert unmapped_raw_ids(kitti, "semantickitti") == {}
    partial = type(kitti)(name="partial", table={0: 0, 10: 1}, taxonomy=kitti.taxonomy)
    missing = unmapped_raw_ids(partial, "semantickitti")
    assert missing[252] == "moving-car" and 10 not in missing and len(missing) == 32


def test_open_dataset_maps_labels_into_the_taxonomy_asked_for(simulated_dataset) -> None:
    root = simulated_dataset(["vlp16"], scans=1, seed=3)
    five = open_dataset("simulated", root)[0]
    nineteen = open_dataset("simulated", root, taxonomy="semantickitti19")[0]
    raw = nineteen.scan.labels
    np.testing.assert_array_equal(
        nineteen.labels, load_label_map("semantickitti", "semantickitti19").map(raw)
    )
    np.testing.assert_array_equal(five.labels, load_label_map("semantickitti").map(raw))
    assert nineteen.labels.max() > 5  # classes beyond the five ids occur
    with pytest.raises(LabelMapError, match="no shipped label map of 'semanticposs'"):
        open_dataset("semanticposs", root, taxonomy="semantickitti19")


def test_api_config_has_every_key_evaluate_semantics_reads() -> None:
    config = semantic_kitti_api_config(load_label_map("semantickitti", "semantickitti19"), ["08"])
    assert config["learning_map"] == API_LEARNING_MAP and config["learning_map_inv"] == API_LEARNING_MAP_INV
    assert config["learning_ignore"] == {c: c == 0 for c in range(20)}
    assert config["split"] == {"train": [8], "valid": [8], "test": [8]}
    assert config["labels"][81] == "traffic-sign" and config["color_map"][10] == API_BGR[10]
    five = semantic_kitti_api_config(load_label_map("semantickitti"), [0, 1])
    assert five["learning_map_inv"] == {0: 0, 1: 10, 2: 30, 3: 40, 4: 50, 5: 70}


def test_checkpoints_keep_the_taxonomy_and_old_five_class_files_load(tmp_path: Path, tiny_checkpoint) -> None:
    from sphnet.models import create_model
    from sphnet.weights import bundled_weights_path

    bundled = load_checkpoint(bundled_weights_path("sphnet_small_sim"))  # an old file: no colours
    assert (
        set(bundled["taxonomy"]) == {"name", "class_names"} and taxonomy_from_checkpoint(bundled) is SPHNET5
    )
    kitti19 = load_taxonomy("semantickitti19")
    path = tiny_checkpoint(
        tmp_path / "k.pt",
        model={"name": "sphnet_tiny", "kwargs": {"num_classes": 20}},
        state_dict=create_model("sphnet_tiny", num_classes=20).state_dict(),
        taxonomy=kitti19,
    )
    ckpt = load_checkpoint(path)
    assert ckpt["taxonomy"]["name"] == "semantickitti19" and taxonomy_from_checkpoint(ckpt) == kitti19
    model, _ = model_from_checkpoint(ckpt)
    assert model.config.num_classes == 20
    wrong = tiny_checkpoint(tmp_path / "w.pt", taxonomy=kitti19)  # 6 output channels, 20 classes
    with pytest.raises(CheckpointError, match=r"6 class channels.*'semantickitti19' has 20"):
        model_from_checkpoint(load_checkpoint(wrong))
