"""The config key ``taxonomy`` and the maps of mixed datasets into it: one-line errors that say which
dataset has no map and which raw ids a map leaves unmapped."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sphnet.cli import main
from sphnet.data.datasets import open_dataset
from sphnet.inference import Segmenter

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _run(tmp_path: Path, root: Path, capsys: pytest.CaptureFixture[str], **config: object) -> tuple[int, str]:
    base = {
        "taxonomy": "semantickitti19",
        "model": {"name": "sphnet_tiny"},
        "data": {"train": [{"name": "simulated", "root": str(root)}]},
        "epochs": 1,
        "out_dir": str(tmp_path / "run"),
        "device": "cpu",
        "progress": False,
    }
    base.update(config)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(base))
    code = main(["train", str(tmp_path / "c.yaml")])
    err = capsys.readouterr().err.strip()
    assert code == 0 or len(err.splitlines()) == 1, err
    return code, err


@pytest.fixture(scope="module")
def data(simulated_dataset) -> Path:
    return simulated_dataset(["vlp16"], scans=1, seed=2)


def test_an_unknown_taxonomy_is_one_line_naming_the_shipped_ones(
    tmp_path: Path, data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run(tmp_path, data, capsys, taxonomy="kitti20")
    assert code == 2 and "config key 'taxonomy'" in err and "semantickitti19" in err


def test_mixing_a_dataset_without_a_map_into_the_taxonomy_names_it(
    tmp_path: Path, data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    train = [{"name": "simulated", "root": str(data)}, {"name": "semanticposs", "root": str(data)}]
    code, err = _run(tmp_path, data, capsys, data={"train": train})
    assert code == 2 and "data.train.1.label_map" in err
    assert "no shipped label map of 'semanticposs' into taxonomy 'semantickitti19'" in err


def test_a_users_map_that_leaves_raw_ids_unmapped_says_which(
    tmp_path: Path, data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "partial.yaml").write_text(
        "name: partial\ntaxonomy: semantickitti19\nclasses: {unlabeled: [0, 1], car: [10], road: [40, 60]}\n"
    )
    train = [{"name": "simulated", "root": str(data), "label_map": str(tmp_path / "partial.yaml")}]
    code, err = _run(tmp_path, data, capsys, data={"train": train})
    assert code == 2 and "data.train.0.label_map" in err and "leaves raw ids of simulated unmapped" in err
    assert "252 (moving-car)" in err and "'default'" in err
    (tmp_path / "five.yaml").write_text("name: five\nclasses: {vehicle: [10]}\n")  # no taxonomy key: sphnet5
    train[0]["label_map"] = str(tmp_path / "five.yaml")
    code, err = _run(tmp_path, data, capsys, data={"train": train})
    assert code == 2 and "is for taxonomy 'sphnet5'" in err


def test_num_classes_that_contradict_the_taxonomy_are_refused(
    tmp_path: Path, data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = _run(tmp_path, data, capsys, model={"name": "sphnet_tiny", "kwargs": {"num_classes": 6}})
    assert code == 2 and "'semantickitti19' has 20 classes" in err


@pytest.mark.filterwarnings("ignore:class weights:UserWarning")
def test_a_taxonomy_of_the_users_yaml_trains_and_its_checkpoint_labels_in_it(
    tmp_path: Path, data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "three.yaml").write_text(
        "name: three\nclasses:\n  - {name: void, color: [0, 0, 0]}\n  - {name: flat, color: [200, 0, 200]}\n"
        "  - {name: upright, color: [0, 200, 0]}\n"
    )
    (tmp_path / "kitti-three.yaml").write_text(
        "name: kitti-three\ntaxonomy: three.yaml\ndefault: upright\n"
        "classes: {void: [0, 1], flat: [40, 44, 48, 49, 60, 72]}\n"
    )
    train = [{"name": "simulated", "root": str(data), "label_map": str(tmp_path / "kitti-three.yaml")}]
    code, _ = _run(tmp_path, data, capsys, taxonomy=str(tmp_path / "three.yaml"), data={"train": train})
    assert code == 0
    segmenter = Segmenter.from_checkpoint(tmp_path / "run" / "last.pt")
    assert segmenter.taxonomy.class_names == ("void", "flat", "upright")
    assert segmenter.taxonomy.colors.tolist() == [[0, 0, 0], [200, 0, 200], [0, 200, 0]]
    points = open_dataset("simulated", data)[0].points
    assert set(segmenter.segment(points).tolist()) <= {1, 2}
