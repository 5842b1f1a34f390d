"""Tests of sphnet.evaluation.metrics: confusion matrix edge cases, grouping, reports."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from sphnet.errors import ConfigError, InputArrayError
from sphnet.evaluation.metrics import OVERALL, ConfusionMatrix, SegmentationMetrics, paper_cell_accuracy


def test_known_small_confusion_matrix_gives_hand_computed_iou():
    # C = 3 (ignore, a, b). Entries (target, pred):
    #   (1,1) x3, (1,2) x1, (2,2) x2, (2,1) x1, (2,0) x1, plus two ignored entries (0,1), (0,2)
    target = [1, 1, 1, 1, 2, 2, 2, 2, 0, 0]
    pred = [1, 1, 1, 2, 2, 2, 1, 0, 1, 2]
    cm = ConfusionMatrix(3)
    cm.update(torch.tensor(pred), torch.tensor(target))
    assert cm.matrix.tolist() == [[0, 0, 0], [0, 3, 1], [1, 1, 2]]  # rows = ground truth
    # a: TP 3, FN 1, FP 1 -> 3/5 ; b: TP 2, FN 2 (one predicted 0), FP 1 -> 2/5
    torch.testing.assert_close(cm.iou(), torch.tensor([0.6, 0.4], dtype=torch.float64))
    assert cm.miou() == pytest.approx(0.5)
    assert cm.accuracy() == pytest.approx(5 / 8)
    assert cm.labelled() == 8


def test_prediction_of_ignore_class_on_labelled_point_is_an_error():
    cm = ConfusionMatrix(3)
    cm.update(np.array([0, 0, 1]), np.array([1, 1, 1]))
    # the two 0-predictions are false negatives of class 1, never dropped
    assert cm.matrix[1].tolist() == [2, 1, 0]
    assert cm.iou()[0].item() == pytest.approx(1 / 3)
    assert cm.accuracy() == pytest.approx(1 / 3)


def test_class_absent_from_split_is_nan_and_excluded_from_miou():
    cm = ConfusionMatrix(4)
    # class 3 never in the ground truth but predicted once (wrongly) for a class-1 point
    cm.update(torch.tensor([1, 1, 3, 2]), torch.tensor([1, 1, 1, 2]))
    iou = cm.iou()
    assert math.isnan(iou[2].item())
    # class 1: TP 2, FN 1 -> 2/3 ; class 2: 1/1
    assert iou[0].item() == pytest.approx(2 / 3)
    assert cm.miou() == pytest.approx((2 / 3 + 1.0) / 2)
    d = cm.to_dict()
    assert d["iou"]["class_3"] is None
    assert d["support"] == {"class_1": 3, "class_2": 1, "class_3": 0}


def test_everything_ignored_gives_nan_metrics_and_empty_matrix():
    cm = ConfusionMatrix(6)
    cm.update(torch.tensor([1, 2, 3]), torch.tensor([0, 0, 0]))
    assert cm.labelled() == 0
    assert math.isnan(cm.miou()) and math.isnan(cm.accuracy())
    assert bool(torch.isnan(cm.iou()).all())
    d = cm.to_dict()
    assert d["miou"] is None and d["accuracy"] is None
    json.dumps(d)  # JSON-safe


def test_merge_equals_one_big_update():
    gen = torch.Generator().manual_seed(0)
    preds = [torch.randint(0, 6, (n,), generator=gen) for n in (50, 7, 0, 120)]
    targets = [torch.randint(0, 6, (n,), generator=gen) for n in (50, 7, 0, 120)]
    merged = ConfusionMatrix(6)
    for p, t in zip(preds, targets, strict=True):
        part = ConfusionMatrix(6)
        part.update(p, t)
        merged.merge(part)
    big = ConfusionMatrix(6)
    big.update(torch.cat(preds), torch.cat(targets))
    assert torch.equal(merged.matrix, big.matrix)
    assert merged.miou() == big.miou()


def test_update_accepts_any_shape_and_numpy_uint8():
    cm_grid = ConfusionMatrix(3)
    cm_grid.update(np.array([[1, 2], [2, 0]], dtype=np.uint8), np.array([[1, 2], [1, 0]], dtype=np.uint8))
    cm_flat = ConfusionMatrix(3)
    cm_flat.update(torch.tensor([1, 2, 2]), torch.tensor([1, 2, 1]))
    assert torch.equal(cm_grid.matrix, cm_flat.matrix)


def test_update_rejects_bad_input_and_merge_rejects_other_layout():
    cm = ConfusionMatrix(3)
    with pytest.raises(InputArrayError):
        cm.update(torch.tensor([1, 2]), torch.tensor([1]))
    with pytest.raises(InputArrayError):
        cm.update(torch.tensor([3]), torch.tensor([1]))
    with pytest.raises(InputArrayError):
        cm.update(torch.tensor([1]), torch.tensor([7]))
    with pytest.raises(InputArrayError):
        cm.update(torch.tensor([1.0]), torch.tensor([1]))
    with pytest.raises(ConfigError):
        cm.merge(ConfusionMatrix(4))
    assert cm.labelled() == 0


def test_to_dict_round_trips_through_from_dict():
    cm = ConfusionMatrix(6)
    cm.update(torch.tensor([1, 2, 3, 4, 5, 0]), torch.tensor([1, 2, 2, 4, 5, 5]))
    d = json.loads(json.dumps(cm.to_dict()))
    back = ConfusionMatrix.from_dict(d)
    assert torch.equal(back.matrix, cm.matrix)
    assert d["iou"]["vehicle"] == pytest.approx(1.0)
    assert set(d["iou"]) == {"vehicle", "person", "ground", "man-made", "vegetation"}


def test_paper_cell_accuracy_counts_empty_and_ignored_cells_as_correct():
    # 8 cells: 6 empty/ignored (gt 0, prediction anything), 2 labelled of which 1 is right
    target = torch.tensor([[0, 0, 0, 0], [0, 0, 1, 2]])
    pred = torch.tensor([[3, 0, 1, 0], [2, 0, 1, 1]])
    assert paper_cell_accuracy(pred, target) == pytest.approx(7 / 8)
    honest = ConfusionMatrix(4)
    honest.update(pred, target)
    assert honest.accuracy() == pytest.approx(1 / 2)


def _scan(seed: int, n: int, cells: int):
    gen = torch.Generator().manual_seed(seed)
    return (
        torch.randint(0, 6, (n,), generator=gen),
        torch.randint(0, 6, (n,), generator=gen),
        torch.randint(0, 6, (cells, cells), generator=gen),
        torch.randint(0, 6, (cells, cells), generator=gen),
    )


def test_segmentation_metrics_groups_and_overall_pool_each_scan_once():
    metrics = SegmentationMetrics()
    scans = [(("kitti", "hdl64"), _scan(0, 100, 6)), (("nuscenes", "hdl32"), _scan(1, 80, 6))]
    scans.append((("kitti", "hdl64"), _scan(2, 60, 6)))
    for groups, (pp, pt, cp, ct) in scans:
        metrics.update(groups, point_pred=pp, point_target=pt, cell_pred=cp, cell_target=ct)
    assert metrics.groups == ["kitti", "hdl64", "nuscenes", "hdl32"]
    overall = ConfusionMatrix(6)
    kitti = ConfusionMatrix(6)
    for groups, (pp, pt, _, _) in scans:
        overall.update(pp, pt)
        if "kitti" in groups:
            kitti.update(pp, pt)
    assert torch.equal(metrics.point_matrix(OVERALL).matrix, overall.matrix)
    assert torch.equal(metrics.point_matrix("kitti").matrix, kitti.matrix)
    assert torch.equal(metrics.point_matrix("hdl64").matrix, kitti.matrix)
    report = metrics.report()
    assert report["overall"]["scans"] == 3 and report["groups"]["kitti"]["scans"] == 2
    assert report["overall"]["point"]["miou"] == pytest.approx(overall.miou())
    json.dumps(report)


def test_segmentation_metrics_merge_equals_single_accumulator():
    a, b, single = SegmentationMetrics(), SegmentationMetrics(), SegmentationMetrics()
    for i, target in enumerate([a, b, a]):
        pp, pt, cp, ct = _scan(10 + i, 40, 4)
        group = "sim" if i < 2 else "real"
        target.update(group, point_pred=pp, point_target=pt, cell_pred=cp, cell_target=ct)
        single.update(group, point_pred=pp, point_target=pt, cell_pred=cp, cell_target=ct)
    a.merge(b)
    assert a.report() == single.report()


def test_segmentation_metrics_rejects_reserved_group_and_unpaired_arguments():
    metrics = SegmentationMetrics()
    with pytest.raises(ConfigError):
        metrics.update(OVERALL, point_pred=torch.tensor([1]), point_target=torch.tensor([1]))
    with pytest.raises(InputArrayError):
        metrics.update("kitti", point_pred=torch.tensor([1]))
    with pytest.raises(ConfigError):
        metrics.point_matrix("missing")


def test_bad_update_leaves_segmentation_metrics_unchanged():
    metrics = SegmentationMetrics()
    metrics.update("kitti", point_pred=torch.tensor([1, 2]), point_target=torch.tensor([1, 2]))
    before = metrics.report()
    with pytest.raises(InputArrayError):
        metrics.update(
            "kitti",
            point_pred=torch.tensor([1]),
            point_target=torch.tensor([1]),
            cell_pred=torch.tensor([9]),
            cell_target=torch.tensor([1]),
        )
    assert metrics.report() == before


def test_markdown_names_point_and_cell_metrics_and_shows_absent_classes():
    metrics = SegmentationMetrics()
    # no person (class 2) anywhere: its IoU column shows "–"
    metrics.update(
        "kitti",
        point_pred=torch.tensor([1, 3, 3, 0]),
        point_target=torch.tensor([1, 3, 4, 5]),
        cell_pred=torch.tensor([[1, 3], [0, 0]]),
        cell_target=torch.tensor([[1, 3], [0, 4]]),
    )
    text = metrics.to_markdown(title="Validation")
    lines = text.splitlines()
    assert lines[0] == "## Validation"
    header = [c.strip() for c in lines[2].strip("|").split("|")]
    assert header[3:8] == ["vehicle IoU", "person IoU", "ground IoU", "man-made IoU", "vegetation IoU"]
    assert "cell mIoU (grid cells, paper-style)" in header
    assert "paper cell acc. (orig. code, inflated)" in header
    kitti = [c.strip() for c in lines[4].strip("|").split("|")]
    assert kitti[0] == "kitti" and kitti[4] == "–"
    point_acc = kitti[header.index("point acc.")]
    assert point_acc == "50.0"  # 2 of 4 labelled points right (the 0-prediction is wrong)
    assert kitti[header.index("paper cell acc. (orig. code, inflated)")] == "75.0"
    assert kitti[header.index("cell acc. (grid cells, paper-style)")] == "66.7"
    assert lines[5].startswith("| **overall**")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_confusion_matrix_counts_cuda_tensors_like_cpu_ones():
    pp, pt, _, _ = _scan(20, 500, 2)
    cpu, cuda = ConfusionMatrix(6), ConfusionMatrix(6)
    cpu.update(pp, pt)
    cuda.update(pp.cuda(), pt.cuda())
    assert torch.equal(cpu.matrix, cuda.matrix)


def test_the_two_averaging_rules_differ_by_the_absent_classes_only():
    cm = ConfusionMatrix(4)
    cm.update(torch.tensor([1, 1, 2, 3, 0]), torch.tensor([1, 2, 2, 2, 1]))  # class 3 has no ground truth
    # IoU 1: 1 / 3, class 2: 1 / 3 (1 TP, 2 FN), class 3: absent, predicted once
    assert cm.iou()[2].isnan() and cm.miou() == pytest.approx(1 / 3)
    assert cm.iou_all_classes().tolist() == pytest.approx([1 / 3, 1 / 3, 0.0])
    assert cm.miou_all_classes() == pytest.approx(2 / 9)  # the 0 of class 3 averaged in (semantic-kitti-api)
    d = cm.to_dict()
    assert d["miou"] == pytest.approx(1 / 3) and d["miou_all_classes"] == pytest.approx(2 / 9)
    assert math.isnan(ConfusionMatrix(3).miou_all_classes())
