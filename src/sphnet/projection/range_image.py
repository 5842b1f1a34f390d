"""Range-image projection of point clouds and back-projection of per-pixel results to the points.

Conventions (those of lidar-bonnetal's ``LaserScan.do_range_projection``, used by RangeNet++,
SalsaNext, 3D-MiniNet and the PyTorch SqueezeSeg ports):

* Sensor frame, right-handed, z up, +x forward, +y left; lengths in metres, angles in radians
  inside and degrees in the public field-of-view arguments.
* Per point ``r = ||p||``, ``yaw = -atan2(y, x)``, ``pitch = asin(z / r)``.
* Column ``u = floor(0.5 * (yaw / pi + 1) * W)``: column 0 looks straight backwards, +x (forward)
  is the centre column ``W / 2`` and +y (left) lies in the left half.
* Row ``v = floor((fov_up - pitch) / (fov_up - fov_down) * H)``: row 0 is the top (``fov_up``).
  This equals the reference's ``(1 - (pitch + |fov_down|) / (|fov_up| + |fov_down|)) * H`` whenever
  ``fov_up >= 0 >= fov_down`` (every shipped configuration) and stays right when both limits lie on
  one side of the horizon. Rows are uniform in pitch, so a real sensor with non-uniform beams leaves
  some rows empty and shares others.
* Both indices are clamped, ``u`` to ``[0, W - 1]`` and ``v`` to ``[0, H - 1]``: points above
  ``fov_up`` or below ``fov_down`` are *not* discarded but land in the first or last row, as in the
  reference.
* The closest point wins a pixel (the reference writes points in order of decreasing range); ties in
  range go to the lowest point index, so the result is the same on every device.
* Every point keeps its pixel ``(rows[i], cols[i])``, also when it lost the pixel to a closer point;
  back-projection without post-processing gives each point the value of its pixel.
* Network input: the chosen channels out of ``range, x, y, z, intensity`` (lidar-bonnetal calls the last
  one remission; the name is accepted), normalised as
  ``(value - mean) / std`` and then multiplied by the mask, so empty pixels are 0. Default statistics
  are lidar-bonnetal's HDL-64 values (:data:`BONNETAL_MEAN`, :data:`BONNETAL_STD`).
* Deliberate difference: ``mask`` is ``point_index >= 0``; the reference uses ``> 0`` and so treats
  the pixel won by point 0 as empty.

Convention example: with ``H=64, W=2048, fov_up=3, fov_down=-25`` the point ``(10, 0, 0)`` lands in
row ``floor(3 / 28 * 64) = 6`` and column ``1024``.

Everything is computed with torch, angles in float64, so CPU and CUDA give the same pixels except for a
point within float64 rounding (~1e-16 relative) of a pixel edge; the winner per pixel is a deterministic
scatter-min. Numpy arrays are accepted; results are torch tensors on the device of ``points``.

:meth:`RangeProjection.encode` (the projection contract) rounds coordinates to float32 first, as the file
readers and the sphere do, so one cloud gives the same :class:`~sphnet.projection.base.Encoded` whether it
arrives as float64 or float32 (the pure functions :func:`project_points` and :func:`pixel_coordinates`
keep the input's precision). It refuses points at the origin (range 0), as the sphere does: a range of 0
is the empty-cell sentinel of ``Encoded`` and no measurement.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from sphnet._checks import as_tensor
from sphnet._types import ArrayLike
from sphnet.errors import ConfigError, InputArrayError
from sphnet.projection._spec import InputSpec
from sphnet.projection.base import (
    DEFAULT_MAX_RANGE,
    Encoded,
    ImageAxes,
    RangeNormalization,
    SharedDecode,
    check_max_range,
    max_range_option,
    register_projection,
)

__all__ = [
    "BONNETAL_MEAN",
    "BONNETAL_STD",
    "CHANNELS",
    "RangeImage",
    "RangeProjection",
    "largest_field_of_view",
    "pixel_coordinates",
    "project_points",
]

CHANNELS: tuple[str, ...] = ("range", "x", "y", "z", "intensity")
"""Channel names a range image can carry, in lidar-bonnetal's order."""

_RANGE = RangeNormalization()  # lidar-bonnetal's range statistics are the default range normalisation
BONNETAL_MEAN: Mapping[str, float] = {
    "range": _RANGE.mean,
    "x": 10.88,
    "y": 0.23,
    "z": -1.04,
    "intensity": 0.21,
}
"""lidar-bonnetal's per-channel means for SemanticKITTI (HDL-64); metres, intensity unitless."""

BONNETAL_STD: Mapping[str, float] = {"range": _RANGE.std, "x": 11.47, "y": 6.91, "z": 0.86, "intensity": 0.16}
"""lidar-bonnetal's per-channel standard deviations for SemanticKITTI (HDL-64)."""


@dataclass(frozen=True, eq=False)
class RangeImage:
    """A projected scan. ``H, W`` = image height and width, ``N`` = number of points, ``C`` = channels.

    Attributes:
        image: network input ``[C, H, W]`` float32, normalised channels times mask (0 where empty).
        channels: names of the channels of ``image``, in order.
        range: range of the winning point ``[H, W]`` float32, metres, -1 where empty.
        xyz: coordinates of the winning point ``[H, W, 3]`` float32, -1 where empty.
        intensity: intensity of the winning point ``[H, W]`` float32, -1 where empty; None if not given.
        point_index: index of the winning point ``[H, W]`` int64, -1 where empty.
        mask: pixel holds a point ``[H, W]`` bool.
        labels: label of the winning point ``[H, W]`` int64, 0 where empty; None if not given.
        rows: row of every point ``[N]`` int64 (also for points that lost their pixel).
        cols: column of every point ``[N]`` int64.
        point_range: range of every point ``[N]`` float32, metres.
        point_uv: continuous (row, col) of every point ``[N, 2]`` float32, pixel (i, j) centred at (i, j).
        point_input: every point's own input channels ``[N, C]`` float32, normalised as ``image``.
        point_labels: label of every point ``[N]`` int64 (0 beyond the maximum range); None if not given.
        point_in_range: the point lies within the maximum range ``[N]`` bool (only those win pixels).
    """

    image: torch.Tensor
    channels: tuple[str, ...]
    range: torch.Tensor
    xyz: torch.Tensor
    intensity: torch.Tensor | None
    point_index: torch.Tensor
    mask: torch.Tensor
    labels: torch.Tensor | None
    rows: torch.Tensor
    cols: torch.Tensor
    point_range: torch.Tensor
    point_uv: torch.Tensor
    point_input: torch.Tensor
    point_labels: torch.Tensor | None
    point_in_range: torch.Tensor


def _check_geometry(height: int, width: int, fov_up_deg: float, fov_down_deg: float) -> None:
    if not (isinstance(height, int) and height > 0 and isinstance(width, int) and width > 0):
        raise ConfigError(f"range image height/width: expected positive integers, got {height!r} x {width!r}")
    if not (-90.0 <= fov_down_deg < fov_up_deg <= 90.0):
        raise ConfigError(
            f"range image fov_up/fov_down: expected -90 <= fov_down < fov_up <= 90 degrees, "
            f"got fov_up={fov_up_deg!r}, fov_down={fov_down_deg!r}"
        )


def _check_channels(channels: Sequence[str]) -> tuple[str, ...]:
    channels = tuple("intensity" if c == "remission" else c for c in channels)  # lidar-bonnetal's name
    unknown = [c for c in channels if c not in CHANNELS]
    if unknown or not channels or len(set(channels)) != len(channels):
        raise ConfigError(
            f"range image channels: expected distinct names out of {list(CHANNELS)}, got {list(channels)}"
        )
    return channels


def _check_points(points: ArrayLike) -> torch.Tensor:
    pts = as_tensor(points, "points")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputArrayError(f"points: expected shape [N, 3], got {list(pts.shape)}")
    if not pts.is_floating_point():
        pts = pts.to(torch.float32)
    finite = torch.isfinite(pts).all(dim=1)
    if not bool(finite.all()):
        bad = (~finite).nonzero().flatten()
        raise InputArrayError(
            f"points: {bad.numel()} rows are not finite (first at index {int(bad[0])}); "
            "drop non-finite rows before projecting"
        )
    return pts


def _as_float32(points: ArrayLike) -> ArrayLike:
    """Floating-point ``points`` of more than float32 precision rounded to float32 (numpy stays numpy,
    torch keeps its device); anything else unchanged, for :func:`_check_points` to judge."""
    if isinstance(points, np.ndarray) and points.dtype.kind == "f" and points.dtype.itemsize > 4:
        with np.errstate(over="ignore"):  # beyond float32's range: inf, refused as not finite
            return points.astype(np.float32)
    if isinstance(points, torch.Tensor) and points.dtype == torch.float64:
        return points.to(torch.float32)
    return points


def _pixel_positions(
    pts: torch.Tensor, height: int, width: int, fov_up_deg: float, fov_down_deg: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Continuous (v, u) `[N]` float64 of validated points: v = (fov_up - pitch) H / fov,
    u = (yaw / pi + 1) W / 2. Pixel (row, col) covers [row, row + 1) x [col, col + 1) before clamping.
    """
    p = pts.to(torch.float64)
    x, y, z = p.unbind(dim=1)
    r = torch.linalg.vector_norm(p, dim=1)
    yaw = -torch.atan2(y, x)
    pitch = torch.asin((z / r.clamp_min(torch.finfo(torch.float64).tiny)).clamp(-1.0, 1.0))
    fov_up = math.radians(fov_up_deg)
    fov_down = math.radians(fov_down_deg)
    u = 0.5 * (yaw / math.pi + 1.0) * width
    v = (fov_up - pitch) / (fov_up - fov_down) * height
    return v, u


def pixel_coordinates(
    points: ArrayLike,
    height: int = 64,
    width: int = 2048,
    fov_up_deg: float = 3.0,
    fov_down_deg: float = -25.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel of every point, lidar-bonnetal conventions (module docstring), clamped into the image.

    ``u = clamp(floor(0.5 (1 - atan2(y, x) / pi) W), 0, W-1)``,
    ``v = clamp(floor((fov_up - asin(z / r)) / (fov_up - fov_down) H), 0, H-1)``.
    A point at the origin gets pitch 0 (``z / max(r, tiny)``).

    Args:
        points: ``[N, 3]`` x, y, z in metres, sensor frame.
    Returns:
        ``(rows, cols)``, each ``[N]`` int64 on the device of ``points``.
    """
    _check_geometry(height, width, fov_up_deg, fov_down_deg)
    v, u = _pixel_positions(_check_points(points), height, width, fov_up_deg, fov_down_deg)
    return _clamped_pixels(v, u, height, width)


def _clamped_pixels(
    v: torch.Tensor, u: torch.Tensor, height: int, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    rows = torch.floor(v).clamp(0, height - 1).to(torch.int64)
    cols = torch.floor(u).clamp(0, width - 1).to(torch.int64)
    return rows, cols


def _winning_points(
    flat_pixel: torch.Tensor, point_range: torch.Tensor, num_pixels: int, eligible: torch.Tensor
) -> torch.Tensor:
    """Index of the closest ``eligible`` point per pixel ``[num_pixels]`` int64 (-1 where empty); ties: lowest
    index.

    Two deterministic scatter-min passes (device independent, unlike last-write-wins indexing):
    ``r_min[p] = min_{i: pix(i)=p} r_i``, then ``idx[p] = min {i : pix(i)=p, r_i = r_min[p]}``.
    """
    n = point_range.numel()
    device = point_range.device
    inf = torch.full((num_pixels,), math.inf, dtype=point_range.dtype, device=device)
    candidate = torch.where(eligible, point_range, math.inf)
    nearest = inf.scatter_reduce(0, flat_pixel, candidate, reduce="amin", include_self=True)
    is_nearest = eligible & (point_range == nearest[flat_pixel])
    index = torch.arange(n, device=device, dtype=torch.int64)
    sentinel = torch.full((num_pixels,), n, dtype=torch.int64, device=device)
    winner = sentinel.scatter_reduce(
        0, flat_pixel[is_nearest], index[is_nearest], reduce="amin", include_self=True
    )
    return torch.where(winner == n, torch.full_like(winner, -1), winner)


def _resolve_statistics(
    channels: Sequence[str],
    stats: Mapping[str, float] | Sequence[float] | None,
    default: Mapping[str, float],
    name: str,
) -> list[float]:
    if stats is None:
        return [default[c] for c in channels]
    if isinstance(stats, Mapping):
        missing = [c for c in channels if c not in stats]
        if missing:
            raise ConfigError(f"range image {name}: no value for channels {missing} (have {sorted(stats)})")
        return [float(stats[c]) for c in channels]
    values = [float(s) for s in stats]
    if len(values) != len(channels):
        raise ConfigError(
            f"range image {name}: expected {len(channels)} values (one per channel {list(channels)}), "
            f"got {len(values)}"
        )
    return values


def project_points(
    points: ArrayLike,
    *,
    height: int = 64,
    width: int = 2048,
    fov_up_deg: float = 3.0,
    fov_down_deg: float = -25.0,
    intensity: ArrayLike | None = None,
    labels: ArrayLike | None = None,
    channels: Sequence[str] = ("range",),
    mean: Mapping[str, float] | Sequence[float] | None = None,
    std: Mapping[str, float] | Sequence[float] | None = None,
    max_range: float = DEFAULT_MAX_RANGE,
) -> RangeImage:
    """Project a scan into a range image (conventions in the module docstring).

    ``image[c] = (value_c - mean_c) / std_c * mask`` for each requested channel ``c``.

    Args:
        points: ``[N, 3]`` x, y, z in metres, sensor frame, all finite.
        intensity: ``[N]`` per-point intensity (needed for the ``intensity`` channel).
        labels: ``[N]`` integer labels; the image label is the winning point's (0 where empty).
        channels: subset of :data:`CHANNELS`, in the order wanted; default range only.
        mean, std: per-channel statistics, as a mapping by channel name or a sequence in ``channels``
            order; default :data:`BONNETAL_MEAN` / :data:`BONNETAL_STD`.
        max_range: points farther than this (metres) win no pixel and their range is clamped to it.
    Returns:
        A :class:`RangeImage`.
    """
    _check_geometry(height, width, fov_up_deg, fov_down_deg)
    max_range = check_max_range(max_range)
    pts = _check_points(points)
    device = pts.device
    n = pts.shape[0]
    channels = _check_channels(channels)
    means = _resolve_statistics(channels, mean, BONNETAL_MEAN, "mean")
    stds = _resolve_statistics(channels, std, BONNETAL_STD, "std")
    if any(s <= 0 for s in stds):
        raise ConfigError(f"range image std: expected positive values, got {stds}")

    intensity_values = None
    if intensity is not None:
        intensity_values = as_tensor(intensity, "intensity", device).to(torch.float32).reshape(-1)
        if intensity_values.numel() != n:
            raise InputArrayError(
                f"intensity: expected {n} values (one per point), got {intensity_values.numel()}"
            )
    elif "intensity" in channels:
        raise ConfigError("range image channels: 'intensity' requested but no intensity values were given")
    lab = None
    if labels is not None:
        lab = as_tensor(labels, "labels", device).reshape(-1)
        if lab.numel() != n:
            raise InputArrayError(f"labels: expected {n} values (one per point), got {lab.numel()}")
        if lab.is_floating_point() or lab.dtype == torch.bool:
            raise InputArrayError(f"labels: expected an integer array, got {lab.dtype}")
        lab = lab.to(torch.int64)

    v, u = _pixel_positions(pts, height, width, fov_up_deg, fov_down_deg)
    rows, cols = _clamped_pixels(v, u, height, width)
    pts32 = pts.to(torch.float32)
    point_range = torch.linalg.vector_norm(pts.to(torch.float64), dim=1).to(torch.float32)
    in_range = point_range <= max_range
    point_range = point_range.clamp_max(max_range)
    flat = rows * width + cols
    winner = _winning_points(flat, point_range, height * width, in_range)
    mask_flat = winner >= 0
    safe = winner.clamp_min(0)

    def _image(per_point: torch.Tensor, fill: float) -> torch.Tensor:
        # [N, ...] -> [H*W, ...] by the winner of each pixel, ``fill`` where empty
        gathered = per_point[safe] if n > 0 else per_point.new_zeros((height * width, *per_point.shape[1:]))
        m = mask_flat.reshape(-1, *([1] * (per_point.ndim - 1)))
        return torch.where(m, gathered, torch.full_like(gathered, fill))

    range_img = _image(point_range, -1.0).reshape(height, width)
    xyz_img = _image(pts32, -1.0).reshape(height, width, 3)
    intensity_img = (
        None if intensity_values is None else _image(intensity_values, -1.0).reshape(height, width)
    )
    label_img = None if lab is None else _image(lab, 0).reshape(height, width)
    mask = mask_flat.reshape(height, width)

    sources = {"range": range_img, "x": xyz_img[..., 0], "y": xyz_img[..., 1], "z": xyz_img[..., 2]}
    if intensity_img is not None:
        sources["intensity"] = intensity_img
    maskf = mask.to(torch.float32)
    image = torch.stack(
        [(sources[c] - m) / s * maskf for c, m, s in zip(channels, means, stds, strict=True)], dim=0
    )
    own = {
        "range": point_range,
        "x": pts32[:, 0],
        "y": pts32[:, 1],
        "z": pts32[:, 2],
        "intensity": intensity_values,
    }
    point_input = torch.stack(
        [(own[c] - m) / s for c, m, s in zip(channels, means, stds, strict=True)],
        dim=1,  # type: ignore[operator]
    )
    uv = torch.stack([(v - 0.5).clamp(-0.5, height - 0.5), u - 0.5], dim=1).to(torch.float32)
    return RangeImage(
        image=image,
        channels=channels,
        range=range_img,
        xyz=xyz_img,
        intensity=intensity_img,
        point_index=winner.reshape(height, width),
        mask=mask,
        labels=label_img,
        rows=rows,
        cols=cols,
        point_range=point_range,
        point_uv=uv,
        point_input=point_input,
        point_labels=None if lab is None else torch.where(in_range, lab, 0),
        point_in_range=in_range,
    )


def largest_field_of_view(profiles: Iterable[object]) -> tuple[float, float]:
    """Largest vertical field of view of the training sensors: ``(max fov_up, min fov_down)`` in degrees.

    SphNet projects every baseline into "the largest FoV of the LiDARs known during training".

    Args:
        profiles: objects with ``fov_up_deg`` and ``fov_down_deg`` attributes (e.g.
            :class:`sphnet.data.sensors.SensorProfile`).
    """
    ups: list[float] = []
    downs: list[float] = []
    for i, profile in enumerate(profiles):
        try:
            ups.append(float(profile.fov_up_deg))  # type: ignore[attr-defined]
            downs.append(float(profile.fov_down_deg))  # type: ignore[attr-defined]
        except AttributeError as err:
            raise ConfigError(
                f"sensor profile {i} ({type(profile).__name__}): "
                "expected attributes fov_up_deg and fov_down_deg"
            ) from err
    if not ups:
        raise ConfigError("sensor profiles: expected at least one profile to compute the field of view")
    return max(ups), min(downs)


@register_projection
@dataclass(frozen=True)
class RangeProjection(SharedDecode):
    """A range image of fixed geometry and input normalisation (see the module docstring).

    ``encode`` projects a cloud (:func:`project_points`) into an :class:`Encoded` with input `[C, H, W]`;
    ``decode`` (:class:`SharedDecode`) gives every point its pixel's class, and with kNN re-labels every
    point as RangeNet++ does.

    Attributes:
        height, width: image size in pixels (rows, columns).
        fov_up_deg, fov_down_deg: vertical field of view in degrees (top and bottom edge).
        channels: input channels, a subset of :data:`CHANNELS`.
        mean, std: per-channel statistics in ``channels`` order (None: lidar-bonnetal's values).
        max_range: points farther than this (metres) win no pixel and are labelled 0.
    """

    kind: ClassVar[str] = "range_image"
    knn_relabels: ClassVar[str] = "all"

    height: int = 64
    width: int = 2048
    fov_up_deg: float = 3.0
    fov_down_deg: float = -25.0
    channels: tuple[str, ...] = ("range",)
    mean: tuple[float, ...] | None = None
    std: tuple[float, ...] | None = None
    max_range: float = DEFAULT_MAX_RANGE

    def __post_init__(self) -> None:
        _check_geometry(self.height, self.width, self.fov_up_deg, self.fov_down_deg)
        object.__setattr__(self, "max_range", check_max_range(self.max_range))
        object.__setattr__(self, "channels", _check_channels(self.channels))
        for name in ("mean", "std"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(float(v) for v in value))
                if len(getattr(self, name)) != len(self.channels):
                    raise ConfigError(
                        f"range image {name}: expected {len(self.channels)} values, got {len(value)}"
                    )

    @property
    def in_channels(self) -> int:
        """Number of network input channels."""
        return len(self.channels)

    @property
    def axes(self) -> ImageAxes:
        """Columns across (0 looks backwards), rows down (0 = top of the field of view), in pixels."""
        return ImageAxes(extent=None, x_label="column", y_label="row")

    def describe(self) -> str:
        """``range image H x W``."""
        return f"range image {self.height} x {self.width}"

    def encode(
        self, points: ArrayLike, labels: ArrayLike | None = None, *, intensity: ArrayLike | None = None
    ) -> Encoded:
        """Points `[N, 3]` -> :class:`Encoded` (``intensity`` `[N]` feeds a ``intensity`` channel).

        float64 coordinates are rounded to float32 first (module docstring); InputArrayError for an empty
        cloud or points at the origin."""
        if isinstance(points, np.ndarray | torch.Tensor) and len(points) == 0:
            raise InputArrayError("points: the cloud is empty (shape [0, 3]); at least one point is needed")
        if "intensity" not in self.channels:
            intensity = None
        image = project_points(
            _as_float32(points),
            height=self.height,
            width=self.width,
            fov_up_deg=self.fov_up_deg,
            fov_down_deg=self.fov_down_deg,
            intensity=intensity,
            labels=labels,
            channels=self.channels,
            mean=self.mean,
            std=self.std,
            max_range=self.max_range,
        )
        n = image.rows.numel()
        at_origin = ~(image.point_range > 0)
        if bool(at_origin.any()):
            raise InputArrayError(
                f"points: {int(at_origin.sum())} of {n} points are at the origin (range 0); drop them before "
                "projecting (the file readers do so and count them in the metadata)"
            )
        point_cell = image.rows * self.width + image.cols
        won = image.point_index.reshape(-1)[point_cell] == torch.arange(n, device=point_cell.device)
        return Encoded(
            input=image.image,
            target=image.labels,
            occupancy=image.mask,
            cell_range=torch.where(image.mask, image.range, 0.0),
            point_cell=point_cell,
            won_cell=won,
            point_range=image.point_range,
            point_uv=image.point_uv,
            point_input=image.point_input,
            point_target=image.point_labels,
            point_in_range=image.point_in_range,
        )

    def check_input_spec(self, spec: InputSpec) -> None:
        """ConfigError unless ``spec`` reads range images of this channel count and size."""
        if spec.kind != self.kind or spec.in_channels != self.in_channels:
            raise ConfigError(
                f"projection: the network reads {spec.kind} inputs with {spec.in_channels} channels; this "
                f"projection makes range images with {self.in_channels} channels ({list(self.channels)})"
            )
        mh, mw = spec.size_multiple
        if self.height % mh or self.width % mw:
            raise ConfigError(
                f"config keys 'projection.height' / 'projection.width': the network needs a multiple of "
                f"{mh} rows and {mw} columns, got {self.height} x {self.width}"
            )

    def with_range_normalization(self, normalization: RangeNormalization) -> RangeProjection:
        """A copy whose ``range`` channel (if any) is normalised with ``normalization``."""
        if "range" not in self.channels:
            return self
        i = self.channels.index("range")
        mean = list(self._statistics(self.mean, BONNETAL_MEAN))
        std = list(self._statistics(self.std, BONNETAL_STD))
        mean[i], std[i] = normalization.mean, normalization.std
        return dataclasses.replace(self, mean=tuple(mean), std=tuple(std))

    def to_dict(self) -> dict[str, object]:
        """Plain dict for checkpoints and configs (the input contract travels with the weights)."""
        return {
            "kind": self.kind,
            "height": self.height,
            "width": self.width,
            "fov_up_deg": self.fov_up_deg,
            "fov_down_deg": self.fov_down_deg,
            "channels": list(self.channels),
            "mean": list(self._statistics(self.mean, BONNETAL_MEAN)),
            "std": list(self._statistics(self.std, BONNETAL_STD)),
            "max_range": self.max_range,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> RangeProjection:
        """Inverse of :meth:`to_dict` (the ``kind`` key is optional); ConfigError on unknown keys."""
        known = {"height", "width", "fov_up_deg", "fov_down_deg", "channels", "mean", "std", "max_range"}
        if isinstance(data, Mapping):
            data = {k: v for k, v in data.items() if k != "kind"}
        if not isinstance(data, Mapping) or not set(data) <= known:
            extra = sorted(set(data) - known) if isinstance(data, Mapping) else data
            raise ConfigError(f"range projection: unknown keys {extra} (known: {sorted(known)})")
        kwargs = dict(data)
        if "channels" in kwargs:
            kwargs["channels"] = tuple(kwargs["channels"])  # type: ignore[arg-type]
        return cls(**kwargs)  # type: ignore[arg-type]

    @classmethod
    def channels_for(cls, options: Mapping[str, Any]) -> int:
        """len(options["channels"]) (default: range only)."""
        return len(_check_channels(options.get("channels") or ("range",)))

    @classmethod
    def from_options(
        cls, options: Mapping[str, Any], spec: InputSpec, sensors: Sequence[object] = ()
    ) -> RangeProjection:
        """``height``, ``width``, ``channels`` from the options; the field of view from ``fov_up_deg`` /
        ``fov_down_deg``, or where None the largest of the training ``sensors``' profiles
        (:func:`largest_field_of_view`; +3 / -25 deg without sensors); lidar-bonnetal's statistics, the
        range channel's replaced by ``range_mean`` / ``range_std`` where given."""
        fov_up, fov_down = largest_field_of_view(sensors) if sensors else (3.0, -25.0)
        channels = tuple(options.get("channels") or ("range",))
        up, down = options.get("fov_up_deg"), options.get("fov_down_deg")
        projection = cls(
            height=options.get("height", 64),
            width=options.get("width", 2048),
            fov_up_deg=fov_up if up is None else up,
            fov_down_deg=fov_down if down is None else down,
            channels=channels,
            max_range=max_range_option(options),
        )
        mean, std = options.get("range_mean"), options.get("range_std")
        if mean is not None or std is not None:
            projection = projection.with_range_normalization(
                RangeNormalization(_RANGE.mean if mean is None else mean, _RANGE.std if std is None else std)
            )
        projection.check_input_spec(spec)
        return projection

    def _statistics(
        self, values: tuple[float, ...] | None, default: Mapping[str, float]
    ) -> tuple[float, ...]:
        return tuple(default[c] for c in self.channels) if values is None else values
