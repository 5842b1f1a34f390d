"""Pictures of predictions on the sphere's grid or a range image, coloured by class (PNG, matplotlib Agg).

Conventions: images are `[H, W]` = `[beta, alpha]` on the sphere's SOFT grid (row 0 = polar angle near 0,
i.e. straight up; column 0 = azimuth 0 = +x, azimuth growing to the right, counter-clockwise seen from
above) or `[row, col]` on a range image (row 0 = top of the field of view, column 0 looking backwards).
Colours and legends: those of the taxonomy drawn (:class:`sphnet.data.taxonomy.Taxonomy`, default
``sphnet5``); empty cells are drawn white so that they differ from class 0 (ignore, black). Every PNG is
written atomically.
"""

from __future__ import annotations

import io
import math
import os
from typing import Any

import numpy as np

from sphnet._io import atomic_open
from sphnet.data.taxonomy import SPHNET5, Taxonomy
from sphnet.errors import InputArrayError
from sphnet.projection import ImageAxes

__all__ = [
    "EMPTY_COLOR",
    "class_image",
    "point_bev",
    "point_range_view",
    "range_picture",
    "save_point_views_png",
    "save_prediction_png",
]

#: RGB of cells without a point.
EMPTY_COLOR = np.array([255, 255, 255], dtype=np.uint8)


def class_image(
    labels: np.ndarray, occupancy: np.ndarray | None = None, taxonomy: Taxonomy = SPHNET5
) -> np.ndarray:
    """RGB image `[H, W, 3]` uint8 of class ids `[H, W]` (0..C-1 of ``taxonomy``); cells where
    ``occupancy`` `[H, W]` is False get :data:`EMPTY_COLOR`."""
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise InputArrayError(f"labels: expected a class image [H, W], got shape {list(labels.shape)}")
    last = taxonomy.num_classes - 1
    if labels.size and (labels.min() < 0 or labels.max() > last):
        raise InputArrayError(
            f"labels: expected class ids 0..{last} (taxonomy '{taxonomy.name}'), "
            f"got {labels.min()}..{labels.max()}"
        )
    rgb = taxonomy.colors[labels.astype(np.int64)].copy()
    if occupancy is not None:
        occupancy = np.asarray(occupancy, dtype=bool)
        if occupancy.shape != labels.shape:
            raise InputArrayError(
                f"occupancy: expected shape {list(labels.shape)}, got {list(occupancy.shape)}"
            )
        rgb[~occupancy] = EMPTY_COLOR
    return rgb


def range_picture(cell_range: np.ndarray) -> np.ndarray:
    """Grey image `[H, W, 3]` uint8 of ranges `[H, W]` in metres: near = dark, far = light (log scale,
    1 m .. 100 m), empty cells (range <= 0 or not finite) white."""
    r = np.asarray(cell_range, dtype=np.float64)
    empty = ~np.isfinite(r) | (r <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.log10(np.where(empty, 1.0, r)) / 2.0, 0.0, 1.0)  # log10(100 m) = 2
    grey = np.round(30 + 190 * t).astype(np.uint8)
    grey[empty] = 255
    return np.repeat(grey[..., None], 3, axis=-1)


def _legend(fig: Any, taxonomy: Taxonomy, ncol: int, fontsize: int, extra: list[Any], bottom: float) -> float:
    """The taxonomy's colours as a legend of ``ncol`` columns below the panels; returns the figure height
    fraction it takes: ``bottom`` for up to six classes (the five-class figures keep their layout), else the
    figure grows by the legend's rows and the fraction is theirs."""
    from matplotlib.patches import Patch

    handles = [
        Patch(facecolor=taxonomy.colors[c] / 255.0, edgecolor="0.5", label=taxonomy.class_names[c])
        for c in range(taxonomy.num_classes)
    ] + extra
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=fontsize, frameon=False)
    if taxonomy.num_classes <= 6:
        return bottom
    width, height = fig.get_size_inches()
    grow = 0.18 * math.ceil(len(handles) / ncol)  # inches per legend row at these font sizes
    fig.set_size_inches(width, height + grow)
    return (grow + 0.1) / (height + grow)


def save_prediction_png(
    path: str | os.PathLike[str],
    cell_labels: np.ndarray,
    *,
    occupancy: np.ndarray | None = None,
    cell_range: np.ndarray | None = None,
    cell_target: np.ndarray | None = None,
    title: str | None = None,
    axes: ImageAxes | None = None,
    dpi: int = 110,
    taxonomy: Taxonomy = SPHNET5,
) -> None:
    """Write a PNG with one panel per image: input range (if given), prediction, ground truth (if given).

    Args:
        path: output ``.png``.
        cell_labels: `[H, W]` predicted class per cell (0..C-1 of ``taxonomy``).
        occupancy: `[H, W]` bool, cell holds a point (None: every cell does).
        cell_range: `[H, W]` range of each cell's closest point in metres (<= 0 empty).
        cell_target: `[H, W]` ground-truth class per cell (0 = ignore / none).
        title: figure title.
        axes: how to draw the projection's image (``projection.axes``); None: plain pixel axes.
        taxonomy: the classes of the labels (colours and legend).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    cell_labels = np.asarray(cell_labels)
    panels: list[tuple[str, np.ndarray]] = []
    if cell_range is not None:
        panels.append(("input: range of the closest point", range_picture(cell_range)))
    panels.append(("prediction", class_image(cell_labels, occupancy, taxonomy)))
    if cell_target is not None:
        panels.append(("ground truth", class_image(np.asarray(cell_target), occupancy, taxonomy)))
    h, w = cell_labels.shape
    aspect = w / h
    panel_w = 4.2 if aspect <= 2 else min(12.0, 2.0 * aspect)
    panel_h = panel_w / aspect + 0.6
    fig = Figure(figsize=(panel_w, panel_h * len(panels) + 1.1), dpi=dpi)
    subplots = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    layout = ImageAxes(extent=None, x_label="column", y_label="row") if axes is None else axes
    for ax, (name, image) in zip(subplots, panels, strict=True):
        ax.imshow(image, interpolation="nearest", extent=layout.extent, aspect="auto")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(layout.x_label, fontsize=8)
        ax.set_ylabel(layout.y_label, fontsize=8)
        if layout.x_ticks is not None:
            ax.set_xticks(list(layout.x_ticks))
        if layout.y_ticks is not None:
            ax.set_yticks(list(layout.y_ticks))
        ax.tick_params(labelsize=7)
    empty = Patch(facecolor=EMPTY_COLOR / 255.0, edgecolor="0.5", label="no point")
    bottom = _legend(fig, taxonomy, 4, 7, [empty], 0.06)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 0.97 if title else 1.0))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    with atomic_open(path, "wb") as fh:
        fh.write(buf.getvalue())


def point_range_view(
    points: np.ndarray,
    labels: np.ndarray,
    *,
    height: int = 64,
    width: int = 1024,
    taxonomy: Taxonomy = SPHNET5,
) -> np.ndarray:
    """RGB `[height, width, 3]` uint8: every point at its direction on a range image spanning the cloud's
    own elevations (lidar-bonnetal's row and column formulas, :mod:`sphnet.projection.range_image`), the
    pixel taking the class colour of its closest point; white where no point falls."""
    from sphnet.data.transforms import elevation_deg
    from sphnet.projection.range_image import project_points

    pts = np.asarray(points, dtype=np.float32)
    labels = np.asarray(labels, dtype=np.int64)
    if pts.ndim != 2 or pts.shape[1] != 3 or labels.shape != (len(pts),):
        raise InputArrayError(f"points / labels: expected [N, 3] and [N], got {pts.shape} and {labels.shape}")
    elevation = elevation_deg(pts)
    up, down = float(np.max(elevation)) + 0.1, float(np.min(elevation)) - 0.1
    image = project_points(pts, height=height, width=width, fov_up_deg=up, fov_down_deg=down, labels=labels)
    return class_image(image.labels.numpy(), image.mask.numpy(), taxonomy)


def point_bev(
    points: np.ndarray,
    labels: np.ndarray,
    *,
    half_size: float = 40.0,
    cell: float = 0.2,
    taxonomy: Taxonomy = SPHNET5,
) -> np.ndarray:
    """RGB bird's-eye view `[2 S, 2 S, 3]` uint8 (S = half_size / cell), x to the right, y up, the sensor in
    the centre: each cell takes the class colour of its highest point; white where empty."""
    pts = np.asarray(points, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.int64)
    side = round(2 * half_size / cell)
    col = np.floor((pts[:, 0] + half_size) / cell).astype(np.int64)
    row = np.floor((half_size - pts[:, 1]) / cell).astype(np.int64)
    inside = (col >= 0) & (col < side) & (row >= 0) & (row < side)
    order = np.argsort(pts[inside, 2], kind="stable")  # later (higher) points overwrite lower ones
    flat = (row[inside] * side + col[inside])[order]
    grid = np.full(side * side, -1, dtype=np.int64)
    grid[flat] = labels[inside][order]
    occupied = grid >= 0
    return class_image(
        np.where(occupied, grid, 0).reshape(side, side), occupied.reshape(side, side), taxonomy
    )


def save_point_views_png(
    path: str | os.PathLike[str],
    points: np.ndarray,
    predicted: np.ndarray,
    truth: np.ndarray | None = None,
    *,
    title: str | None = None,
    dpi: int = 100,
    taxonomy: Taxonomy = SPHNET5,
) -> None:
    """A PNG of one scan per point: its range view and its bird's-eye view (:func:`point_range_view`,
    :func:`point_bev`), the prediction beside the ground truth when ``truth`` is given, coloured and
    explained by ``taxonomy``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    columns = [("prediction", predicted)] + ([] if truth is None else [("ground truth", truth)])
    fig = Figure(figsize=(7.0 * len(columns), 9.2), dpi=dpi)
    grid = fig.add_gridspec(2, len(columns), height_ratios=[1, 3.2])
    for j, (name, labels) in enumerate(columns):
        top, bottom = fig.add_subplot(grid[0, j]), fig.add_subplot(grid[1, j])
        top.imshow(
            point_range_view(points, labels, taxonomy=taxonomy), interpolation="nearest", aspect="auto"
        )
        top.set_title(f"{name}: range view (azimuth across, elevation down)", fontsize=9)
        top.set_xticks([])
        top.set_yticks([])
        bev = point_bev(points, labels, taxonomy=taxonomy)
        bottom.imshow(bev, interpolation="nearest", extent=(-40, 40, -40, 40))
        bottom.set_title(f"{name}: bird's-eye view (highest point per 0.2 m cell)", fontsize=9)
        bottom.set_xlabel("x [m]", fontsize=8)
        bottom.set_ylabel("y [m]", fontsize=8)
        bottom.tick_params(labelsize=7)
    bottom = _legend(fig, taxonomy, 6, 8, [], 0.04)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 0.96 if title else 1.0))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    with atomic_open(path, "wb") as fh:
        fh.write(buf.getvalue())
