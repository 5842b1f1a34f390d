"""semantic-kitti-api's semantic evaluation, re-derived as an independent oracle for sphnet's outputs.

The path of its ``evaluate_semantics.py`` and ``auxiliary/np_ioueval.py`` (Behley et al., ICCV 2019): read
the dataset config, remap the raw ids of every label and prediction file of the split's sequences with
``learning_map`` through a lookup table, accumulate one confusion matrix (rows = prediction, columns =
ground truth) over all points, zero the columns of ignored classes, ``IoU = TP / (TP + FP + FN + 1e-15)``,
the mean over the classes not ignored. :func:`api_package` runs the same files through the
``semantic-kitti-api`` package's own ``iouEval`` where it is installed (``pip install --no-deps
semantic-kitti-api``: its GUI dependencies are not needed).
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest
import yaml


def api_files(dataset: Path, predictions: Path, config: dict, split: str) -> list[tuple[Path, Path]]:
    """(label file, prediction file) pairs as evaluate_semantics.py lists them: sorted per sequence."""
    pairs = []
    for sequence in config["split"][split]:
        seq = f"{int(sequence):02d}"
        labels = sorted((dataset / "sequences" / seq / "labels").glob("*.label"))
        preds = sorted((predictions / "sequences" / seq / "predictions").glob("*.label"))
        assert len(labels) == len(preds) and labels, seq  # the api asserts equal counts
        pairs += list(zip(labels, preds, strict=True))
    return pairs


def api_read(path: Path, lut: np.ndarray) -> np.ndarray:
    return lut[np.fromfile(path, dtype=np.int32).reshape(-1) & 0xFFFF]


def api_lut(config: dict) -> np.ndarray:
    remap = config["learning_map"]
    lut = np.zeros(max(remap) + 100, dtype=np.int32)
    lut[list(remap)] = list(remap.values())
    return lut


def api_oracle(dataset: Path, predictions: Path, datacfg: Path, split: str = "valid") -> dict:
    """The api's semantic evaluation, re-derived: mIoU, IoU per class, accuracy, confusion matrix."""
    config = yaml.safe_load(datacfg.read_text())
    lut = api_lut(config)
    n = len(config["learning_map_inv"])
    ignore = [int(c) for c, ignored in config["learning_ignore"].items() if ignored]
    include = [c for c in range(n) if c not in ignore]
    conf = np.zeros((n, n), dtype=np.int64)
    for label, pred in api_files(dataset, predictions, config, split):
        np.add.at(conf, (api_read(pred, lut), api_read(label, lut)), 1)
    conf[:, ignore] = 0
    tp = np.diag(conf)
    fp, fn = conf.sum(axis=1) - tp, conf.sum(axis=0) - tp
    iou = tp / (tp + fp + fn + 1e-15)
    acc = tp.sum() / (tp[include].sum() + fp[include].sum() + 1e-15)
    return {"miou": float(iou[include].mean()), "iou": iou, "acc": float(acc), "conf": conf}


def api_package(dataset: Path, predictions: Path, datacfg: Path, split: str = "valid") -> dict:
    """The same files through the package's own evaluator (``auxiliary.np_ioueval.iouEval``)."""
    np_ioueval = pytest.importorskip(
        "auxiliary.np_ioueval", reason="pip install --no-deps semantic-kitti-api"
    )
    config = yaml.safe_load(datacfg.read_text())
    lut = api_lut(config)
    ignore = [int(c) for c, ignored in config["learning_ignore"].items() if ignored]
    with contextlib.redirect_stdout(io.StringIO()):  # it prints its include / ignore lists
        evaluator = np_ioueval.iouEval(len(config["learning_map_inv"]), ignore)
    for label, pred in api_files(dataset, predictions, config, split):
        evaluator.addBatch(api_read(pred, lut), api_read(label, lut))
    miou, iou = evaluator.getIoU()
    return {"miou": float(miou), "iou": iou, "acc": float(evaluator.getacc()), "conf": evaluator.conf_matrix}
