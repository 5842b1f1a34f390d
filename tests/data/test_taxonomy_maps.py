"""The five-class taxonomy, the shipped YAML label maps and user maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sphnet.data.taxonomy import (
    CLASS_COLORS,
    CLASS_NAMES,
    NUM_CLASSES,
    LabelMap,
    available_label_maps,
    class_id,
    colorize,
    load_label_map,
)
from sphnet.errors import LabelMapError

DATASETS = ("semantickitti", "semanticusl", "nuscenes", "semanticposs", "waymo", "a2d2", "pcurban")


def test_five_classes_have_fixed_ids_names_and_distinct_colours() -> None:
    assert CLASS_NAMES == ("ignore", "vehicle", "person", "ground", "man-made", "vegetation")
    assert NUM_CLASSES == 6 and CLASS_COLORS.shape == (6, 3) and CLASS_COLORS.dtype == np.uint8
    assert len({tuple(c) for c in CLASS_COLORS.tolist()}) == 6
    np.testing.assert_array_equal(colorize(np.array([[0, 5]])), CLASS_COLORS[[[0, 5]]])
    with pytest.raises(LabelMapError):
        colorize(np.array([6]))


def test_class_id_accepts_names_spellings_and_ids() -> None:
    assert class_id("man-made") == class_id("man_made") == class_id("manmade") == class_id(4) == 4
    assert class_id("Vegetation") == 5
    with pytest.raises(LabelMapError, match="unknown class"):
        class_id("building")
    with pytest.raises(LabelMapError):
        class_id(6)


def test_every_dataset_ships_a_default_and_an_s2ae_map() -> None:
    names = available_label_maps()
    for ds in DATASETS:
        assert ds in names and f"{ds}-s2ae" in names
        m = load_label_map(ds)
        assert m.name == ds and set(m.table.values()) <= set(range(6))


@pytest.mark.parametrize("ds", DATASETS)
def test_default_maps_reject_unknown_ids_s2ae_maps_send_them_to_ignore(ds: str) -> None:
    with pytest.raises(LabelMapError, match="60000"):
        load_label_map(ds).map(np.array([60000]))
    np.testing.assert_array_equal(load_label_map(f"{ds}-s2ae").map(np.array([60000])), [0])


# the label maps of the original SphNet code (ethz-asl/S2AE's dataset configs), class -> raw ids
S2AE = {
    "semantickitti-s2ae": {
        0: [0, 1, 44, 99],
        1: [10, 11, 13, 15, 16, 18, 20, 31, 32, 252, 253, 255, 256, 257, 258, 259],
        2: [30, 254],
        3: [40, 48, 49, 60, 72],
        4: [50, 51, 52, 80, 81],
        5: [70, 71],
    },
    "nuscenes-s2ae": {
        0: [0, 1, 5, 10, 11, 13, 29, 31],
        1: list(range(14, 24)),
        2: [2, 3, 4, 6, 7, 8],
        3: [24, 25, 26, 27],
        4: [9, 12, 28],
        5: [30],
    },
    "semanticposs-s2ae": {0: [0], 1: [6, 7, 21], 2: [4, 5], 3: [22], 4: list(range(10, 18)), 5: [8, 9]},
    "waymo-s2ae": {
        0: [0],
        1: [1, 2, 3, 4, 5, 6, 12, 13],
        2: [7],
        3: list(range(17, 23)),
        4: [8, 9, 10, 11, 14],
        5: [15, 16],
    },
    "pcurban-s2ae": {
        0: [0, 7, 16, 21, 22, 23, 24, 25, 27, 29],
        1: [1, 2, 4, 5, 6],
        2: [3],
        3: [11, 12],
        4: [10, 13, 14, 15, 17, 18, 19, 20, 26, 28, 30],
        5: [8, 9],
    },
    "a2d2-s2ae": {
        0: [25, 26, 28, 29, 34, 36, 37, 38, 39, 41, 42, 44, 46, 47, 49, 51, 52, 53, 54],
        1: [*range(0, 8), *range(11, 17), 23, 24, 31],
        2: [8, 9, 10],
        3: [27, 32, 33, 40, 45],
        4: [*range(17, 23), 30, 35, 48, 50],
        5: [43],
    },
}


@pytest.mark.parametrize("name", sorted(S2AE))
def test_s2ae_maps_reproduce_the_original_tables(name: str) -> None:
    m = load_label_map(name)
    for cls, raws in S2AE[name].items():
        np.testing.assert_array_equal(
            m.map(np.array(raws)), np.full(len(raws), cls), err_msg=f"{name} class {cls}"
        )


def test_semanticusl_maps_exactly_like_semantickitti() -> None:
    for suffix in ("", "-s2ae"):
        assert dict(load_label_map("semanticusl" + suffix).table) == dict(
            load_label_map("semantickitti" + suffix).table
        )


def test_kitti_default_map_corrects_parking_to_ground_only() -> None:
    fixed, orig = load_label_map("semantickitti"), load_label_map("semantickitti-s2ae")
    diff = {k for k in fixed.table if fixed.table[k] != orig.table[k]}
    assert diff == {44} and fixed.table[44] == class_id("ground") and orig.table[44] == 0


def test_a2d2_default_map_corrects_road_buildings_unknown_colour_and_markings() -> None:
    fixed, orig = load_label_map("a2d2"), load_label_map("a2d2-s2ae")
    assert fixed.table[50] == class_id("ground") and orig.table[50] == class_id(
        "man-made"
    )  # RD normal street
    assert fixed.table[52] == class_id("man-made") and orig.table[52] == 0  # Buildings
    assert fixed.table[255] == 0 and orig.table[255] == class_id("vehicle")  # unknown colour
    for raw in (28, 44, 47, 49):  # markings, parking
        assert fixed.table[raw] == class_id("ground") and orig.table[raw] == 0
    diff = {k for k in fixed.table if fixed.table[k] != orig.table[k]}
    assert diff == {28, 44, 47, 49, 50, 52, 255}
    assert fixed.raw_names[50] == "RD normal street" and len(fixed.raw_names) == 56


def test_maps_without_known_bugs_equal_their_s2ae_copy() -> None:
    for ds in ("nuscenes", "semanticposs", "waymo", "pcurban"):
        assert dict(load_label_map(ds).table) == dict(load_label_map(f"{ds}-s2ae").table)


def test_aliases_resolve_to_shipped_maps() -> None:
    assert load_label_map("kitti").name == "semantickitti"
    assert load_label_map("kitti-s2ae").name == "semantickitti-s2ae"
    assert load_label_map("nuscenes-lidarseg").name == "nuscenes"
    with pytest.raises(LabelMapError, match="shipped maps"):
        load_label_map("cityscapes")


def test_unknown_ids_error_lists_ids_counts_and_source() -> None:
    m = load_label_map("semantickitti")
    with pytest.raises(LabelMapError, match=r"scan\.label: .*7 \(1 points\), 1000 \(2 points\)"):
        m.map(np.array([10, 1000, 7, 1000]), where="scan.label")


def test_map_output_is_uint8_with_input_shape_and_accepts_integral_floats() -> None:
    m = load_label_map("semantickitti")
    out = m.map(np.array([[10, 40], [70, 0]], dtype=np.uint32))
    assert out.dtype == np.uint8 and out.shape == (2, 2)
    np.testing.assert_array_equal(out, [[1, 3], [5, 0]])
    np.testing.assert_array_equal(m.map(np.array([10.0, 40.0])), [1, 3])
    with pytest.raises(LabelMapError, match="integers"):
        m.map(np.array([10.5]))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(min_value=-5, max_value=300), min_size=0, max_size=200))
def test_vectorised_map_equals_dict_lookup(raw: list[int]) -> None:
    m = load_label_map("semantickitti-s2ae")
    expected = [m.table.get(r, m.default) for r in raw]
    np.testing.assert_array_equal(m.map(np.array(raw, dtype=np.int64)), np.array(expected, dtype=np.uint8))


def test_user_yaml_map_with_default_and_names(tmp_path: Path) -> None:
    (tmp_path / "mine.yaml").write_text(
        "name: mine\ndefault: ignore\nclasses:\n  vehicle: [3, 4]\n  ground: [9]\nnames: {3: car, 9: road}\n"
    )
    m = load_label_map(tmp_path / "mine.yaml")
    assert m.name == "mine" and m.source == str(tmp_path / "mine.yaml") and m.raw_names[9] == "road"
    np.testing.assert_array_equal(m.map(np.array([3, 9, 5])), [1, 3, 0])
    assert load_label_map(m) is m
    again = LabelMap.from_classes("x", m.to_dict()["classes"], default=m.to_dict()["default"])
    assert dict(again.table) == dict(m.table)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("classes: {vehicle: [1], ground: [1]}\n", "listed under both"),
        ("classes: {building: [1]}\n", "unknown class"),
        ("classes: {vehicle: [a]}\n", "not an integer"),
        ("classes: {vehicle: 3}\n", "must list raw ids"),
        ("name: x\n", "'classes' mapping"),
        ("classes: [1, 2\n", "not valid YAML"),
        ("classes: {vehicle: [1]}\nlearning_map: {}\n", "unknown label map key"),
        ("classes: {vehicle: [-1]}\n", "outside"),
    ],
)
def test_malformed_user_yaml_raises_label_map_error_naming_the_file(
    tmp_path: Path, text: str, match: str
) -> None:
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(LabelMapError, match=match) as err:
        load_label_map(tmp_path / "bad.yaml")
    assert str(err.value).startswith(str(tmp_path / "bad.yaml"))


def test_missing_yaml_path_raises(tmp_path: Path) -> None:
    with pytest.raises(LabelMapError, match="does not exist"):
        load_label_map(tmp_path / "none.yaml")


def test_raw_ids_named_finds_every_raw_id_of_a_raw_class_name_in_any_spelling():
    kitti = load_label_map("semantickitti")
    assert kitti.raw_ids_named("trunk").tolist() == [71]
    assert kitti.raw_ids_named("Traffic_Sign").tolist() == [81]
    assert kitti.raw_ids_named("no such class").size == 0
