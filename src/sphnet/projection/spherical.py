"""Point clouds to the SOFT grid of bandwidth b and back (exact binning, closest point per cell).

Conventions:
    Points `[N, 3]` are (x, y, z) in metres in the sensor frame (right-handed, z up), the sphere centred on
    the sensor origin; no antipodal flip. A point's direction is
    omega = (sin(beta) cos(alpha), sin(beta) sin(alpha), cos(beta)) with polar angle beta = arccos(z / r) in
    [0, pi] and azimuth alpha = atan2(y, x) mod 2 pi, so +x at z = 0 lands at alpha = 0, beta = pi/2, which is
    the lower edge of beta bin b: cell (b, 0), flat index 2b^2, of a bandwidth-b grid.
    Grid (``sphnet.harmonics.dh_grid``): beta_j = pi (2j+1) / (4b), alpha_k = 2 pi k / (2b), j, k < 2b;
    images are `[.., beta, alpha]` = `[.., 2b, 2b]`, flat cell index = j * 2b + k.

Binning: beta bin j covers [pi j / (2b), pi (j+1) / (2b)) (beta = pi goes to the last bin); alpha bin k covers
[alpha_k - pi/(2b), alpha_k + pi/(2b)) modulo 2 pi; points on the z axis (x = y = 0) take alpha bin 0. Each
point falls into exactly one cell. Per cell the point with the smallest range r = |p| wins (ties: the lowest
point index). Channels of the grid `[2, 2b, 2b]`: 0 = normalised range (r - mean) / std of the winner in
occupied cells, 0 in empty cells; 1 = occupancy (1 / 0). A cell's label is its winner's label, or 0 (ignore)
when the winner is farther than ``max_label_range`` (50 m by default, as the original).

Identical on CPU and CUDA: ranges and bins are evaluated in float32 (float64 input is rounded first) with
correctly rounded operations only (+, *, /, sqrt, |.|, copysign, comparisons), which IEEE 754 makes the same
on every device. Each angle is replaced by a pseudo-angle with the same order, t_beta = z / (|z| + rho) and
t_alpha = y / copysign(|x| + |y|, x) per half plane; a lookup table on t names the nearest bin edge and one
comparison with that edge's tabulated t decides between the two bins beside it (bucketing by t, accurate to
about 1e-7 rad). The closest point per cell is one scatter-amin of an int64 key (float32 range bits, point
index), which also breaks ties by index. Cost O(N + (2b)^2), no sorting.

Optional depth-spread channel (``channels=("range", "spread")``): grid channel 2 holds s / (s + 1 m) with
s = max r - min r over the cell's points within the maximum range, 0 in empty cells. The closest point alone
hides what separates porous vegetation from a wall or a fence: foliage returns scatter in depth along a ray
(a median spread of 0.8 m in the simulated HDL-64E vegetation cells at bandwidth 128, 0.9 m in the real
SemanticKITTI frames), solid surfaces' returns do not (0.2 / 0.3 m). The squashing uses + and / only, so this
channel too is the same on every device. A point's own value of the channel (``Encoded.point_input``) is its
depth behind its cell's winner, d / (d + 1 m).

Optional height channel (``channels=("range", "height")``, after ``spread`` when both): the winner's height
z in the sensor frame, squashed to z / (|z| + 2 m), 0 in empty cells; a point's own value is its own
squashed z. Range alone leaves a network no way to tell how high above the ground an object stands or
reaches: its layers are convolutions along beta as along alpha, and the SO(3) core does not know which way
is up. Real uprights differ there (a standing person ends at 1.5-1.9 m, a trunk runs into its crown, a pole
goes on to 3-9 m). z is unchanged by rotations about the sensor's z axis, so every z-roll equivariant layer
stays so; on a tilted mount it tilts with the sensor. What it did in the bundled recipe:
docs/models/sphnet_hr128_spread_sim2.md (known limits).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from sphnet._cache import tensor_cache
from sphnet.errors import ConfigError, InputArrayError
from sphnet.projection._spec import InputSpec
from sphnet.projection.base import (
    DEFAULT_MAX_RANGE,
    Encoded,
    ImageAxes,
    RangeNormalization,
    SharedDecode,
    check_labels,
    check_max_range,
    max_range_option,
    register_projection,
)

__all__ = [
    "DEFAULT_MAX_LABEL_RANGE",
    "SphericalProjection",
    "SphericalSample",
    "grid_directions",
    "points_to_grid",
]

DEFAULT_MAX_LABEL_RANGE = 50.0
"""Cells whose winner is farther than this (metres) get label 0, as in the original label generation."""

_INDEX_BITS = 31  # low bits of the per-cell key hold the point index, so N < 2^31
_INDEX_MASK = (1 << _INDEX_BITS) - 1
_EMPTY_KEY = torch.iinfo(torch.int64).max

SPHERE_CHANNELS = ("range", "spread", "height")
"""Channel names of the sphere's input, in their order: ``range`` (the closest point's range, followed by the
occupancy channel) is always there, ``spread`` (the cell's depth spread) and ``height`` (its winner's
height in the sensor frame) are optional (module docstring)."""
SPREAD_SCALE_M = 1.0
"""Metres of depth at which the squashed spread s / (s + scale) reaches 1/2."""
HEIGHT_SCALE_M = 2.0
"""Metres of height at which the squashed height z / (|z| + scale) reaches 1/2."""


@dataclass(frozen=True)
class SphericalSample:
    """One cloud on the SOFT grid of bandwidth b (all tensors on the device of the input).

    Attributes:
        bandwidth: b.
        grid: `[C, 2b, 2b]` float32 (normalised range, occupancy[, squashed depth spread][, squashed
            height]) over (beta, alpha).
        cell_index: `[N]` int64 flat cell of every point, beta_idx * 2b + alpha_idx.
        cell_winner: `[(2b)^2]` int64 index of the point that won each cell, -1 if empty.
        won_cell: `[N]` bool, the point won its cell.
        point_range: `[N]` float32 range of every point in metres, clamped to the maximum range.
        point_in_range: `[N]` bool, the point lies within the maximum range (only those can win a cell).
        point_uv: `[N, 2]` float32 continuous grid coordinates (row, column) of every point's direction,
            cell (j, k) centred at (j, k): row = beta 2b / pi - 1/2, column = alpha 2b / (2 pi).
        cell_range: `[2b, 2b]` float32 range of each cell's winner in metres, 0 if empty.
        cell_labels: `[2b, 2b]` int64 labels of the winners (0 if empty or beyond the label range), or None.
        point_labels: `[N]` int64 labels of every point (0 beyond the label range), or None.
        point_height: `[N]` float32 squashed height of every point (0 beyond the maximum range), or None
            without the height channel.
    """

    bandwidth: int
    grid: torch.Tensor
    cell_index: torch.Tensor
    cell_winner: torch.Tensor
    won_cell: torch.Tensor
    point_range: torch.Tensor
    point_in_range: torch.Tensor
    point_uv: torch.Tensor
    cell_range: torch.Tensor
    cell_labels: torch.Tensor | None
    point_labels: torch.Tensor | None = None
    point_height: torch.Tensor | None = None

    @property
    def num_points(self) -> int:
        return int(self.cell_index.numel())

    @property
    def occupancy(self) -> torch.Tensor:
        """`[2b, 2b]` bool, the cell holds a point."""
        return self.grid[1] > 0

    def cell_rows_cols(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(beta_idx, alpha_idx) `[N]` each, the grid row and column of every point."""
        n_alpha = 2 * self.bandwidth
        return self.cell_index // n_alpha, self.cell_index % n_alpha


def _check_bandwidth(bandwidth: int) -> int:
    if isinstance(bandwidth, bool) or not isinstance(bandwidth, int) or bandwidth < 1:
        raise ConfigError(f"bandwidth: expected a positive int (e.g. 50), got {bandwidth!r}")
    return bandwidth


def _check_max_label_range(max_label_range: float | None) -> float | None:
    if max_label_range is None:
        return None
    if not (
        isinstance(max_label_range, int | float) and max_label_range > 0 and not math.isnan(max_label_range)
    ):
        raise ConfigError(
            f"max_label_range: expected a positive number of metres or None, got {max_label_range!r}"
        )
    return float(max_label_range)


def _check_sphere_channels(channels: object) -> tuple[str, ...]:
    """The channel names as a tuple: ``range`` first, then optionally ``spread`` and ``height`` in the order
    of :data:`SPHERE_CHANNELS`; None: ``range`` alone."""
    if channels is None:
        return SPHERE_CHANNELS[:1]
    names = tuple(channels) if isinstance(channels, list | tuple) else None
    optional = SPHERE_CHANNELS[1:]
    allowed = [("range", *c) for k in range(len(optional) + 1) for c in itertools.combinations(optional, k)]
    if names not in allowed:
        raise ConfigError(
            "sphere channels (config key 'projection.channels'): expected 'range' (range and occupancy), "
            "then optionally 'spread' (depth spread) and 'height' (height in the sensor frame) in this "
            f"order, e.g. ['range', 'spread', 'height'], got {channels!r}"
        )
    return names


def _as_points(points: object, name: str = "points") -> torch.Tensor:
    """Validated float32 tensor `[N, 3]` (numpy input goes to the CPU; torch input keeps its device)."""
    if isinstance(points, np.ndarray):
        if points.dtype.kind not in "fiu":
            raise InputArrayError(f"{name}: expected a real-valued array [N, 3], got dtype {points.dtype}")
        if points.ndim != 2 or points.shape[1] != 3:
            raise InputArrayError(
                f"{name}: expected shape [N, 3] (x, y, z), got {list(points.shape)}; select the coordinates "
                "first, e.g. points[:, :3]"
            )
        tensor = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32))
    elif isinstance(points, torch.Tensor):
        if points.dtype.is_complex or points.dtype == torch.bool:
            raise InputArrayError(f"{name}: expected a real-valued tensor [N, 3], got dtype {points.dtype}")
        if points.ndim != 2 or points.shape[1] != 3:
            raise InputArrayError(
                f"{name}: expected shape [N, 3] (x, y, z), got {list(points.shape)}; select the coordinates "
                "first, e.g. points[:, :3]"
            )
        tensor = points.detach().to(torch.float32)
    else:
        raise InputArrayError(
            f"{name}: expected a numpy array or torch tensor [N, 3], got {type(points).__name__}"
        )
    if tensor.shape[0] == 0:
        raise InputArrayError(f"{name}: the cloud is empty (shape [0, 3]); at least one point is needed")
    if tensor.shape[0] >= _INDEX_MASK:
        raise InputArrayError(
            f"{name}: fewer than {_INDEX_MASK} points per call are supported, got {tensor.shape[0]}"
        )
    return tensor


@dataclass(frozen=True)
class _BinTables:
    """Lookup tables of one bandwidth on one device (:func:`_bin_tables`), indexed by pseudo-angle step."""

    beta_steps: int
    beta_below: torch.Tensor  # [beta_steps + 1] int32, bin below the step's edge e: e - 1
    beta_bound: torch.Tensor  # [beta_steps + 1] float32, t_beta of that edge (+inf for e = 0, -inf for 2b)
    alpha_steps: int
    alpha_below: torch.Tensor  # [2 (alpha_steps + 1)] int32, bin below the step's edge: (e - 1) mod 2b
    alpha_jump: torch.Tensor  # [2 (alpha_steps + 1)] int32, (bin above) - (bin below): 1, or 1 - 2b at 2 pi
    alpha_bound: torch.Tensor  # [2 (alpha_steps + 1)] float32, t_alpha of that edge (+-inf outside the half)


@tensor_cache(maxsize=32)
def _bin_tables(b: int, device: torch.device) -> _BinTables:
    """Edge tables for the binning of :func:`_cells_ranges_and_coordinates`, built in float64.

    Pseudo-angles, computed from the point with correctly rounded operations only:
      t_beta = z / (|z| + rho) in [-1, 1], strictly decreasing in beta, |dt/dbeta| >= 1/2;
      t_alpha = y / copysign(|x| + |y|, x) in [-1, 1] on each half plane (sign bit of x clear: alpha in
      [-pi/2, pi/2]; set: alpha in [pi/2, 3 pi/2]), strictly increasing in alpha, |dt/dalpha| >= 1/2.
    A step of t is 1/(4b) (beta) or 1/(2b) (alpha), less than half the smallest edge spacing in t (pi/(4b),
    pi/(2b)), so the edge e nearest a step's centre is within one bin of every point of that step and the bin
    is e - 1 or e by one comparison with the edge's own t: beta >= beta_e <=> t_beta <= T_e, and
    alpha >= theta_e <=> t_alpha >= T_e.
    """
    two_b = 2 * b
    # Edge values are made exact where the maths is: T = 0 at the equator, T(pi - beta) = -T(beta), and +-1
    # on the half-plane boundaries, so that points exactly on an axis follow the [lower, upper) rule.
    e = torch.arange(two_b + 1, dtype=torch.float64)
    c, s = torch.cos(e * (math.pi / two_b)), torch.sin(e * (math.pi / two_b))
    edge_t = c / (c.abs() + s)
    edge_t[b] = 0.0
    edge_t[b + 1 :] = -edge_t[:b].flip(0)
    edge_t[0], edge_t[two_b] = math.inf, -math.inf  # beta >= 0 always; beta = pi stays in bin 2b - 1
    beta_steps = 8 * b
    t = ((torch.arange(beta_steps + 1, dtype=torch.float64) + 0.5) / (beta_steps / 2) - 1).clamp(-1, 1)
    beta_edge = torch.round(torch.atan2(1 - t.abs(), t) * (two_b / math.pi)).clamp(0, two_b).long()
    beta_bound = edge_t[beta_edge]

    alpha_steps = 4 * b
    t = ((torch.arange(alpha_steps + 1, dtype=torch.float64) + 0.5) / (alpha_steps / 2) - 1).clamp(-1, 1)
    below, jump, bound = [], [], []
    for half, (low, high) in enumerate([(-math.pi / 2, math.pi / 2), (math.pi / 2, 3 * math.pi / 2)]):
        sign = 1.0 if half == 0 else -1.0
        centre = torch.atan2(sign * t, sign * (1 - t.abs()))
        if half == 1:
            centre = centre.remainder(2 * math.pi)
        edge = torch.floor(centre * (b / math.pi)) + 1  # nearest edge (2e - 1) pi / (2b)
        theta = (2 * edge - 1) * (math.pi / two_b)
        edge_t = sign * torch.sin(theta) / (torch.cos(theta).abs() + torch.sin(theta).abs())
        edge_t = torch.where((theta - low).abs() < 1e-9, -1.0, edge_t)
        edge_t = torch.where((theta - high).abs() < 1e-9, 1.0, edge_t)
        edge_t = torch.where(theta > high + 1e-9, math.inf, edge_t)
        edge_t = torch.where(theta < low - 1e-9, -math.inf, edge_t)
        low_bin = (edge - 1).remainder(two_b)
        below.append(low_bin)
        jump.append(edge.remainder(two_b) - low_bin)
        bound.append(edge_t)

    def f32(x: torch.Tensor) -> torch.Tensor:
        return x.to(device=device, dtype=torch.float32)

    def i32(x: torch.Tensor) -> torch.Tensor:
        return x.to(device=device, dtype=torch.int32)

    return _BinTables(
        beta_steps=beta_steps,
        beta_below=i32(beta_edge - 1),
        beta_bound=f32(beta_bound),
        alpha_steps=alpha_steps,
        alpha_below=i32(torch.cat(below)),
        alpha_jump=i32(torch.cat(jump)),
        alpha_bound=f32(torch.cat(bound)),
    )


def _cells_ranges_and_coordinates(
    points: torch.Tensor, b: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Flat cell index `[N]` int64, range `[N]` float32 and continuous grid coordinates `[N, 2]` float32
    (:func:`_grid_coordinates`) of validated float32 points `[N, 3]`."""
    # Contiguous coordinate rows: elementwise ops on strided views are several times slower, and on the
    # CPU numpy's transposing copy is faster than torch's.
    if points.device.type == "cpu":
        x, y, z = torch.from_numpy(np.ascontiguousarray(points.numpy().T))
    else:
        x, y, z = points.T.contiguous()
    rho2 = x * x + y * y
    r = torch.sqrt(rho2 + z * z)
    # r overflows to inf for finite coordinates beyond ~1e19 m: those are far points (beyond any maximum
    # range), but NaN or infinite coordinates are no points at all
    if not (float(r.amin()) > 0 and bool(torch.isfinite(points).all())):
        n_bad = int((~((r > 0) & torch.isfinite(points).all(dim=1))).sum())
        raise InputArrayError(
            f"points: {n_bad} of {r.numel()} points are at the origin or not finite (NaN/inf); drop them "
            "before projecting (the file readers do so and count them in the metadata)"
        )
    rho = torch.sqrt(rho2)
    tab = _bin_tables(b, points.device)
    # beta: the step of t_beta names an edge e; bin e - 1, or e when t_beta <= T_e (beta >= beta_e).
    t = z / z.abs().add_(rho)
    step = (t + 1.0).mul_(tab.beta_steps / 2).to(torch.int32)
    beta_idx = tab.beta_below.index_select(0, step).add_(t <= tab.beta_bound.index_select(0, step))
    # alpha: the same per half plane; bin below the edge, plus the jump when t_alpha >= T_e.
    t = y / torch.copysign(x.abs().add_(y.abs()).clamp_min_(1e-30), x)  # x = y = 0: t = 0 (fixed below)
    step = (t + 1.0).mul_(tab.alpha_steps / 2).to(torch.int32)
    step.add_(torch.signbit(x), alpha=tab.alpha_steps + 1)  # second half plane
    jump = tab.alpha_jump.index_select(0, step).mul_(t >= tab.alpha_bound.index_select(0, step))
    alpha_idx = tab.alpha_below.index_select(0, step).add_(jump)
    if float(rho.amin()) == 0:  # on the z axis alpha = atan2(0, 0) = 0
        alpha_idx = torch.where(rho > 0, alpha_idx, 0)
    return beta_idx.mul_(2 * b).add_(alpha_idx).to(torch.int64), r, _grid_coordinates(x, y, z, rho, b)


def _closest_per_cell(
    cell: torch.Tensor, r: torch.Tensor, num_cells: int, eligible: torch.Tensor | None = None
) -> torch.Tensor:
    """Winning point per cell `[num_cells]` int64 (-1 if empty): smallest range, then lowest index; points
    that are not ``eligible`` `[N]` never win (a cell holding only those is empty)."""
    # r > 0 (possibly inf), so its float32 bits as int are positive and ordered like r.
    key = r.view(torch.int32).to(torch.int64).bitwise_left_shift_(_INDEX_BITS)
    key.bitwise_or_(torch.arange(cell.numel(), device=cell.device, dtype=torch.int64))
    if eligible is not None:
        key.masked_fill_(~eligible, _EMPTY_KEY)
    best = torch.full((num_cells,), _EMPTY_KEY, dtype=torch.int64, device=cell.device)
    best.scatter_reduce_(0, cell, key, reduce="amin", include_self=True)
    winner = best.bitwise_and_(_INDEX_MASK)  # an empty cell keeps _EMPTY_KEY, whose low bits are the mask
    return winner.masked_fill_(winner == _INDEX_MASK, -1)


def _grid_coordinates(
    x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, rho: torch.Tensor, b: int
) -> torch.Tensor:
    """Continuous (row, column) `[N, 2]` float32 on the grid of bandwidth b of the points with coordinate
    rows x, y, z `[N]` and rho = sqrt(x^2 + y^2).

    row = beta 2b / pi - 1/2 in [-1/2, 2b - 1/2], column = (alpha mod 2 pi) 2b / (2 pi) in [0, 2b): the
    cell centres (beta_j, alpha_k) sit at integer coordinates (j, k). On the z axis (rho = 0 in float32)
    alpha = 0, as in the binning: atan2(+-0, -0) = +-pi would put the column of a pole point with x = -0.0
    (or with x, y so small that x^2 + y^2 underflows) half a turn away from its cell's column 0.
    """
    beta = torch.atan2(rho, z)
    alpha = torch.where(rho > 0, torch.atan2(y, x).remainder(2 * math.pi), 0.0)
    return torch.stack([beta * (2 * b / math.pi) - 0.5, alpha * (b / math.pi)], dim=1)


def _assemble(
    b: int,
    cell: torch.Tensor,
    r: torch.Tensor,
    uv: torch.Tensor,
    winner: torch.Tensor,
    in_range: torch.Tensor,
    labels: torch.Tensor | None,
    normalization: RangeNormalization,
    max_label_range: float | None,
    spread: bool = False,
    z: torch.Tensor | None = None,
) -> SphericalSample:
    """Grid, cell ranges and labels of one cloud from its cells, ranges and winners (``z``: the points'
    heights, for the height channel)."""
    n_cells = (2 * b) ** 2
    device = cell.device
    # Work on the occupied cells only: at most min(N, (2b)^2) of them.
    occupied = torch.nonzero(winner >= 0).squeeze(1)  # [M] flat cells
    winners = winner.index_select(0, occupied)  # [M] point indices
    winner_range = r.index_select(0, winners)  # [M]
    cell_range = torch.zeros(n_cells, device=device).index_copy_(0, occupied, winner_range)
    grid = torch.zeros((2 + spread + (z is not None), n_cells), device=device)
    grid[0].index_copy_(0, occupied, normalization.apply(winner_range))
    grid[1].index_fill_(0, occupied, 1.0)
    if spread:  # ranges of eligible points are positive, so 0 is a neutral start of the maximum
        far = torch.zeros(n_cells, device=device).scatter_reduce_(
            0, cell, torch.where(in_range, r, 0.0), reduce="amax", include_self=True
        )
        grid[2].index_copy_(0, occupied, _squash_depth(far.index_select(0, occupied) - winner_range))
    point_height = None
    if z is not None:
        point_height = torch.where(in_range, z / (z.abs() + HEIGHT_SCALE_M), 0.0)
        grid[-1].index_copy_(0, occupied, point_height.index_select(0, winners))
    won = torch.zeros(cell.numel(), dtype=torch.bool, device=device).index_fill_(0, winners, True)
    cell_labels = None
    if labels is not None:
        keep = in_range if max_label_range is None else in_range & (r <= max_label_range)
        labels = torch.where(keep, labels, 0)
        winner_label = labels.index_select(0, winners)
        cell_labels = torch.zeros(n_cells, dtype=torch.int64, device=device)
        cell_labels = cell_labels.index_copy_(0, occupied, winner_label).reshape(2 * b, 2 * b)
    return SphericalSample(
        bandwidth=b,
        grid=grid.reshape(-1, 2 * b, 2 * b),
        cell_index=cell,
        cell_winner=winner,
        won_cell=won,
        point_range=r,
        point_in_range=in_range,
        point_uv=uv,
        cell_range=cell_range.reshape(2 * b, 2 * b),
        cell_labels=cell_labels,
        point_labels=labels,
        point_height=point_height,
    )


def _squash_depth(depth_m: torch.Tensor) -> torch.Tensor:
    """d / (d + 1 m) of depths d >= 0 in metres: 0 at 0, 1/2 at 1 m, always below 1 (module docstring)."""
    return depth_m / (depth_m + SPREAD_SCALE_M)


def points_to_grid(
    points: torch.Tensor | np.ndarray,
    bandwidth: int,
    *,
    labels: torch.Tensor | np.ndarray | None = None,
    normalization: RangeNormalization | None = None,
    max_label_range: float | None = DEFAULT_MAX_LABEL_RANGE,
    max_range: float = DEFAULT_MAX_RANGE,
    spread: bool = False,
    height: bool = False,
) -> SphericalSample:
    """Bin a cloud onto the SOFT grid of bandwidth b; the closest point wins each cell (module docstring).

    grid[0, j, k] = (r_w - mean) / std and grid[1, j, k] = 1 for the winner w of cell (j, k), both 0 if empty,
    where r_w = min over points p in cell (j, k) of |p|; with ``spread``, grid[2, j, k] = s / (s + 1 m) with
    s = max over the cell's points p within ``max_range`` of |p|, minus r_w; with ``height``, the last channel
    holds z_w / (|z_w| + 2 m), the winner's squashed height.

    Args:
        points: `[N, 3]` (x, y, z) in metres, numpy or torch (torch keeps its device).
        bandwidth: b; the grid is 2b x 2b.
        labels: `[N]` non-negative integer labels, or None.
        normalization: range normalisation; None = :class:`RangeNormalization` defaults.
        max_label_range: winners farther than this (metres) label their cell 0; None keeps every label.
        max_range: points farther than this (metres) are no measurements: they win no cell and their
            range is clamped to it (one 1e5 m return must not change a spectral network's whole input).
        spread: add the depth-spread channel grid[2].
        height: add the height channel (the last).

    Returns:
        :class:`SphericalSample` (grid `[2 to 4, 2b, 2b]`, cell_index `[N]`, cell_winner `[(2b)^2]`, ...).

    Raises:
        InputArrayError: wrong shape or dtype, empty cloud, points at the origin or NaN.
        ConfigError: invalid bandwidth, normalisation or label range.
    """
    b = _check_bandwidth(bandwidth)
    max_label_range = _check_max_label_range(max_label_range)
    normalization = RangeNormalization() if normalization is None else normalization
    pts = _as_points(points)
    lab = None if labels is None else check_labels(labels, pts.shape[0], pts.device)
    max_range = check_max_range(max_range)
    cell, r, uv = _cells_ranges_and_coordinates(pts, b)
    in_range = r <= max_range
    winner = _closest_per_cell(cell, r, (2 * b) ** 2, in_range)
    r = r.clamp_max(max_range)
    z = pts[:, 2] if height else None
    return _assemble(b, cell, r, uv, winner, in_range, lab, normalization, max_label_range, spread, z)


def grid_directions(bandwidth: int) -> torch.Tensor:
    """Unit vectors of the cell centres `[2b, 2b, 3]` float64: omega(beta_j, alpha_k) from ``dh_grid``."""
    from sphnet.harmonics import dh_grid  # only here, so that importing projection stays light

    beta, alpha = dh_grid(_check_bandwidth(bandwidth))
    b_, a_ = torch.meshgrid(beta, alpha, indexing="ij")
    return torch.stack([torch.sin(b_) * torch.cos(a_), torch.sin(b_) * torch.sin(a_), torch.cos(b_)], dim=-1)


@register_projection
class SphericalProjection(SharedDecode):
    """The sphere: clouds on the SOFT grid of bandwidth b with a fixed range normalisation and label range.

    ``encode(points, labels)`` bins the cloud (:func:`points_to_grid`) into an :class:`Encoded` with input
    `[C, 2b, 2b]` (normalised range, occupancy, and as ``channels`` name them the squashed depth spread and
    the squashed height: C = 2 to 4); ``decode`` (:class:`SharedDecode`) gives every point its
    cell's class, and with kNN re-labels the points that lost their cell to a closer one.
    """

    kind: ClassVar[str] = "sphere"
    knn_relabels: ClassVar[str] = "lost"

    def __init__(
        self,
        bandwidth: int,
        normalization: RangeNormalization | None = None,
        max_label_range: float | None = DEFAULT_MAX_LABEL_RANGE,
        max_range: float = DEFAULT_MAX_RANGE,
        channels: Sequence[str] | None = None,
    ) -> None:
        self.bandwidth = _check_bandwidth(bandwidth)
        self.normalization = RangeNormalization() if normalization is None else normalization
        self.max_label_range = _check_max_label_range(max_label_range)
        self.max_range = check_max_range(max_range)
        self.channels = _check_sphere_channels(channels)

    def __repr__(self) -> str:
        return (
            f"SphericalProjection(bandwidth={self.bandwidth}, normalization={self.normalization}, "
            f"max_label_range={self.max_label_range}, max_range={self.max_range}, channels={self.channels})"
        )

    @property
    def spread(self) -> bool:
        """The input holds the depth-spread channel."""
        return "spread" in self.channels

    @property
    def height(self) -> bool:
        """The input holds the height channel."""
        return "height" in self.channels

    @property
    def in_channels(self) -> int:
        """2 (normalised range, occupancy), plus one each for the depth spread and the height."""
        return 1 + len(self.channels)

    @property
    def axes(self) -> ImageAxes:
        """Azimuth alpha across (0 = +x), polar angle beta down, in degrees."""
        return ImageAxes(
            extent=(0.0, 360.0, 180.0, 0.0),
            x_label="azimuth alpha [deg] (0 = +x)",
            y_label="polar angle beta [deg]",
            x_ticks=(0, 90, 180, 270, 360),
            y_ticks=(0, 45, 90, 135, 180),
        )

    def describe(self) -> str:
        """``sphere, bandwidth b``."""
        return f"sphere, bandwidth {self.bandwidth}"

    def encode(
        self,
        points: torch.Tensor | np.ndarray,
        labels: torch.Tensor | np.ndarray | None = None,
        *,
        intensity: torch.Tensor | np.ndarray | None = None,
    ) -> Encoded:
        """Points `[N, 3]` -> :class:`Encoded` on the grid (``intensity`` is not an input of the sphere)."""
        sample = points_to_grid(
            points,
            self.bandwidth,
            labels=labels,
            normalization=self.normalization,
            max_label_range=self.max_label_range,
            max_range=self.max_range,
            spread=self.spread,
            height=self.height,
        )
        r = sample.point_range
        own = [self.normalization.apply(r), torch.ones_like(r)]
        if self.spread:  # a point's own spread: its depth behind its cell's winner (0 beyond the range)
            behind = r - sample.cell_range.reshape(-1).index_select(0, sample.cell_index)
            own.append(_squash_depth(torch.where(sample.point_in_range, behind, 0.0)))
        if sample.point_height is not None:
            own.append(sample.point_height)
        return Encoded(
            input=sample.grid,
            target=sample.cell_labels,
            occupancy=sample.occupancy,
            cell_range=sample.cell_range,
            point_cell=sample.cell_index,
            won_cell=sample.won_cell,
            point_range=r,
            point_uv=sample.point_uv,
            point_input=torch.stack(own, dim=1),
            point_target=sample.point_labels,
            point_in_range=sample.point_in_range,
        )

    def check_input_spec(self, spec: InputSpec) -> None:
        """ConfigError unless ``spec`` reads the sphere at this bandwidth with this projection's channels."""
        if spec.kind != self.kind or spec.in_channels != self.in_channels or spec.bandwidth != self.bandwidth:
            raise ConfigError(
                f"projection: the network reads {spec.kind} inputs with {spec.in_channels} channels at "
                f"bandwidth {spec.bandwidth}; this projection makes sphere inputs with {self.in_channels} "
                f"channels at bandwidth {self.bandwidth}"
            )

    def with_range_normalization(self, normalization: RangeNormalization) -> SphericalProjection:
        """A copy normalising the range channel with ``normalization``."""
        return SphericalProjection(
            self.bandwidth, normalization, self.max_label_range, self.max_range, self.channels
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for checkpoints: kind, bandwidth, normalization, max_label_range, max_range and
        channels."""
        return {
            "kind": self.kind,
            "bandwidth": self.bandwidth,
            "normalization": self.normalization.to_dict(),
            "max_label_range": self.max_label_range,
            "max_range": self.max_range,
            "channels": list(self.channels),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SphericalProjection:
        """Inverse of :meth:`to_dict` (``kind`` optional; ``max_range`` and ``channels`` optional: checkpoints
        written before they existed get the defaults)."""
        data = {k: v for k, v in data.items() if k != "kind"} if isinstance(data, Mapping) else data
        required = {"bandwidth", "normalization", "max_label_range"}
        if not isinstance(data, Mapping) or not required <= set(data) <= {*required, "max_range", "channels"}:
            raise ConfigError(
                "spherical projection: expected a mapping with keys 'bandwidth', 'normalization', "
                f"'max_label_range' (and 'max_range', 'channels'), got {data!r}"
            )
        return cls(
            bandwidth=data["bandwidth"],
            normalization=RangeNormalization.from_dict(data["normalization"]),
            max_label_range=data["max_label_range"],
            max_range=data.get("max_range", DEFAULT_MAX_RANGE),
            channels=data.get("channels"),
        )

    @classmethod
    def channels_for(cls, options: Mapping[str, Any]) -> int:
        """2, plus one each when ``options["channels"]`` names ``spread`` or ``height``."""
        return 1 + len(_check_sphere_channels(options.get("channels")))

    @classmethod
    def from_options(
        cls, options: Mapping[str, Any], spec: InputSpec, sensors: Sequence[object] = ()
    ) -> SphericalProjection:
        """The sphere at the network's bandwidth (``bandwidth``, when given, must equal it), the range
        normalisation from ``range_mean`` / ``range_std`` (the defaults where None), ``max_label_range``,
        ``max_range`` and ``channels``."""
        bandwidth = options.get("bandwidth")
        if bandwidth is not None and bandwidth != spec.bandwidth:
            raise ConfigError(
                f"config key 'projection.bandwidth': the model takes bandwidth {spec.bandwidth}, "
                f"got {bandwidth}"
            )
        default = RangeNormalization()
        mean, std = options.get("range_mean"), options.get("range_std")
        projection = cls(
            int(spec.bandwidth or 0),
            RangeNormalization(default.mean if mean is None else mean, default.std if std is None else std),
            options.get("max_label_range", DEFAULT_MAX_LABEL_RANGE),
            max_range_option(options),
            options.get("channels"),
        )
        projection.check_input_spec(spec)
        return projection
