"""``sphnet evaluate`` and :func:`sphnet.evaluation.evaluate` on tiny simulated datasets."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.cli import main
from sphnet.data.datasets import open_dataset
from sphnet.data.formats import write_kitti_bin
from sphnet.data.simulate import write_dataset
from sphnet.evaluation import evaluate
from sphnet.evaluation.metrics import ConfusionMatrix
from sphnet.inference import Segmenter

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def ckpt(tiny_checkpoint) -> Path:
    return tiny_checkpoint()


@pytest.fixture(scope="module")
def sim_root(simulated_dataset) -> Path:
    return simulated_dataset(["hdl64e", "vlp16"], scans=1, seed=3)


def test_cli_evaluate_writes_metrics_md_and_json_with_point_and_cell_metrics(
    tmp_path: Path, ckpt: Path, sim_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    code = main(["evaluate", str(sim_root), "--model", str(ckpt), "--out", str(out), "--quiet", "--no-knn"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "point mIoU" in printed and "cell mIoU (grid cells" in printed
    md = (out / "metrics.md").read_text()
    assert "sensor hdl64e" in md and "sensor vlp16" in md and "vehicle IoU" in md
    assert "where each raw class went" in md and "| 71 | trunk | vegetation |" in md
    report = json.loads((out / "metrics.json").read_text())
    assert set(report) == {"model", "datasets", "combined"}
    ((name, ds),) = report["datasets"].items()
    assert name == f"semantickitti:{sim_root.name}" and ds["scans"] == 2
    assert set(ds["groups"]) == {"sensor hdl64e", "sensor vlp16"}
    overall = ds["overall"]
    assert set(overall["point"]["iou"]) == {"vehicle", "person", "ground", "man-made", "vegetation"}
    for key in ("miou", "accuracy", "support", "matrix"):
        assert key in overall["point"] and key in overall["cell"]
    assert ds["raw_classes"]["40"]["scored_as"] == "ground"
    assert set(ds["mean_seconds_per_scan"]) == {"reading", "sampling", "network", "back_projection", "total"}


def test_evaluate_point_metrics_equal_a_direct_confusion_matrix_of_the_predictions(
    ckpt: Path, sim_root: Path
) -> None:
    segmenter = Segmenter.from_checkpoint(ckpt, decoder="cell")
    result = evaluate(segmenter, [sim_root], dataset="simulated")
    direct = ConfusionMatrix(6)
    for sample in open_dataset("simulated", sim_root):
        direct.update(segmenter.segment(sample.points), sample.labels)
    got = result.datasets[0].metrics.point_matrix()
    assert torch.equal(got.matrix, direct.matrix)
    assert got.labelled() == direct.labelled() > 0


def test_evaluate_raw_class_breakdown_equals_direct_counts_and_sums_to_the_point_matrix(
    ckpt: Path, sim_root: Path
) -> None:
    segmenter = Segmenter.from_checkpoint(ckpt, decoder="cell")
    result = evaluate(segmenter, [sim_root], dataset="simulated")
    breakdown = result.datasets[0].raw_classes
    assert breakdown is not None
    direct: Counter[tuple[int, int]] = Counter()
    dataset = open_dataset("simulated", sim_root)
    for sample in dataset:
        scored = sample.labels > 0
        pred = segmenter.segment(sample.points)
        direct.update(zip(sample.scan.labels[scored].tolist(), pred[scored].tolist(), strict=True))
    got = {(raw, c): int(n) for raw, row in breakdown.counts.items() for c, n in enumerate(row) if n}
    assert got == dict(direct)
    # the raw rows scored as one class add up to that class's row of the point confusion matrix
    matrix = result.datasets[0].metrics.point_matrix().matrix.numpy()
    summed = np.zeros_like(matrix)
    for raw, row in breakdown.counts.items():
        summed[dataset.label_map.table[raw]] += row
    assert np.array_equal(summed, matrix)
    report = breakdown.report()
    assert report["71"]["name"] == "trunk" and report["71"]["scored_as"] == "vegetation"
    assert sum(report["71"]["predicted"].values()) == int(breakdown.counts[71].sum())


def test_evaluate_two_roots_gives_a_table_per_root_and_a_combined_one(
    tmp_path: Path, ckpt: Path, sim_root: Path
) -> None:
    other = tmp_path / "other"
    write_dataset(other, ["pandora40"], scans=1, seed=4, progress=False)
    segmenter = Segmenter.from_checkpoint(ckpt, decoder="cell")
    result = evaluate(segmenter, [sim_root, other], max_scans=1)
    assert [d.scans for d in result.datasets] == [1, 1]
    assert result.combined.groups == [d.name for d in result.datasets]
    assert result.to_markdown().count("| **overall** |") == 3


@pytest.mark.parametrize("case", ["missing_root", "unlabelled_root", "unknown_dataset", "bad_checkpoint"])
def test_cli_evaluate_bad_input_prints_one_line_and_exits_2(
    tmp_path: Path, ckpt: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    root = tmp_path / "root"
    model = ckpt
    extra: list[str] = []
    if case == "unlabelled_root":
        write_kitti_bin(
            root / "sequences" / "00" / "velodyne" / "000000.bin",
            np.array([[5.0, 0.0, 0.0], [0.0, 6.0, 1.0]], dtype=np.float32),
            np.zeros(2, np.float32),
        )
    elif case == "unknown_dataset":
        root.mkdir()
        extra = ["--dataset", "kitty-cat"]
    elif case == "bad_checkpoint":
        root.mkdir()
        model = tmp_path / "model.pt"
        model.write_text("not a checkpoint")
    out = str(tmp_path / "o")
    code = main(["evaluate", str(root), "--model", str(model), "--out", out, "--quiet", *extra])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sphnet evaluate: error: ")
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_cli_evaluate_label_map_must_map_into_the_models_taxonomy(
    tmp_path: Path, ckpt: Path, sim_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["evaluate", str(sim_root), "--model", str(ckpt), "--quiet", "--no-knn", "--max-scans", "1"]
    assert main([*args, "--out", str(tmp_path / "a"), "--label-map", "semantickitti-s2ae"]) == 0
    report = json.loads((tmp_path / "a" / "metrics.json").read_text())["combined"]["overall"]["point"]
    assert report["class_names"] == ["ignore", "vehicle", "person", "ground", "man-made", "vegetation"]
    assert "miou_all_classes" in report
    kitti19 = str(Path(__file__).parents[2] / "src/sphnet/data/label_maps/semantickitti19/semantickitti.yaml")
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "b"), "--label-map", kitti19]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "for taxonomy 'semantickitti19'" in err and "'sphnet5'" in err
