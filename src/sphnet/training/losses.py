"""Segmentation losses on grid cells: class-weighted cross-entropy plus Lovász-softmax (SphNet eq. 5-7).

Conventions:
- Classes are ids ``0..C-1``; ``ignore_index`` (default 0, sphnet's "ignore" class) is never a target.
  Cells whose target is ``ignore_index`` (empty cells, unlabelled points, points beyond the label range)
  contribute nothing to either loss. Logits of the ignore class still exist and take part in the softmax.
- Tensors: ``logits``/``probs`` `[batch, class, H, W]` (any trailing spatial shape works),
  ``target`` `[batch, H, W]` integer. For SphNet ``H = W = 2b`` (beta, alpha); for range images H x W.
- Losses are computed in float32 for half-precision inputs (autocast-safe; float64 stays float64) and are
  means, so they do not depend on the batch size.
- A batch with no labelled cell gives a loss of exactly 0 that is still connected to the graph
  (``input.sum() * 0``), so ``backward()`` works and gradients are 0.

Class weights are computed once from the training set's labelled-cell counts (:func:`count_labels`,
:func:`class_weights`). The original SphNet code used ``1/freq`` over *all* cells including empty ones;
sphnet uses labelled cells only (see docs of :func:`class_weights`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from sphnet._checks import as_tensor
from sphnet._types import ArrayLike
from sphnet.errors import ConfigError, InputArrayError

__all__ = [
    "WEIGHT_MODES",
    "SegmentationLoss",
    "class_weights",
    "count_labels",
    "lovasz_grad",
    "lovasz_softmax",
    "weighted_cross_entropy",
]

WeightMode = Literal["inverse", "inverse_sqrt", "log"]
WEIGHT_MODES: tuple[str, ...] = ("inverse", "inverse_sqrt", "log")


# --------------------------------------------------------------------------------------------------
# class weights


def count_labels(labels_iterable: Iterable[ArrayLike], num_classes: int) -> torch.Tensor:
    """Count labels per class over a training set of label grids (or point labels).

    Args:
        labels_iterable: label arrays of any shape (e.g. cell labels `[2b, 2b]`), torch or numpy, integer ids
            in ``0..num_classes-1``; class 0 (ignore / empty) is counted too, :func:`class_weights` skips it.
        num_classes: C.

    Returns:
        counts `[C]` int64 on the CPU, ``counts[c] = #{entries with label c}``.

    Raises:
        InputArrayError: an array is not integer, or holds ids outside ``0..C-1``.
    """
    if num_classes < 1:
        raise ConfigError(f"num_classes: expected a positive integer, got {num_classes!r}")
    counts = torch.zeros(num_classes, dtype=torch.int64)
    for i, labels in enumerate(labels_iterable):
        t = as_tensor(labels, f"labels[{i}]", sequences=True)
        if t.is_floating_point() or t.is_complex() or t.dtype == torch.bool:
            raise InputArrayError(f"labels[{i}]: expected integer class ids, got dtype {t.dtype}")
        t = t.reshape(-1).to(torch.int64)
        if t.numel() == 0:
            continue
        lo, hi = int(t.min()), int(t.max())
        if lo < 0 or hi >= num_classes:
            raise InputArrayError(
                f"labels[{i}]: expected class ids in 0..{num_classes - 1}, got values in {lo}..{hi}"
            )
        counts += torch.bincount(t, minlength=num_classes).cpu()
    return counts


def class_weights(
    counts: ArrayLike | Sequence[int],
    mode: WeightMode = "inverse",
    eps: float = 0.0,
    ignore_index: int = 0,
) -> torch.Tensor:
    """Per-class loss weights from labelled-cell counts; ``weight[ignore_index] = 0``.

    With ``f_c = n_c / sum_{k != ignore} n_k`` the fraction of *labelled* cells of class c (empty and ignored
    cells are not in the denominator, unlike the original code), the raw weights are

    - ``"inverse"``:      ``w_c = 1 / (f_c + eps)``          (original SphNet code: eps = 0; RangeNet++ /
      SalsaNext code: eps = 0.001, which caps the weight of very rare classes)
    - ``"inverse_sqrt"``: ``w_c = 1 / sqrt(f_c + eps)``      (SalsaNext paper's stated formula)
    - ``"log"``:          ``w_c = 1 / ln(1.02 + f_c + eps)`` (ENet; bounded by 1/ln 1.02 ~= 50.5)

    and the weights are then normalised so that their mean over the present classes (``n_c > 0``,
    ``c != ignore``) is 1. The scale does not change :func:`weighted_cross_entropy` (a weighted *mean*), only
    the readability of the numbers. A class with ``n_c = 0`` gets weight 0 (it cannot be a target anyway) and
    a ``UserWarning`` names it.

    Example: counts ``[900, 10, 30]`` (ignore, a, b), inverse: f = [0.25, 0.75], raw w = [4, 4/3],
    normalised w = [0, 1.5, 0.5].

    Args:
        counts: `[C]` non-negative counts per class (``count_labels``), index ``ignore_index`` is not used.
        mode: one of ``"inverse"``, ``"inverse_sqrt"``, ``"log"``.
        eps: non-negative smoothing added to ``f_c`` (see formulas).
        ignore_index: the class whose weight is 0 and whose count is skipped.

    Returns:
        weights `[C]` float32 (CPU).

    Raises:
        ConfigError: unknown mode or negative eps.
        InputArrayError: counts not 1-D, negative, or no labelled cell at all.
    """
    if mode not in WEIGHT_MODES:
        raise ConfigError(f"class weight mode: expected one of {list(WEIGHT_MODES)}, got {mode!r}")
    if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps >= 0):
        raise ConfigError(f"class weight eps: expected a finite number >= 0, got {eps!r}")
    n = as_tensor(counts, "counts", sequences=True).to(device="cpu", dtype=torch.float64)
    if n.ndim != 1 or n.numel() < 2:
        raise InputArrayError(f"counts: expected shape [C] with C >= 2, got {list(n.shape)}")
    if not bool(torch.isfinite(n).all()) or bool((n < 0).any()):
        raise InputArrayError(f"counts: expected finite non-negative counts, got {n.tolist()}")
    num_classes = n.numel()
    if not 0 <= ignore_index < num_classes:
        raise ConfigError(f"ignore_index: expected 0..{num_classes - 1}, got {ignore_index!r}")

    real = torch.ones(num_classes, dtype=torch.bool)
    real[ignore_index] = False
    total = n[real].sum()
    if total <= 0:
        raise InputArrayError(
            f"counts: no labelled cell in any class other than {ignore_index} (counts {n.tolist()}); "
            "class weights need labelled training data"
        )
    present = real & (n > 0)
    absent = [c for c in range(num_classes) if real[c] and not present[c]]
    if absent:
        warnings.warn(
            f"class weights: classes {absent} have no labelled cell in the training counts; weight 0",
            UserWarning,
            stacklevel=2,
        )
    f = n / total
    if mode == "inverse":
        raw = 1.0 / (f + eps)
    elif mode == "inverse_sqrt":
        raw = 1.0 / torch.sqrt(f + eps)
    else:
        raw = 1.0 / torch.log(1.02 + f + eps)
    w = torch.where(present, raw, torch.zeros_like(raw))
    w = w / w[present].mean()
    return w.to(torch.float32)


# --------------------------------------------------------------------------------------------------
# losses


def _compute_dtype(x: torch.Tensor) -> torch.Tensor:
    # half precision (autocast) is promoted; float64 stays float64 (exact tests, gradcheck)
    return x if x.dtype == torch.float64 else x.float()


def _check_pair(scores: torch.Tensor, target: torch.Tensor, name: str) -> torch.Tensor:
    if not isinstance(scores, torch.Tensor) or not isinstance(target, torch.Tensor):
        raise InputArrayError(f"{name} and target: expected torch.Tensors")
    if scores.ndim < 2 or target.shape != scores.shape[:1] + scores.shape[2:]:
        raise InputArrayError(
            f"{name} [batch, class, ...] and target [batch, ...]: shapes do not match, got "
            f"{list(scores.shape)} and {list(target.shape)}"
        )
    if target.is_floating_point() or target.is_complex() or target.dtype == torch.bool:
        raise InputArrayError(f"target: expected integer class ids, got dtype {target.dtype}")
    return target.to(torch.int64)


def _check_target_range(target: torch.Tensor, num_classes: int, ignore_index: int) -> None:
    if target.numel() == 0:
        return
    bad = (target < 0) | (target >= num_classes)
    bad &= target != ignore_index
    if bool(bad.any()):
        value = int(target[bad][0])
        raise InputArrayError(
            f"target: expected class ids in 0..{num_classes - 1} (or ignore {ignore_index}), found {value}"
        )


def weighted_cross_entropy(
    logits: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor | Sequence[float] | None = None,
    ignore_index: int = 0,
    focal_gamma: float = 0.0,
    weight_target: torch.Tensor | None = None,
) -> torch.Tensor:
    """Class-weighted cross-entropy, a weighted mean over the labelled cells of the batch.

    ``L = sum_i w_{k_i} * (1 - p_i)^gamma * (-log p_i) / sum_i w_{k_i}``, p_i = softmax(z_i)_{y_i}, over cells
    i with ``y_i != ignore``, where k_i is the cell's weight class: its class y_i unless ``weight_target``
    names another. gamma = 0 (the default) and k = y is the reduction of ``torch.nn.functional.cross_entropy(
    weight=w, ignore_index=...)``, gamma > 0 the focal loss (Lin et al., "Focal loss for dense object
    detection", ICCV 2017), which leaves the cells the network already gets right out of the sum. When no cell
    is labelled, or all labelled cells have weight 0, the loss is 0 (``logits.sum() * 0``) instead of NaN.

    Args:
        logits: `[batch, class, H, W]` raw scores.
        target: `[batch, H, W]` integer class ids.
        weights: `[K]` weights per weight class (None: 1 for every cell); K = class without
            ``weight_target``, K >= class with it.
        ignore_index: target id to skip.
        focal_gamma: gamma >= 0.
        weight_target: `[batch, H, W]` weight class ids 0..K-1 (None: ``target``), e.g. a raw class that
            scores as its class but is weighed by its own frequency (:class:`SegmentationLoss`).

    Returns:
        scalar loss (float32; float64 for float64 input).
    """
    target = _check_pair(logits, target, "logits")
    num_classes = logits.shape[1]
    _check_target_range(target, num_classes, ignore_index)
    focal_gamma = _check_focal_gamma(focal_gamma)
    log_p = F.log_softmax(_compute_dtype(logits), dim=1)
    if weights is None:
        w = torch.ones(num_classes, dtype=log_p.dtype, device=logits.device)
    else:
        w = as_tensor(weights, "weights", sequences=True).to(device=logits.device, dtype=log_p.dtype)
        if w.ndim != 1 or (w.shape[0] != num_classes if weight_target is None else w.shape[0] < num_classes):
            want = f"[{num_classes}]" if weight_target is None else f"[K] with K >= {num_classes}"
            raise InputArrayError(f"weights: expected shape {want}, got {list(w.shape)}")
    valid = target != ignore_index
    safe_target = torch.where(valid, target, torch.zeros_like(target))
    if weight_target is None:
        weight_class = safe_target
    else:
        weight_class = _check_pair(logits, weight_target, "logits").to(target.device)
        _check_target_range(weight_class, w.shape[0], ignore_index)
        weight_class = torch.where(valid, weight_class, torch.zeros_like(weight_class))
    # -log p of the target class per cell, [batch, H, W]
    nll = -log_p.gather(1, safe_target.unsqueeze(1)).squeeze(1)
    cell_w = w[weight_class] * valid.to(log_p.dtype)
    focal = (-torch.expm1(-nll)).pow(focal_gamma) if focal_gamma else 1.0  # (1 - p)^gamma, exact near p = 1
    numerator = (cell_w * focal * nll).sum()
    denominator = cell_w.sum()
    # no host sync: a zero denominator selects the graph-connected zero
    zero = log_p.sum() * 0.0
    return torch.where(denominator > 0, numerator / denominator.clamp_min(1e-30), zero)


def _check_focal_gamma(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise ConfigError(f"focal_gamma: expected a finite number >= 0, got {value!r}")
    return float(value)


def lovasz_grad(gt_sorted: torch.Tensor) -> torch.Tensor:
    """Gradient of the Lovász extension of the Jaccard loss w.r.t. errors sorted in decreasing order.

    For a column g (ground-truth indicator of one class, ordered by decreasing error), with
    ``G = sum g``, ``I_k = G - sum_{j<=k} g_j``, ``U_k = G + sum_{j<=k} (1 - g_j)``, ``J_k = 1 - I_k / U_k``
    (the Jaccard loss of the set of the k largest errors), the gradient is ``d_1 = J_1``,
    ``d_k = J_k - J_{k-1}``.

    Args:
        gt_sorted: `[P]` or `[P, K]` float 0/1, one column per class.

    Returns:
        `[P]` or `[P, K]` float, same shape.
    """
    g = gt_sorted
    total = g.sum(dim=0)
    intersection = total - g.cumsum(dim=0)
    union = total + (1.0 - g).cumsum(dim=0)  # >= 1 for every k >= 1
    jaccard = 1.0 - intersection / union
    grad = jaccard.clone()
    grad[1:] = jaccard[1:] - jaccard[:-1]
    return grad


def lovasz_softmax(
    probs: torch.Tensor,
    target: torch.Tensor,
    classes: Literal["present", "all"] | Sequence[int] = "present",
    ignore_index: int = 0,
) -> torch.Tensor:
    """Lovász-softmax loss (Berman et al., CVPR 2018) over all labelled cells of the batch.

    For each considered class c, over the P cells with ``y_i != ignore`` of the whole batch (not per image):
    errors ``m_i = |[y_i = c] - p_i(c)|``, sorted decreasingly (permutation pi), and
    ``L_c = sum_k m_{pi_k} * lovasz_grad([y = c]_pi)_k``, the Lovász extension of the Jaccard loss of class c
    evaluated at m. The loss is the mean of ``L_c`` over the considered classes.

    Args:
        probs: `[batch, class, H, W]` class probabilities (softmax of the logits, not logits).
        target: `[batch, H, W]` integer class ids.
        classes: ``"present"`` (classes other than ignore that occur in the batch's labelled cells; the
            paper's choice), ``"all"`` (every class other than ignore), or an explicit list of class ids.
        ignore_index: target id to skip; never a considered class.

    Returns:
        scalar loss (float32; float64 for float64 input); 0 connected to the graph (``probs.sum() * 0``)
        when no cell is labelled or no class is considered.
    """
    target = _check_pair(probs, target, "probs")
    num_classes = probs.shape[1]
    _check_target_range(target, num_classes, ignore_index)
    probs = _compute_dtype(probs)
    zero = probs.sum() * 0.0
    # [batch, class, ...] -> [P_all, class]
    flat_p = probs.movedim(1, -1).reshape(-1, num_classes)
    flat_t = target.reshape(-1)
    valid = flat_t != ignore_index
    if not bool(valid.any()):
        return zero
    p = flat_p[valid]  # [P, class]
    t = flat_t[valid]  # [P]

    if isinstance(classes, str):
        if classes == "present":
            selected = torch.bincount(t, minlength=num_classes) > 0
        elif classes == "all":
            selected = torch.ones(num_classes, dtype=torch.bool, device=p.device)
        else:
            raise ConfigError(f"lovasz classes: expected 'present', 'all' or a list of ids, got {classes!r}")
    else:
        ids = [int(c) for c in classes]
        if any(not 0 <= c < num_classes for c in ids):
            raise ConfigError(f"lovasz classes: expected ids in 0..{num_classes - 1}, got {ids}")
        selected = torch.zeros(num_classes, dtype=torch.bool, device=p.device)
        selected[ids] = True
    if 0 <= ignore_index < num_classes:
        selected[ignore_index] = False
    class_ids = selected.nonzero().flatten()
    if class_ids.numel() == 0:
        return zero

    # all considered classes at once: one column per class, [P, K]
    fg = (t.unsqueeze(1) == class_ids.unsqueeze(0)).to(p.dtype)
    errors = (fg - p[:, class_ids]).abs()
    errors_sorted, order = torch.sort(errors, dim=0, descending=True)
    fg_sorted = fg.gather(0, order)
    # the Lovász gradient is piecewise constant in the errors: no gradient through the sort
    per_class = (errors_sorted * lovasz_grad(fg_sorted)).sum(dim=0)  # [K]
    return per_class.mean()


class SegmentationLoss(nn.Module):
    """SphNet's loss: ``L = WCE(logits, y; w) + lovasz_weight * LovaszSoftmax(softmax(logits), y)``.

    With ``focal_gamma`` > 0 the cross-entropy is the focal one (:func:`weighted_cross_entropy`).

    Both terms skip cells whose target is ``ignore_index``; Lovász uses the classes present in the batch.

    With ``weight_classes`` (``loss.own_weight_classes``: raw classes weighed apart) targets may also hold
    the ids C .. C + J - 1 (C = class channels): target C + j scores as class ``weight_classes[j]`` in both
    terms and weighs ``weights[C + j]`` in the cross-entropy, so that, say, tree trunks (class vegetation)
    weigh by their own frequency rather than by that of the canopy around them.

    Args:
        weights: `[class]` per-class CE weights (:func:`class_weights`), `[class + J]` with
            ``weight_classes``, or None for uniform weights.
        lovasz_weight: factor of the Lovász term (paper: 1).
        ce_weight: factor of the cross-entropy term (paper: 1).
        ignore_index: the ignored target id.
        focal_gamma: the cross-entropy's focal exponent (paper: 0, plain cross-entropy).
        weight_classes: `[J]` the class each extra weight class scores as (None or empty: none).

    ``forward(logits [batch, class, H, W], target [batch, H, W]) -> (total, {"cross_entropy": ..., "lovasz":
    ...})``; the parts are detached scalars for logging, ``total`` carries the gradient.
    """

    weights: torch.Tensor | None

    def __init__(
        self,
        weights: ArrayLike | Sequence[float] | None = None,
        lovasz_weight: float = 1.0,
        ce_weight: float = 1.0,
        ignore_index: int = 0,
        focal_gamma: float = 0.0,
        weight_classes: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        for name, value in (("lovasz_weight", lovasz_weight), ("ce_weight", ce_weight)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name}: expected a finite number >= 0, got {value!r}")
        if weights is None:
            self.register_buffer("weights", None)
        else:
            w = as_tensor(weights, "weights", sequences=True).detach().to(torch.float32).clone()
            if w.ndim != 1:
                raise InputArrayError(f"weights: expected shape [C], got {list(w.shape)}")
            self.register_buffer("weights", w)
        self.lovasz_weight = float(lovasz_weight)
        self.ce_weight = float(ce_weight)
        self.ignore_index = int(ignore_index)
        self.focal_gamma = _check_focal_gamma(focal_gamma)
        extra = [] if weight_classes is None else list(weight_classes)
        if any(isinstance(c, bool) or not isinstance(c, int) or c < 0 for c in extra):
            raise ConfigError(f"weight_classes: expected class ids >= 0, got {extra!r}")
        # weight class -> the class it scores as: identity on 0 .. C - 1, then weight_classes
        fold = None
        if extra:
            c = -1 if self.weights is None else self.weights.shape[0] - len(extra)
            if max(extra) >= c:
                got = None if self.weights is None else list(self.weights.shape)
                raise ConfigError(
                    f"weight_classes {extra}: expected weights [C + {len(extra)}] with every class id below "
                    f"C, got weights {got}"
                )
            fold = torch.cat([torch.arange(c), torch.tensor(extra, dtype=torch.int64)])
        self.weight_classes = tuple(extra)
        self.register_buffer("fold", fold, persistent=False)

    def forward(
        self, logits: torch.Tensor, target: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        weight_target = None
        if self.fold is not None:
            weight_target = _check_pair(logits, target, "logits")
            classes = self.fold.shape[0] - len(self.weight_classes)
            if logits.shape[1] != classes:
                raise InputArrayError(
                    f"logits: expected {classes} class channels (the weights' C), got {logits.shape[1]}"
                )
            # clamped for the lookup only: weighted_cross_entropy checks the range of weight_target itself
            folded = self.fold[weight_target.clamp(0, self.fold.shape[0] - 1)]
            target = torch.where(weight_target == self.ignore_index, self.ignore_index, folded)
        ce = weighted_cross_entropy(
            logits,
            target,
            self.weights,
            ignore_index=self.ignore_index,
            focal_gamma=self.focal_gamma,
            weight_target=weight_target,
        )
        if self.lovasz_weight > 0:
            lov = lovasz_softmax(
                torch.softmax(_compute_dtype(logits), dim=1),
                target,
                classes="present",
                ignore_index=self.ignore_index,
            )
        else:
            lov = torch.zeros((), dtype=ce.dtype, device=logits.device)
        total = self.ce_weight * ce + self.lovasz_weight * lov
        return total, {"cross_entropy": ce.detach(), "lovasz": lov.detach()}

    def extra_repr(self) -> str:
        w = None if self.weights is None else [round(float(x), 4) for x in self.weights]
        focal = f", focal_gamma={self.focal_gamma:g}" if self.focal_gamma else ""
        extra = f", weight_classes={list(self.weight_classes)}" if self.weight_classes else ""
        return f"weights={w}, ce_weight={self.ce_weight}, lovasz_weight={self.lovasz_weight}{focal}{extra}"
