"""One interface for both projections: clouds to network inputs (``encode``), logits to labels (``decode``).

The trainer and inference call only these two functions, so SphNet (the SOFT grid of bandwidth b, inputs
`[2, 2b, 2b]` over (beta, alpha)) and the range-image baselines (inputs `[C, H, W]` over (row, column)) share
one code path. Points are `[N, 3]` (x, y, z) in metres in the sensor frame; labels are five-class ids
(0 = ignore). Logits of class 0 exist but class 0 is never a training target, so ``decode`` never predicts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sphnet.errors import InputArrayError
from sphnet.projection import RangeImage, RangeProjection, SphericalProjection, SphericalSample

__all__ = ["Encoded", "Projection", "decode", "encode", "projection_kind"]

Projection = SphericalProjection | RangeProjection


@dataclass(frozen=True, eq=False)
class Encoded:
    """A cloud ready for a network.

    Attributes:
        input: network input `[C, H, W]` float32 (sphere: `[2, 2b, 2b]` normalised range, occupancy).
        target: cell / pixel labels `[H, W]` int64 (0 = ignore or empty), or None without labels.
        sample: what ``decode`` needs to go back to the points (:class:`SphericalSample` or
            :class:`RangeImage`).
    """

    input: torch.Tensor
    target: torch.Tensor | None
    sample: SphericalSample | RangeImage

    @property
    def num_points(self) -> int:
        """N, the number of points of the encoded cloud."""
        s = self.sample
        return int(s.num_points) if isinstance(s, SphericalSample) else int(s.rows.numel())


def projection_kind(projection: Projection) -> str:
    """``"sphere"`` or ``"range_image"`` (the ``kind`` stored in checkpoints)."""
    if isinstance(projection, SphericalProjection):
        return "sphere"
    if isinstance(projection, RangeProjection):
        return "range_image"
    raise InputArrayError(
        f"projection: expected a SphericalProjection or RangeProjection, got {type(projection).__name__}"
    )


def encode(
    projection: Projection,
    points: np.ndarray | torch.Tensor,
    labels: np.ndarray | torch.Tensor | None = None,
    *,
    remission: np.ndarray | torch.Tensor | None = None,
) -> Encoded:
    """Project ``points [N, 3]`` (with optional ``labels [N]``) to a network input and its target.

    Sphere: closest point per SOFT cell (``SphericalProjection``); range image: closest point per pixel
    (``RangeProjection``; ``remission [N]`` feeds a ``remission`` channel). Raises InputArrayError for an
    empty cloud or arrays of the wrong shape.
    """
    kind = projection_kind(projection)
    if labels is not None and isinstance(labels, np.ndarray) and labels.dtype == np.uint8:
        labels = labels.astype(np.int64)
    if kind == "sphere":
        sample = projection(points, labels)  # type: ignore[operator]
        return Encoded(input=sample.grid, target=sample.cell_labels, sample=sample)
    if isinstance(points, np.ndarray | torch.Tensor) and len(points) == 0:
        raise InputArrayError("points: the cloud is empty (shape [0, 3]); at least one point is needed")
    image = projection.project(points, remission=remission, labels=labels)  # type: ignore[union-attr]
    return Encoded(input=image.image, target=image.labels, sample=image)


def decode(projection: Projection, encoded: Encoded, logits: torch.Tensor, knn: bool = False) -> torch.Tensor:
    """Labels `[N]` int64 of the encoded cloud's points from the network's logits `[C, H, W]`.

    Each point takes argmax_{c >= 1} logits[c] at its cell or pixel (class 0 is excluded). With ``knn``,
    the sphere re-labels only the points that lost their cell to a closer point, by a range-weighted kNN
    vote (RangeNet++'s parameters); the range image re-labels every point, as RangeNet++ does.
    """
    if not isinstance(logits, torch.Tensor) or logits.ndim != 3:
        got = list(logits.shape) if isinstance(logits, torch.Tensor) else type(logits).__name__
        raise InputArrayError(f"logits: expected a tensor [C, H, W], got {got}")
    if tuple(logits.shape[1:]) != tuple(encoded.input.shape[1:]):
        raise InputArrayError(
            f"logits: expected spatial shape {list(encoded.input.shape[1:])} (the input's), "
            f"got {list(logits.shape[1:])}"
        )
    if logits.shape[0] < 2:
        raise InputArrayError(f"logits: expected at least 2 classes (0 = ignore), got {logits.shape[0]}")
    scores = logits.detach().float().clone()
    scores[0] = -torch.inf  # never predict 'ignore'
    kind = projection_kind(projection)
    if kind == "sphere":
        if not isinstance(encoded.sample, SphericalSample):
            raise InputArrayError("encoded: was not made by a SphericalProjection")
        return projection.back_project(encoded.sample, scores, knn=bool(knn))  # type: ignore[union-attr]
    if not isinstance(encoded.sample, RangeImage):
        raise InputArrayError("encoded: was not made by a RangeProjection")
    return projection.back_project_labels(encoded.sample, scores, knn=bool(knn))  # type: ignore[union-attr]
