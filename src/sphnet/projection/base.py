"""The projection contract: clouds to network inputs (``encode``) and logits back to one label per point
(``decode``), the same for every projection kind.

A projection maps points `[N, 3]` (x, y, z in metres, sensor frame) onto an image `[H, W]` of cells (the
sphere's SOFT grid over (beta, alpha), or a range image over (row, column)); in every cell the closest point
wins. :class:`Encoded` holds the network input and what going back needs, with the same field names for
every kind; :func:`decode` is shared: each point takes its cell's class, optionally refined by the
range-weighted kNN vote of :mod:`sphnet.projection.knn`. Class 0 (ignore) is never predicted: its logit is
set to -inf before any argmax, here and nowhere else.

Projections register by kind (:func:`register_projection`); checkpoints store ``projection.to_dict()``
(which names the kind) and :func:`projection_from_dict` rebuilds the right class.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import torch

from sphnet._interpolate import bilinear_cells
from sphnet._types import ArrayLike
from sphnet.errors import ConfigError, InputArrayError
from sphnet.projection._spec import InputSpec
from sphnet.projection.knn import KnnParameters, knn_refine_labels

__all__ = [
    "BILINEAR_RANGE_SCALE",
    "DECODERS",
    "DEFAULT_MAX_RANGE",
    "Decoded",
    "Encoded",
    "ImageAxes",
    "Projection",
    "RangeNormalization",
    "SharedDecode",
    "bilinear_neighbours",
    "bilinear_point_scores",
    "cell_classes",
    "decode",
    "list_projections",
    "projection_from_dict",
    "projection_type",
    "range_moments",
    "register_projection",
]


@dataclass(frozen=True)
class RangeNormalization:
    """Affine normalisation of the range channel, r -> (r - mean) / std; travels with the model.

    The defaults are the range statistics that RangeNet++ ships for SemanticKITTI HDL-64 scans
    (mean 12.12 m, std 12.32 m, lidar-bonnetal configs); the trainer measures its own with
    :func:`range_moments` and :meth:`from_moments`.
    """

    mean: float = 12.12
    std: float = 12.32

    def __post_init__(self) -> None:
        if not (isinstance(self.mean, int | float) and math.isfinite(self.mean)):
            raise ConfigError(
                f"range normalization mean: expected a finite number of metres, got {self.mean!r}"
            )
        if not (isinstance(self.std, int | float) and math.isfinite(self.std) and self.std > 0):
            raise ConfigError(
                f"range normalization std: expected a positive number of metres, got {self.std!r}"
            )

    def apply(self, ranges: torch.Tensor) -> torch.Tensor:
        """(r - mean) / std for ranges `[...]` in metres.

        Computed as (r - mean) * (1 / std) with the reciprocal taken in float64: CUDA replaces a division
        by a scalar with this product anyway, so writing it out keeps CPU and CUDA results identical.
        """
        return (ranges - self.mean) * (1.0 / self.std)

    @classmethod
    def from_moments(cls, total: float, total_sq: float, count: int) -> RangeNormalization:
        """mean = total / count, std = sqrt(total_sq / count - mean^2) (population std).

        Raises InputArrayError when ``count`` is 0 or every range is the same (std 0).
        """
        if count <= 0:
            raise InputArrayError("range statistics: no occupied cell in the scans given")
        mean = total / count
        std = math.sqrt(max(total_sq / count - mean * mean, 0.0))
        if not std > 0:
            raise InputArrayError(
                f"range statistics: every occupied cell has the same range ({mean} m); the std is 0 and "
                "cannot normalise"
            )
        return cls(mean=mean, std=std)

    def to_dict(self) -> dict[str, float]:
        """Plain dict for checkpoints and configs."""
        return {"mean": float(self.mean), "std": float(self.std)}

    @classmethod
    def from_dict(cls, data: Mapping[str, float]) -> RangeNormalization:
        """Inverse of :meth:`to_dict`; raises ConfigError on missing or extra keys."""
        if not isinstance(data, Mapping) or set(data) != {"mean", "std"}:
            raise ConfigError(
                f"range normalization: expected a mapping with keys 'mean' and 'std', got {data!r}"
            )
        return cls(mean=float(data["mean"]), std=float(data["std"]))


@dataclass(frozen=True, eq=False)
class Encoded:
    """One cloud as the network sees it, and what :func:`decode` needs to go back to its points.

    Cells are indexed row-major: ``cell = row * W + col`` on an image `[H, W]`. Tensors live on the device
    of the input points.

    Attributes:
        input: network input `[C, H, W]` float32.
        target: cell labels `[H, W]` int64 (the winner's label; 0 = ignore or empty), None without labels.
        occupancy: `[H, W]` bool, the cell holds a point.
        cell_range: `[H, W]` float32 range in metres of each cell's winner, 0 where empty.
        point_cell: `[N]` int64 cell of every point (also of points that lost their cell).
        won_cell: `[N]` bool, the point is its cell's winner.
        point_range: `[N]` float32 range of every point in metres.
        point_uv: `[N, 2]` float32 continuous image coordinates (row, col) of every point, cell (i, j)
            centred at (i, j); for interpolation between cells and for point heads.
        point_input: `[N, C]` float32 every point's own input channels, normalised as ``input`` (what its
            cell would hold if it had won it).
        point_target: `[N]` int64 every point's label under the projection's rules (the sphere: 0 beyond its
            label range, as the cells; 0 beyond the maximum range), None without labels.
        point_in_range: `[N]` bool, the point lies within the projection's maximum range. Points beyond it
            (multipath, sun glare, broken packets: 1e5 m returns) never win a cell, their range is clamped
            to the maximum, and :func:`decode` labels them 0 (no prediction).
    """

    input: torch.Tensor
    target: torch.Tensor | None
    occupancy: torch.Tensor
    cell_range: torch.Tensor
    point_cell: torch.Tensor
    won_cell: torch.Tensor
    point_range: torch.Tensor
    point_uv: torch.Tensor
    point_input: torch.Tensor
    point_target: torch.Tensor | None = None
    point_in_range: torch.Tensor | None = None

    @property
    def num_points(self) -> int:
        """N, the number of points of the encoded cloud."""
        return int(self.point_cell.numel())

    @property
    def image_shape(self) -> tuple[int, int]:
        """(H, W) of the image of cells."""
        return int(self.occupancy.shape[0]), int(self.occupancy.shape[1])

    def point_rows_cols(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(row, col) `[N]` each, the cell of every point."""
        width = self.image_shape[1]
        return self.point_cell // width, self.point_cell % width


@dataclass(frozen=True, eq=False)
class Decoded:
    """Labels from logits: one per point `[N]` and one per cell `[H, W]` (int64, never class 0)."""

    points: torch.Tensor
    cells: torch.Tensor


@dataclass(frozen=True)
class ImageAxes:
    """How to draw the image of a projection: matplotlib extent and labelled ticks of both axes."""

    extent: tuple[float, float, float, float] | None
    x_label: str
    y_label: str
    x_ticks: tuple[float, ...] | None = None
    y_ticks: tuple[float, ...] | None = None


@runtime_checkable
class Projection(Protocol):
    """What every projection offers (the sphere, range images; :func:`register_projection` adds more).

    ``kind`` names the projection in checkpoints and configs; ``knn_relabels`` says which points the kNN
    vote of :func:`decode` re-labels: ``"lost"`` (only points that lost their cell, the sphere) or
    ``"all"`` (every point, as RangeNet++ does on range images).
    """

    kind: ClassVar[str]
    knn_relabels: ClassVar[str]

    @property
    def in_channels(self) -> int:
        """C of the network input `[C, H, W]`."""
        ...

    @property
    def axes(self) -> ImageAxes:
        """How pictures draw the image of cells."""
        ...

    def describe(self) -> str:
        """The geometry in a few words (e.g. ``sphere, bandwidth 32``), for messages and titles."""
        ...

    def encode(
        self, points: ArrayLike, labels: ArrayLike | None = None, *, intensity: ArrayLike | None = None
    ) -> Encoded:
        """Points `[N, 3]` (labels `[N]`, intensity `[N]` optional) -> :class:`Encoded`."""
        ...

    def decode(
        self,
        encoded: Encoded,
        logits: torch.Tensor,
        *,
        method: str = "cell",
        knn: KnnParameters | None = None,
        point_logits: torch.Tensor | None = None,
    ) -> Decoded:
        """Logits `[C, H, W]` of ``encoded`` -> :class:`Decoded` (see :func:`decode`)."""
        ...

    def check_input_spec(self, spec: InputSpec) -> None:
        """Raise ConfigError unless a network with input ``spec`` can read this projection's inputs."""
        ...

    def with_range_normalization(self, normalization: RangeNormalization) -> Projection:
        """A copy whose range channel is normalised by ``normalization``."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Plain dict with ``kind`` and every setting (the input contract travels with the weights)."""
        ...

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Projection:
        """Inverse of :meth:`to_dict` (without the ``kind`` key)."""
        ...

    @classmethod
    def channels_for(cls, options: Mapping[str, Any]) -> int:
        """The input channels a projection built from ``options`` will have (to size the network)."""
        ...

    @classmethod
    def from_options(
        cls, options: Mapping[str, Any], spec: InputSpec, sensors: Sequence[object] = ()
    ) -> Projection:
        """The projection for a network with input ``spec``, from config ``options`` (keys it does not use
        are ignored; None means 'derive it': from ``spec``, or from the training ``sensors``' profiles)."""
        ...


class SharedDecode:
    """The ``decode`` of every projection: :func:`decode` with the class's ``knn_relabels`` rule."""

    knn_relabels: ClassVar[str]

    def decode(
        self,
        encoded: Encoded,
        logits: torch.Tensor,
        *,
        method: str = "cell",
        knn: KnnParameters | None = None,
        point_logits: torch.Tensor | None = None,
    ) -> Decoded:
        """Logits `[C, H, W]` of ``encoded`` -> :class:`Decoded` (:func:`decode`)."""
        return decode(
            encoded, logits, method=method, knn=knn, point_logits=point_logits, knn_relabels=self.knn_relabels
        )


_PROJECTIONS: dict[str, type] = {}


def register_projection(cls: type) -> type:
    """Class decorator: make ``cls`` (with a ``kind`` class attribute) known by its kind."""
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind:
        raise TypeError(f"register_projection: {cls.__name__} has no 'kind' string")
    if kind in _PROJECTIONS:
        raise RuntimeError(f"projection kind '{kind}' is registered twice")
    _PROJECTIONS[kind] = cls
    return cls


def list_projections() -> list[str]:
    """Kinds of all registered projections, sorted."""
    return sorted(_PROJECTIONS)


def projection_type(kind: str) -> type:
    """The projection class registered as ``kind``; ConfigError listing the known kinds otherwise."""
    if kind not in _PROJECTIONS:
        raise ConfigError(f"projection kind: expected one of {', '.join(list_projections())}, got {kind!r}")
    return _PROJECTIONS[kind]


def projection_from_dict(data: Mapping[str, Any]) -> Projection:
    """Rebuild a projection from ``projection.to_dict()``, dispatching on ``data["kind"]``."""
    if not isinstance(data, Mapping) or "kind" not in data:
        raise ConfigError(
            f"projection: expected a mapping with a 'kind' key ({', '.join(list_projections())}), "
            f"got {data!r}"
        )
    rest = {k: v for k, v in data.items() if k != "kind"}
    return projection_type(str(data["kind"])).from_dict(rest)


def cell_classes(logits: torch.Tensor) -> torch.Tensor:
    """Class of every cell `[H, W]` int64 from logits `[C, H, W]`: argmax over c >= 1 (first maximum wins).

    Class 0 (ignore) exists as a logit but is never a training target, so it is never predicted.
    """
    if not isinstance(logits, torch.Tensor) or logits.ndim != 3:
        got = list(logits.shape) if isinstance(logits, torch.Tensor) else type(logits).__name__
        raise InputArrayError(f"logits: expected a tensor [C, H, W], got {got}")
    if logits.shape[0] < 2:
        raise InputArrayError(f"logits: expected at least 2 classes (0 = ignore), got {logits.shape[0]}")
    return _argmax_channels(logits.detach()[1:].float()) + 1


def _argmax_channels(scores: torch.Tensor) -> torch.Tensor:
    """torch.argmax(scores, dim=0) for scores `[C, H, W]` (first maximum wins), via fast reductions.

    argmax over a leading dimension takes a slow path on the CPU; amax does not. first = C - max_c (C - c)
    over the channels c that reach the maximum.
    """
    best = scores.amax(dim=0)
    channels = scores.shape[0]
    if channels > 255 or bool(torch.isnan(best).any()):
        return scores.argmax(dim=0)
    rank = torch.arange(channels, 0, -1, device=scores.device).to(torch.uint8)[:, None, None]  # C - c
    reached = (scores == best).to(torch.uint8).mul_(rank)
    return channels - reached.amax(dim=0).to(torch.int64)


DECODERS = ("cell", "knn", "bilinear", "head")
"""How :func:`decode` labels the points: their cell's class, the kNN vote, range-gated bilinear
interpolation, or a learned point head's logits."""

DEFAULT_MAX_RANGE = 300.0
"""Metres: points farther than this are not measurements of a LiDAR (well beyond any sensor's range)."""

BILINEAR_RANGE_SCALE = 1.0
"""Metres: the range gate exp(-|r_cell - r_point| / scale) of :func:`bilinear_point_scores`."""


def decode(
    encoded: Encoded,
    logits: torch.Tensor,
    *,
    method: str = "cell",
    knn: KnnParameters | None = None,
    point_logits: torch.Tensor | None = None,
    knn_relabels: str = "lost",
) -> Decoded:
    """Labels of the encoded cloud's points and cells from the network's logits `[C, H, W]`.

    cells = :func:`cell_classes` (logits), and the points by ``method``:

    - ``"cell"``: every point takes its cell's class;
    - ``"knn"``: then the points named by ``knn_relabels`` (``"lost"``: those that lost their cell to a
      closer point; ``"all"``: every point) are re-labelled by the range-weighted kNN vote of
      :func:`sphnet.projection.knn.knn_refine_labels` over the winners' ranges (``knn`` parameters,
      RangeNet++'s by default), columns wrapping around;
    - ``"bilinear"``: argmax over c >= 1 of :func:`bilinear_point_scores` (range-gated interpolation);
    - ``"head"``: argmax over c >= 1 of a point head's ``point_logits`` `[N, C]`.

    Points beyond the projection's maximum range (``encoded.point_in_range`` False) get 0: they were never
    measured, so there is no prediction for them.
    """
    decoded = _decode_points(
        encoded, logits, method=method, knn=knn, point_logits=point_logits, knn_relabels=knn_relabels
    )
    if encoded.point_in_range is not None:
        decoded.points.masked_fill_(~encoded.point_in_range.to(decoded.points.device), 0)
    return decoded


def _decode_points(
    encoded: Encoded,
    logits: torch.Tensor,
    *,
    method: str = "cell",
    knn: KnnParameters | None = None,
    point_logits: torch.Tensor | None = None,
    knn_relabels: str = "lost",
) -> Decoded:
    """The labels of :func:`decode`, without the maximum-range rule."""
    if not isinstance(encoded, Encoded):
        raise InputArrayError(f"encoded: expected an Encoded cloud, got {type(encoded).__name__}")
    if method not in DECODERS:
        raise ConfigError(f"decoder: expected one of {', '.join(DECODERS)}, got {method!r}")
    cells = cell_classes(logits)
    if tuple(cells.shape) != encoded.image_shape:
        raise InputArrayError(
            f"logits: expected spatial shape {list(encoded.image_shape)} (the input's), "
            f"got {list(logits.shape[1:])}"
        )
    device = cells.device
    point_cell = encoded.point_cell.to(device)
    if method == "head":
        if point_logits is None or point_logits.shape != (encoded.num_points, logits.shape[0]):
            got = None if point_logits is None else list(point_logits.shape)
            raise InputArrayError(
                f"point_logits: the 'head' decoder needs [{encoded.num_points}, {logits.shape[0]}], got {got}"
            )
        return Decoded(points=point_logits.detach()[:, 1:].float().argmax(dim=1) + 1, cells=cells)
    if method == "bilinear":
        scores = bilinear_point_scores(encoded, logits.detach().float().softmax(dim=0))
        return Decoded(points=scores[:, 1:].argmax(dim=1) + 1, cells=cells)
    points = cells.reshape(-1).index_select(0, point_cell)
    if method == "cell":
        return Decoded(points=points, cells=cells)
    params = KnnParameters() if knn is None else knn
    if not isinstance(params, KnnParameters):
        raise ConfigError(f"knn: expected KnnParameters or None, got {type(knn).__name__}")
    if knn_relabels == "lost":
        chosen = torch.nonzero(~encoded.won_cell.to(device)).squeeze(1)
        if chosen.numel() == 0:
            return Decoded(points=points, cells=cells)
    elif knn_relabels == "all":
        chosen = None
    else:
        raise ConfigError(f"knn_relabels: expected 'lost' or 'all', got {knn_relabels!r}")
    width = encoded.image_shape[1]
    query_cell = point_cell if chosen is None else point_cell[chosen]
    query_range = encoded.point_range.to(device)
    query_range = query_range if chosen is None else query_range[chosen]
    refined = knn_refine_labels(
        encoded.cell_range.to(device),
        cells,
        query_cell // width,
        query_cell % width,
        query_range,
        int(logits.shape[0]),
        k=params.k,
        window=params.window,
        sigma=params.sigma,
        cutoff=params.cutoff,
        wrap_columns=True,
    )
    if chosen is None:
        return Decoded(points=refined, cells=cells)
    points[chosen] = refined
    return Decoded(points=points, cells=cells)


def bilinear_neighbours(encoded: Encoded) -> tuple[torch.Tensor, torch.Tensor]:
    """The 4 cells around every point and their bilinear weights (cells `[N, 4]` int64, weights `[N, 4]`),
    by :func:`sphnet._interpolate.bilinear_cells` on the point coordinates (columns wrap around: both
    shipped projections span 360 deg of azimuth)."""
    return bilinear_cells(encoded.point_uv, *encoded.image_shape)


def bilinear_point_scores(
    encoded: Encoded, cell_scores: torch.Tensor, range_scale: float = BILINEAR_RANGE_SCALE
) -> torch.Tensor:
    """Scores `[N, C]` of every point: its 4 surrounding cells' scores `[C, H, W]`, range-gated.

    s_p = sum_i w_i g_i s_i / sum_i w_i g_i over the occupied cells i among the point's 4 bilinear
    neighbours (:func:`bilinear_neighbours`), g_i = exp(-|r_i - r_p| / range_scale): cells whose closest
    point lies at another range (a wall behind a pole, the ground beside a car) count less. A point whose
    gates all underflow takes its own cell's scores.
    """
    cells, weights = bilinear_neighbours(encoded)
    device = cell_scores.device
    cells, weights = cells.to(device), weights.to(device)
    cell_range = encoded.cell_range.to(device).reshape(-1)[cells]
    occupied = encoded.occupancy.to(device).reshape(-1)[cells]
    gate = torch.exp(-(cell_range - encoded.point_range.to(device)[:, None]).abs() / range_scale)
    w = weights * gate * occupied
    total = w.sum(dim=1, keepdim=True)
    own = encoded.point_cell.to(device)
    flat = cell_scores.reshape(cell_scores.shape[0], -1)
    mixed = torch.einsum("nk,cnk->nc", w, flat[:, cells]) / total.clamp_min(1e-30)
    return torch.where(total > 0, mixed, flat[:, own].T)


def range_moments(encoded: Encoded) -> tuple[float, float, int]:
    """(sum r, sum r^2, count) over the occupied cells of one encoded cloud, in float64.

    These are the ranges the network's range channel sees; :meth:`RangeNormalization.from_moments` turns
    the sums over a training set into its normalisation.
    """
    r = encoded.cell_range[encoded.occupancy].to(torch.float64)
    return float(r.sum()), float((r * r).sum()), int(r.numel())


def check_max_range(max_range: float) -> float:
    """``float(max_range)`` for a positive finite number of metres; ConfigError otherwise."""
    if not (
        isinstance(max_range, int | float) and not isinstance(max_range, bool) and 0 < max_range < math.inf
    ):
        raise ConfigError(f"max_range: expected a positive finite number of metres, got {max_range!r}")
    return float(max_range)


def max_range_option(options: Mapping[str, Any]) -> float:
    """The config's ``max_range`` in metres (:data:`DEFAULT_MAX_RANGE` where absent or None); ConfigError
    naming the key for anything but a positive finite number (0 does not mean the default)."""
    value = options.get("max_range")
    if value is None:
        return DEFAULT_MAX_RANGE
    try:
        return check_max_range(value)
    except ConfigError:
        raise ConfigError(
            f"config key 'projection.max_range': expected a positive finite number of metres, got {value!r}"
        ) from None


def check_labels(labels: ArrayLike, num_points: int, device: torch.device) -> torch.Tensor:
    """Validated int64 tensor `[N]` of non-negative class ids on ``device`` (numpy or torch input)."""
    if isinstance(labels, np.ndarray):
        if labels.dtype.kind not in "iu":
            raise InputArrayError(f"labels: expected an integer array [N], got dtype {labels.dtype}")
        tensor = torch.from_numpy(np.ascontiguousarray(labels, dtype=np.int64))
    elif isinstance(labels, torch.Tensor):
        if labels.dtype.is_floating_point or labels.dtype.is_complex or labels.dtype == torch.bool:
            raise InputArrayError(f"labels: expected an integer tensor [N], got dtype {labels.dtype}")
        tensor = labels.detach().to(torch.int64)
    else:
        raise InputArrayError(
            f"labels: expected a numpy array or torch tensor [N], got {type(labels).__name__}"
        )
    if tensor.ndim != 1 or tensor.shape[0] != num_points:
        raise InputArrayError(
            f"labels: expected shape [{num_points}] (one per point), got {list(tensor.shape)}"
        )
    if tensor.numel() and int(tensor.min()) < 0:
        raise InputArrayError(f"labels: expected non-negative class ids, got minimum {int(tensor.min())}")
    return tensor.to(device)
