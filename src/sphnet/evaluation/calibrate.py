r"""Class logit offsets fitted on labelled scans: the decision rule of a trained model, re-balanced.

A model trained with class weights (``loss.class_weights``) and the Lovász term learns to over-predict the
rare classes: under a weighted cross-entropy the optimum moves each logit by the log of its class weight
(Menon et al., "Long-tail learning via logit adjustment", ICLR 2021), so that a person whose posterior is
7 % already wins. Offsets :math:`b` per class added to the logits before the argmax,

.. math::

    \hat y_i = \arg\max_{c \ge 1} (s_{ic} + b_c),

are fitted to maximise the mIoU (classes present) of the pooled confusion matrix of labelled scans that
the model was not trained on (:func:`fit_logit_offsets`). The scores :math:`s` are the logits the
decoder reads: a point head's logits of every labelled point, or the cells' logits of every labelled cell
for the other decoders (:meth:`sphnet.inference.Segmenter.predict_scores`). The model itself is
unchanged; the offsets are stored in its checkpoint (``calibration``) and added by every sphnet command
and export (:func:`sphnet.checkpoint.logit_offsets`).

The fit is exact coordinate ascent on a grid: with the other offsets fixed, point i is called c exactly
when :math:`b_c > d_i = \max_{j \ne c} (s_{ij} + b_j) - s_{ic}` (or equals it, where c comes before
the class :math:`r_i` of that maximum: the argmax takes the first of equals), and otherwise keeps
:math:`r_i`. Binning :math:`d_i` on the grid and accumulating the counts of
(target, r) per bin gives the confusion matrix at every grid value of :math:`b_c` in one pass over the
points; the best value is kept (the one closest to the current offset among equals), class after class,
until a sweep changes nothing. Offset 0 is on the grid, so the fit never scores below the model without
offsets. The mIoU alone would trade a class away (a weak model's vehicles for its vegetation): offsets
under which a class present loses more than ``max_class_loss`` of its IoU without offsets are not taken.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from sphnet._markdown import percent, table
from sphnet._types import PathLike
from sphnet.data.taxonomy import IGNORE
from sphnet.errors import ConfigError, InputArrayError, InputFileError

__all__ = [
    "MAX_CLASS_LOSS",
    "OFFSET_GRID",
    "SCORES_PER_SCAN",
    "Calibration",
    "OffsetFit",
    "calibrate",
    "fit_logit_offsets",
    "miou_of_counts",
]

OFFSET_GRID: tuple[float, float, float] = (-4.0, 4.0, 0.02)
"""(lowest, highest, step) of the offsets :func:`fit_logit_offsets` tries, in logits."""

MAX_CLASS_LOSS = 0.02
"""The most IoU (a fraction) any class present may lose to the offsets :func:`fit_logit_offsets` fits."""

SCORES_PER_SCAN = 50_000
"""Labelled points (or cells) per scan that :func:`calibrate` keeps, drawn at random: the fit's memory and
time grow with their number, its figures hardly beyond some tens of thousands per scan."""


@dataclass(frozen=True)
class OffsetFit:
    """Offsets fitted on scores: ``offsets`` `[K]` (0 for the ignore class), the IoU `[K-1]` per real class
    (NaN where absent) and mIoU before and after, the points or cells they were fitted on and the sweeps."""

    offsets: tuple[float, ...]
    iou_before: tuple[float, ...]
    iou_after: tuple[float, ...]
    miou_before: float
    miou_after: float
    samples: int
    sweeps: int


def miou_of_counts(confusion: torch.Tensor, ignore_index: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """IoU `[..., K-1]` (NaN for a class without ground truth) and mIoU `[...]` over the classes present,
    of confusion counts `[..., K, K]` (rows: target, columns: prediction), the rules of
    :class:`sphnet.evaluation.ConfusionMatrix`."""
    m = confusion.to(torch.float64)
    tp = m.diagonal(dim1=-2, dim2=-1)
    gt, predicted = m.sum(dim=-1), m.sum(dim=-2)
    iou = tp / (gt + predicted - tp).clamp_min(1.0)
    real = [c for c in range(m.shape[-1]) if c != ignore_index]
    iou, present = iou[..., real], gt[..., real] > 0
    miou = torch.where(present, iou, 0.0).sum(dim=-1) / present.sum(dim=-1).clamp_min(1)
    return torch.where(present, iou, torch.nan), miou


def _scored(
    scores: torch.Tensor, targets: torch.Tensor, offsets: torch.Tensor, ignore_index: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """IoU and mIoU (:func:`miou_of_counts`) of ``argmax(scores + offsets)`` over c != ignore_index."""
    classes = scores.shape[1]
    shifted = scores + offsets
    shifted[:, ignore_index] = -torch.inf
    confusion = torch.bincount(targets * classes + shifted.argmax(dim=1), minlength=classes * classes)
    return miou_of_counts(confusion.reshape(classes, classes), ignore_index)


def _check_max_class_loss(max_class_loss: float) -> None:
    fraction = isinstance(max_class_loss, int | float) and not isinstance(max_class_loss, bool)
    if not (fraction and 0.0 <= max_class_loss <= 1.0):
        raise ConfigError(f"max_class_loss: expected a fraction in [0, 1], got {max_class_loss!r}")


def _called(
    score: torch.Tensor, offset: torch.Tensor, rival: torch.Tensor, first: torch.Tensor
) -> torch.Tensor:
    """Whether the argmax picks the class of ``score`` + ``offset`` over ``rival`` (``first``: on a tie)."""
    shifted = score + offset
    return (shifted > rival) | (first & (shifted == rival))


def _first_called(
    values: torch.Tensor, score: torch.Tensor, rival: torch.Tensor, first: torch.Tensor
) -> torch.Tensor:
    """`[M]` index of the first grid value ``values`` `[G]` (ascending) at which :func:`_called` holds, G
    where none: the search on ``rival - score``, then one step either way where rounding decided it."""
    g = values.numel()
    bins = torch.searchsorted(values, rival - score, right=True)
    below = (bins - 1).clamp(min=0)
    bins = torch.where((bins > 0) & _called(score, values[below], rival, first), below, bins)
    at = bins.clamp(max=g - 1)
    return torch.where((bins < g) & ~_called(score, values[at], rival, first), bins + 1, bins)


def fit_logit_offsets(
    scores: torch.Tensor,
    targets: torch.Tensor,
    *,
    ignore_index: int = 0,
    grid: Sequence[float] = OFFSET_GRID,
    max_class_loss: float = MAX_CLASS_LOSS,
    max_sweeps: int = 20,
) -> OffsetFit:
    """Offsets `[K]` maximising the mIoU of ``argmax(scores + offsets)`` over ``targets`` (module docstring).

    Args:
        scores: `[M, K]` logits of M labelled points or cells.
        targets: `[M]` their classes in 0..K-1; entries equal to ``ignore_index`` are left out.
        ignore_index: the class that is never predicted (its offset stays 0).
        grid: (lowest, highest, step) of the offsets tried; it must hold 0.
        max_class_loss: the most IoU (a fraction in [0, 1]) a class present may lose against no offsets.
        max_sweeps: most passes over the classes.

    Raises:
        InputArrayError: scores not `[M, K]` finite reals, targets not `[M]` class ids, nothing labelled.
        ConfigError: a grid that does not hold 0, a bad ``max_class_loss`` or ``max_sweeps``.
    """
    if scores.ndim != 2 or scores.shape[1] < 2 or not scores.dtype.is_floating_point:
        raise InputArrayError(f"scores: expected [M, K] real logits with K >= 2, got {list(scores.shape)}")
    classes = scores.shape[1]
    integers = not (
        targets.dtype.is_floating_point or targets.dtype.is_complex or targets.dtype == torch.bool
    )
    if targets.shape != (scores.shape[0],) or not integers:
        raise InputArrayError(
            f"targets: expected [{scores.shape[0]}] integer class ids, "
            f"got {list(targets.shape)} {targets.dtype}"
        )
    if not 0 <= ignore_index < classes:
        raise ConfigError(f"ignore_index: expected 0..{classes - 1}, got {ignore_index}")
    lowest, highest, step = (float(v) for v in grid)
    if not (step > 0 and lowest <= 0 <= highest):
        raise ConfigError(f"grid: expected (lowest <= 0 <= highest, step > 0), got {tuple(grid)}")
    _check_max_class_loss(max_class_loss)
    if isinstance(max_sweeps, bool) or not isinstance(max_sweeps, int) or max_sweeps < 1:
        raise ConfigError(f"max_sweeps: expected a positive integer, got {max_sweeps!r}")
    targets = targets.to(torch.int64)
    keep = targets != ignore_index
    scores, targets = scores[keep].to(torch.float64), targets[keep]
    if targets.numel() == 0:
        raise InputArrayError("targets: nothing labelled (every entry is the ignore class)")
    if bool(((targets < 0) | (targets >= classes)).any()):
        raise InputArrayError(f"targets: expected class ids in 0..{classes - 1}")
    if not bool(torch.isfinite(scores).all()):
        raise InputArrayError("scores: expected finite logits")
    values = torch.arange(round((highest - lowest) / step) + 1, dtype=torch.float64) * step + lowest
    values = torch.round(values, decimals=9)  # -0.04 rather than -0.040000000000000036
    values = torch.cat([values, torch.zeros(1, dtype=torch.float64)]).unique()  # 0 exactly on the grid
    offsets = torch.zeros(classes, dtype=torch.float64)
    iou_before, miou_before = _scored(scores, targets, offsets, ignore_index)
    floor = torch.nan_to_num(iou_before, nan=0.0) - max_class_loss - 1e-12  # an absent class: no floor
    best, sweeps, changed = float(miou_before), 0, True
    while changed and sweeps < max_sweeps:
        sweeps, changed = sweeps + 1, False
        for c in range(classes):
            if c == ignore_index:
                continue
            others = scores + offsets
            others[:, [ignore_index, c]] = -torch.inf
            rival, runner_up = others.max(dim=1)
            # point i is called c at offset v exactly when v > d_i, or v = d_i where c comes before its
            # rival (argmax takes the first of equals); bin k holds the d_i called c from v_k on
            bins = _first_called(values, scores[:, c], rival, runner_up > c)  # [M] in 0..G
            g, cell = values.numel(), bins * classes + targets
            as_c = torch.bincount(cell, minlength=(g + 1) * classes).reshape(g + 1, classes)
            rest = torch.bincount(cell * classes + runner_up, minlength=(g + 1) * classes * classes)
            rest = rest.reshape(g + 1, classes, classes)
            # at offset v_k the points of bins 0..k are called c, the others keep their runner-up
            called = as_c.cumsum(dim=0)[:g]  # [G, K]
            kept = rest.sum(dim=0) - rest.cumsum(dim=0)[:g]  # [G, K, K]
            kept[:, :, c] += called
            iou, miou = miou_of_counts(kept, ignore_index)
            allowed = (torch.nan_to_num(iou, nan=1.0) >= floor).all(dim=1)
            miou = torch.where(allowed, miou, -1.0)
            top = float(miou.max())
            if top > best + 1e-12:
                ties = torch.nonzero(miou >= top - 1e-12).squeeze(1)
                closest = ties[(values[ties] - offsets[c]).abs().argmin()]
                offsets[c], best, changed = values[closest], top, True
    iou_after, miou_after = _scored(scores, targets, offsets, ignore_index)
    return OffsetFit(
        offsets=tuple(float(v) for v in offsets),
        iou_before=tuple(float(v) for v in iou_before),
        iou_after=tuple(float(v) for v in iou_after),
        miou_before=float(miou_before),
        miou_after=float(miou_after),
        samples=int(targets.numel()),
        sweeps=sweeps,
    )


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate` fitted, and on what: ``fit`` (:class:`OffsetFit`) under ``max_class_loss``,
    the dataset roots and adapter, the decoder whose scores were fitted, the scans used and the class names
    (ignore first)."""

    fit: OffsetFit
    max_class_loss: float
    data: tuple[str, ...]
    dataset: str
    decoder: str
    scans: int
    class_names: tuple[str, ...]

    def entry(self) -> dict[str, Any]:
        """The checkpoint's ``calibration`` part (:func:`sphnet.checkpoint.logit_offsets` reads it)."""
        fit = self.fit
        return {
            "offsets": list(fit.offsets),
            "decoder": self.decoder,
            "data": list(self.data),
            "dataset": self.dataset,
            "scans": self.scans,
            "samples": fit.samples,
            "max_class_loss": self.max_class_loss,
            "miou_before": fit.miou_before,
            "miou_after": fit.miou_after,
            "iou_before": [None if math.isnan(v) else v for v in fit.iou_before],
            "iou_after": [None if math.isnan(v) else v for v in fit.iou_after],
        }

    def to_markdown(self) -> str:
        """Offsets and IoU per class before and after, on the calibration data."""
        fit = self.fit
        rows = [
            [name, f"{fit.offsets[c]:+.2f}", percent(fit.iou_before[c - 1]), percent(fit.iou_after[c - 1])]
            for c, name in enumerate(self.class_names)
            if c != IGNORE
        ]
        rows.append(["**mIoU**", "", percent(fit.miou_before), percent(fit.miou_after)])
        what = "points" if self.decoder == "head" else "cells"
        head = (
            f"Logit offsets fitted on {fit.samples:,} labelled {what} of {self.scans} scans "
            f"({self.dataset}: {', '.join(self.data)}; decoder {self.decoder}), IoU % there:"
        )
        return "\n".join([head, "", *table(["class", "offset", "IoU before", "IoU after"], rows)])


class _KeptScores:
    """A :class:`~sphnet.evaluation.Predictor` that segments with a Segmenter and keeps up to ``per_scan``
    labelled scores of every scan (drawn with ``generator``)."""

    def __init__(self, segmenter: Any, per_scan: int, generator: torch.Generator) -> None:
        self.segmenter, self.per_scan, self.generator = segmenter, per_scan, generator
        self.taxonomy = segmenter.taxonomy
        self.scores: list[torch.Tensor] = []
        self.targets: list[torch.Tensor] = []

    def predict(self, points: Any, labels: Any = None, *, intensity: Any = None) -> Any:
        prediction, scores, targets = self.segmenter.predict_scores(points, labels, intensity=intensity)
        keep = torch.nonzero(targets != IGNORE).squeeze(1)
        if keep.numel() > self.per_scan:
            keep = keep[torch.randperm(keep.numel(), generator=self.generator)[: self.per_scan]]
        self.scores.append(scores[keep])
        self.targets.append(targets[keep])
        return prediction


def calibrate(
    segmenter: Any,
    data: Sequence[PathLike],
    *,
    dataset: str = "semantickitti",
    split: str | None = None,
    max_scans: int | None = None,
    per_scan: int = SCORES_PER_SCAN,
    max_class_loss: float = MAX_CLASS_LOSS,
    seed: int = 0,
    progress: bool = False,
    **dataset_options: Any,
) -> Calibration:
    """Fit logit offsets (:func:`fit_logit_offsets`) on the labelled scans of dataset roots.

    Args:
        segmenter: a :class:`sphnet.inference.Segmenter` without offsets (``calibrated=False``: the fit
            starts from the network's own logits); its decoder's scores are fitted (a point head's: the
            points' mIoU; the other decoders': the cells').
        data, dataset, split, max_scans, dataset_options: the scans, as :func:`sphnet.evaluation.evaluate`
            reads them (every root's labelled scans, at most ``max_scans`` per root).
        per_scan: labelled points (cells) kept per scan, drawn at random with ``seed``.
        max_class_loss: the most IoU a class may lose (:func:`fit_logit_offsets`).
        progress: a progress bar per root on stderr.

    Raises:
        ConfigError: a segmenter with offsets, a bad ``per_scan``; and what :func:`evaluate` raises.
        InputFileError: a root without labelled scans.
    """
    from sphnet.data.datasets import open_dataset
    from sphnet.evaluation.metrics import SegmentationMetrics
    from sphnet.evaluation.report import check_max_scans
    from sphnet.evaluation.score import ScoreLoop, score

    if segmenter.logit_offsets is not None:
        raise ConfigError("calibrate: the segmenter has logit offsets already; load it with calibrated=False")
    if isinstance(per_scan, bool) or not isinstance(per_scan, int) or per_scan < 1:
        raise ConfigError(f"per_scan: expected a positive integer, got {per_scan!r}")
    _check_max_class_loss(max_class_loss)
    check_max_scans(max_scans)
    if not data:
        raise ConfigError("give at least one dataset root")
    kept = _KeptScores(segmenter, per_scan, torch.Generator().manual_seed(seed))
    taxonomy, scans = segmenter.taxonomy, 0
    for root in (Path(d) for d in data):
        if not root.exists():
            raise InputFileError(root, "no such dataset folder")
        ds = open_dataset(dataset, root, split=split, taxonomy=taxonomy, **dataset_options)
        count = len(ds) if max_scans is None else min(len(ds), max_scans)
        loop = ScoreLoop()
        samples = loop.read(ds, range(count))
        bar = f"calibrate {root.name}" if progress else None
        for _ in score(
            kept,
            samples,
            SegmentationMetrics.of(taxonomy),
            lambda _: "all",
            loop=loop,
            progress=bar,
            total=count,
        ):
            pass
        if loop.scans == 0:
            raise InputFileError(root, f"{dataset}: no labelled scan among the {count} listed")
        scans += loop.scans
    targets = torch.cat(kept.targets)
    if targets.numel() == 0:
        raise InputFileError(
            ", ".join(map(str, data)), "no labelled point in any scan (every label is ignore)"
        )
    fit = fit_logit_offsets(
        torch.cat(kept.scores), targets, ignore_index=IGNORE, max_class_loss=max_class_loss
    )
    return Calibration(
        fit=fit,
        max_class_loss=max_class_loss,
        data=tuple(str(d) for d in data),
        dataset=dataset,
        decoder=segmenter.decoder,
        scans=scans,
        class_names=tuple(taxonomy.class_names),
    )
