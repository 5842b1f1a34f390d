"""semantic-kitti-api out of the box: simulated SemanticKITTI ids train a 19-class model end to end, ``sphnet
segment`` writes the api's layout, ids and config, and the api's evaluation of those files
(:mod:`semantic_kitti_api_oracle`: its code path re-derived, and the package's own evaluator where it is
installed) equals ``sphnet evaluate`` to the digit (mIoU over all classes; the classes-present mIoU beside
it under its own name)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from semantic_kitti_api_oracle import api_oracle, api_package
from sphnet.checkpoint import load_checkpoint
from sphnet.cli import main
from sphnet.inference import Segmenter

pytestmark = [
    pytest.mark.usefixtures("one_torch_thread"),
    pytest.mark.filterwarnings("ignore:class weights:UserWarning"),  # tiny data lacks classes
]


def sphnet_point_metrics(out: Path) -> dict:
    """The pooled point metrics of ``sphnet evaluate``'s metrics.json (one dataset root)."""
    (report,) = json.loads((out / "metrics.json").read_text())["datasets"].values()
    return report["overall"]["point"]


def assert_same_as_the_api(point: dict, api: dict) -> None:
    """sphnet's confusion matrix is the api's (transposed, ignore row dropped by both); its mIoU over all
    classes is the api's mIoU to the digit; the classes-present rule differs only by the absent classes."""
    matrix = np.asarray(point["matrix"])  # rows = ground truth
    np.testing.assert_array_equal(matrix[1:, :], api["conf"].T[1:, :])
    assert point["miou_all_classes"] == pytest.approx(api["miou"], abs=1e-12)
    assert f"{100 * point['miou_all_classes']:.6f}" == f"{100 * api['miou']:.6f}"
    names = point["class_names"][1:]
    present = [point["support"][n] > 0 for n in names]
    for c, (name, here) in enumerate(zip(names, present, strict=True), start=1):
        if here:
            assert point["iou"][name] == pytest.approx(api["iou"][c], abs=1e-12), name
        else:
            assert point["iou"][name] is None and api["iou"][c] == 0.0, name
    kept = [api["iou"][c] for c, here in enumerate(present, start=1) if here]
    assert point["miou"] == pytest.approx(float(np.mean(kept)), abs=1e-12)


@pytest.fixture(scope="module")
def data(simulated_dataset) -> Path:
    return simulated_dataset(["vlp16", "os1_64"], scans=1, seed=11)


def _train(folder: Path, data: Path, model: str, capsys: pytest.CaptureFixture[str]) -> Path:
    config = {
        "taxonomy": "semantickitti19",
        "model": {"name": model},
        "data": {"train": [{"name": "simulated", "root": str(data)}], "val_scans": 1},
        "optimizer": {"name": "adamw", "lr": 0.02},
        "epochs": 10,
        "batch_size": 2,
        "out_dir": str(folder / "run"),
        "device": "cpu",
        "progress": False,
        "log_every": 100,
    }
    (folder / "c.yaml").write_text(yaml.safe_dump(config))
    assert main(["train", str(folder / "c.yaml")]) == 0
    assert "taxonomy semantickitti19: car, bicycle" in capsys.readouterr().out
    return folder / "run" / "last.pt"


@pytest.mark.parametrize("model", ["sphnet_tiny", "sphnet_hr_tiny"])
def test_simulated_kitti_ids_train_a_19_class_model_whose_outputs_the_api_scores_like_sphnet(
    tmp_path: Path, data: Path, model: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Train (config key ``taxonomy: semantickitti19``), segment, evaluate; the api on the outputs."""
    ckpt_path = _train(tmp_path, data, model, capsys)
    ckpt = load_checkpoint(ckpt_path)
    assert ckpt["taxonomy"]["name"] == "semantickitti19" and len(ckpt["taxonomy"]["class_names"]) == 20
    assert ckpt["model"]["kwargs"]["num_classes"] == 20
    segmenter = Segmenter.from_checkpoint(ckpt_path)
    assert segmenter.taxonomy.name == "semantickitti19"

    out = tmp_path / "seg"
    assert main(["segment", str(data), "--model", str(ckpt_path), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "raw SemanticKITTI ids (semantickitti19: 20 classes)" in printed
    config = yaml.safe_load((out / "semantic-kitti-api.yaml").read_text())
    assert config["split"]["valid"] == [0, 1]
    for seq in ("00", "01"):
        words = np.fromfile(out / "sequences" / seq / "predictions" / "000000.label", dtype="<u4")
        assert set(np.unique(words)) <= set(config["learning_map_inv"].values()) - {0}
    assert (
        main(["evaluate", "--model", str(ckpt_path), str(data), "--out", str(tmp_path / "ev"), "--quiet"])
        == 0
    )
    point = sphnet_point_metrics(tmp_path / "ev")
    assert len(point["class_names"]) == 20 and point["class_names"][19] == "traffic-sign"
    api = api_oracle(data, out, out / "semantic-kitti-api.yaml")
    assert api["miou"] > 0.0  # a model that learnt something: the comparison is not of zeros
    assert_same_as_the_api(point, api)


@pytest.fixture(scope="module")
def five_class_run(tmp_path_factory: pytest.TempPathFactory, data: Path) -> tuple[Path, dict]:
    """``sphnet segment`` and ``sphnet evaluate`` of the bundled five-class model: (predictions, point
    metrics)."""
    folder = tmp_path_factory.mktemp("five")
    args = ["--model", "sphnet_small_sim", "--quiet"]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["segment", str(data), "--out", str(folder / "seg"), *args]) == 0
        assert main(["evaluate", str(data), "--out", str(folder / "ev"), *args]) == 0
    return folder / "seg", sphnet_point_metrics(folder / "ev")


def test_five_class_model_outputs_score_in_the_api_as_in_sphnet(data: Path, five_class_run) -> None:
    out, point = five_class_run
    api = api_oracle(data, out, out / "semantic-kitti-api.yaml")
    assert_same_as_the_api(point, api)
    assert point["miou"] > 0.1
    if any(s == 0 for s in point["support"].values()):  # the 0 the api averages in for an absent class
        assert point["miou_all_classes"] < point["miou"]


def test_the_api_packages_own_evaluator_agrees(data: Path, five_class_run) -> None:
    out, point = five_class_run
    package = api_package(data, out, out / "semantic-kitti-api.yaml")
    api = api_oracle(data, out, out / "semantic-kitti-api.yaml")
    assert package["miou"] == api["miou"] and np.array_equal(package["conf"], api["conf"])
    assert_same_as_the_api(point, package)


def test_class_ids_on_request_and_no_api_config_for_them(tmp_path: Path, data: Path, tiny_checkpoint) -> None:
    args = ["segment", str(data), "--model", str(tiny_checkpoint()), "--quiet", "--label-ids"]
    assert main([*args, "class", "--out", str(tmp_path / "class")]) == 0
    assert main([*args, "semantickitti", "--out", str(tmp_path / "raw")]) == 0
    scan = Path("sequences", "00", "predictions", "000000.label")
    words = np.fromfile(tmp_path / "class" / scan, dtype="<u4")
    assert words.max() <= 5 and not (tmp_path / "class" / "semantic-kitti-api.yaml").exists()
    raw = np.fromfile(tmp_path / "raw" / scan, dtype="<u4")
    np.testing.assert_array_equal(np.array([0, 10, 30, 40, 50, 70])[words], raw)
