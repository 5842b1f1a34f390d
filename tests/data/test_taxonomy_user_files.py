"""Taxonomy and label-map YAMLs as a user writes them for a dataset of their own: the mistakes such files
hold are refused with one line that names the file, the key and the expected form, and what a checkpoint
stores of a user's taxonomy is enough to read the user's maps again."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sphnet.checkpoint import load_checkpoint, taxonomy_from_checkpoint
from sphnet.cli import main
from sphnet.data.taxonomy import load_label_map, load_taxonomy
from sphnet.errors import LabelMapError

SEVEN = """\
name: seven
classes:
  - {name: ignore, color: [0, 0, 0]}
  - {name: vehicle, color: [100, 150, 245]}
  - {name: person, color: [255, 30, 30]}
  - {name: ground, color: [255, 0, 255]}
  - {name: man-made, color: [255, 200, 0]}
  - {name: vegetation, color: [0, 175, 0]}
  - {name: trunk, color: [135, 60, 0]}
  - {name: pole, color: [150, 240, 255]}
aliases: {tree-trunk: trunk}
"""

SEVEN_MAP = """\
name: kitti-seven
taxonomy: seven.yaml
default: ignore
classes:
  vehicle: [10, 252]
  ground: [40, 48]
  tree-trunk: [71]
  pole: [80]
"""


def _classes(*entries: str) -> str:
    return "name: mine\nclasses:\n" + "".join(f"  - {e}\n" for e in entries)


def _refused(path: Path, text: str, *match: str) -> str:
    """Write ``text`` to ``path``, load it (a taxonomy or a map, by the file name) and return the error:
    one line that starts with the file and holds each of ``match``."""
    path.write_text(text)
    loader = load_label_map if path.name.startswith("map") else load_taxonomy
    with pytest.raises(LabelMapError) as err:
        loader(path)
    message = str(err.value)
    assert message.startswith(str(path)) and "\n" not in message, message
    for m in match:
        assert m in message, message
    return message


@pytest.mark.parametrize("shipped", ["sphnet5", "semantickitti19", "SphNet5"])
def test_a_users_taxonomy_under_a_shipped_name_with_other_classes_is_refused(
    tmp_path: Path, shipped: str
) -> None:
    # else it would train with the shipped maps (the extra classes never labelled) and its checkpoint
    # would be refused at evaluation for contradicting the shipped taxonomy of that name
    _refused(tmp_path / "tax.yaml", SEVEN.replace("name: seven", f"name: {shipped}"), "'name'", shipped)


def test_a_copy_of_a_shipped_taxonomy_under_its_own_name_still_loads(tmp_path: Path) -> None:
    copy = tmp_path / "copy.yaml"
    copy.write_text(_sphnet5_text())
    assert load_taxonomy(copy) == load_taxonomy("sphnet5")
    recoloured = _sphnet5_text().replace("[100, 150, 245]", "[1, 2, 3]")
    _refused(tmp_path / "recoloured.yaml", recoloured, "'name'", "sphnet5")


def _sphnet5_text() -> str:
    from importlib import resources

    return resources.files("sphnet.data").joinpath("label_maps/taxonomies/sphnet5.yaml").read_text()


def test_an_empty_class_list_is_refused_not_a_crash(tmp_path: Path) -> None:
    _refused(tmp_path / "tax.yaml", "name: mine\nclasses: []\n", "'classes'", "2..255")


@pytest.mark.parametrize("name", ["1", "yes", "null", "[car]", "{a: b}"])
def test_class_names_must_be_strings(tmp_path: Path, name: str) -> None:
    _refused(tmp_path / "tax.yaml", _classes("{name: ignore}", f"{{name: {name}}}"), "classes[1]", "'name'")


@pytest.mark.parametrize("name", ["[a]", "3", "{a: b}"])
def test_the_taxonomy_name_must_be_a_string(tmp_path: Path, name: str) -> None:
    text = _classes("{name: ignore}", "{name: car}").replace("name: mine", f"name: {name}")
    _refused(tmp_path / "tax.yaml", text, "'name'", "string")


@pytest.mark.parametrize(
    "color", ["[true, 2, 3]", "[1.5, 2, 3]", "[1, 2]", "[1, 2, 300]", "[-1, 2, 3]", "red"]
)
def test_a_colour_must_be_three_integers_0_to_255_and_the_error_names_the_class(
    tmp_path: Path, color: str
) -> None:
    text = _classes("{name: ignore}", f"{{name: car, color: {color}}}")
    _refused(tmp_path / "tax.yaml", text, "classes[1]", "'car'", "'color'", "[r, g, b]", "0..255")


def test_a_misspelt_class_key_such_as_colour_is_refused_not_ignored(tmp_path: Path) -> None:
    text = _classes("{name: ignore}", "{name: car, colour: [1, 2, 3]}")
    _refused(tmp_path / "tax.yaml", text, "classes[1]", "'colour'", "name, color")


@pytest.mark.parametrize("ignore", ["ignore", "unlabelled", "Unlabeled", "void"])
def test_the_ignore_class_must_come_first(tmp_path: Path, ignore: str) -> None:
    text = _classes("{name: car}", f"{{name: {ignore}}}", "{name: road}")
    _refused(tmp_path / "tax.yaml", text, "classes[1]", ignore, "first")


def test_an_alias_may_not_be_another_classs_name(tmp_path: Path) -> None:
    text = _classes("{name: ignore}", "{name: car}", "{name: truck}") + "aliases: {car: truck}\n"
    _refused(tmp_path / "tax.yaml", text, "'aliases'", "'car'")
    spelled = (
        _classes("{name: ignore}", "{name: car}", "{name: truck}") + "aliases: {auto: car, AUTO: truck}\n"
    )
    _refused(tmp_path / "tax.yaml", spelled, "'aliases'", "AUTO")


def test_a_yaml_key_written_twice_is_refused_not_silently_overwritten(tmp_path: Path) -> None:
    (tmp_path / "seven.yaml").write_text(SEVEN)
    twice = SEVEN_MAP + "  vehicle: [11]\n"  # the second 'vehicle' would drop raw ids 10 and 252
    _refused(tmp_path / "map-twice.yaml", twice, "'vehicle'", "twice", "line 9")
    colour_twice = _classes("{name: ignore}", "{name: car, color: [1, 2, 3], color: [4, 5, 6]}")
    _refused(tmp_path / "tax-twice.yaml", colour_twice, "'color'", "twice")


def test_a_checkpoint_keeps_the_aliases_a_users_map_uses_also_with_the_taxonomy_file_gone(
    tmp_path: Path, tiny_checkpoint
) -> None:
    (tmp_path / "seven.yaml").write_text(SEVEN)
    (tmp_path / "map.yaml").write_text(SEVEN_MAP)  # 'tree-trunk' is an alias; 'taxonomy: seven.yaml'
    seven = load_taxonomy(tmp_path / "seven.yaml")
    ckpt = load_checkpoint(tiny_checkpoint(tmp_path / "seven.pt", taxonomy=seven))
    (tmp_path / "seven.yaml").unlink()
    stored = taxonomy_from_checkpoint(ckpt)
    assert stored == seven and stored.class_id("tree-trunk") == 6
    mapping = load_label_map(tmp_path / "map.yaml", stored)
    np.testing.assert_array_equal(mapping.map(np.array([71, 80, 10, 5])), [6, 7, 1, 0])


def test_a_map_naming_a_gone_taxonomy_file_of_another_name_is_refused_naming_the_key(tmp_path: Path) -> None:
    (tmp_path / "seven.yaml").write_text(SEVEN)
    seven = load_taxonomy(tmp_path / "seven.yaml")
    (tmp_path / "map.yaml").write_text(SEVEN_MAP.replace("seven.yaml", "classes-v1.yaml"))
    with pytest.raises(LabelMapError) as err:
        load_label_map(tmp_path / "map.yaml", seven)
    assert str(err.value).startswith(str(tmp_path / "map.yaml")) and "'taxonomy'" in str(err.value)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("taxonomy: seven\nclasses: {vehicle: [10]}\n", ("'taxonomy'", "seven", "path")),
        ("taxonomy: gone.yaml\nclasses: {vehicle: [10]}\n", ("'taxonomy'", "gone.yaml", "does not exist")),
        ("taxonomy: [seven]\nclasses: {vehicle: [10]}\n", ("'taxonomy'",)),
        ("classes: {vehicle: [10]}\ndefault: bicycle\n", ("'default'", "bicycle")),
        ("classes: {vehicle: [10]}\ninverse: {bike: 10}\n", ("'inverse'", "bike")),
        ("classes: {vehicle: [10]}\nnames: {car: 10}\n", ("'names'", "raw id")),
        ("classes: {bicycle: [10]}\n", ("'classes'", "bicycle")),
        ("name: [x]\nclasses: {vehicle: [10]}\n", ("'name'", "string")),
    ],
)
def test_a_maps_mistakes_name_the_map_file_and_the_key(
    tmp_path: Path, text: str, match: tuple[str, ...]
) -> None:
    _refused(tmp_path / "map.yaml", text, *match)


def test_the_cli_exits_2_with_one_line_for_a_bad_users_map(
    tmp_path: Path, tiny_checkpoint, simulated_dataset, capsys: pytest.CaptureFixture[str]
) -> None:
    root = simulated_dataset(["vlp16"], scans=1, seed=3)
    (tmp_path / "map.yaml").write_text("classes:\n  vehicle: [10]\n  vehicle: [11]\n")
    code = main(
        [
            "evaluate",
            "--model",
            str(tiny_checkpoint()),
            str(root),
            "--label-map",
            str(tmp_path / "map.yaml"),
            "--out",
            str(tmp_path / "eval"),
            "--threads",
            "1",
            "--quiet",
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and str(tmp_path / "map.yaml") in err and "'vehicle'" in err, err
