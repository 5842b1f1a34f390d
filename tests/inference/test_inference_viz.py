"""sphnet.viz: class colours, empty cells, range shading, PNG output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sphnet.data.taxonomy import CLASS_COLORS
from sphnet.errors import InputArrayError
from sphnet.projection import RangeProjection, SphericalProjection
from sphnet.viz import EMPTY_COLOR, class_image, range_picture, save_prediction_png


def test_class_image_uses_the_taxonomy_palette_and_white_for_empty_cells() -> None:
    labels = np.array([[0, 1, 2], [3, 4, 5]])
    occupancy = np.array([[True, True, True], [True, True, False]])
    rgb = class_image(labels, occupancy)
    assert rgb.shape == (2, 3, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb[0], CLASS_COLORS[[0, 1, 2]])
    np.testing.assert_array_equal(rgb[1, :2], CLASS_COLORS[[3, 4]])
    np.testing.assert_array_equal(rgb[1, 2], EMPTY_COLOR)
    with pytest.raises(InputArrayError, match=r"0\.\.5"):
        class_image(np.array([[6]]))


def test_range_picture_is_darker_near_than_far_and_white_where_empty() -> None:
    grey = range_picture(np.array([[1.0, 10.0, 100.0, 0.0, -1.0]]))[0, :, 0]
    assert grey[0] < grey[1] < grey[2] < 255
    assert grey[3] == grey[4] == 255


@pytest.mark.parametrize("kind", ["sphere", "range_image"])
def test_save_prediction_png_writes_a_png(tmp_path: Path, kind: str) -> None:
    shape = (16, 16) if kind == "sphere" else (8, 64)
    rng = np.random.default_rng(0)
    labels = rng.integers(1, 6, size=shape)
    path = tmp_path / f"{kind}.png"
    save_prediction_png(
        path,
        labels,
        occupancy=rng.random(shape) > 0.3,
        cell_range=rng.uniform(1, 50, shape),
        cell_target=rng.integers(0, 6, size=shape),
        title="t",
        axes=(SphericalProjection(8) if kind == "sphere" else RangeProjection(height=8, width=64)).axes,
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temporary file


def test_point_bev_puts_each_point_in_its_cell_and_the_highest_wins() -> None:
    from sphnet.viz import point_bev

    points = np.array([[0.1, 0.1, 0.0], [0.1, 0.1, 2.0], [-10.05, 5.05, 0.0]], dtype=np.float32)
    image = point_bev(points, np.array([3, 1, 5]), half_size=20.0, cell=0.1)
    assert image.shape == (400, 400, 3)
    np.testing.assert_array_equal(image[198, 201], CLASS_COLORS[1])  # the higher of the two points above
    np.testing.assert_array_equal(image[149, 99], CLASS_COLORS[5])  # x = -10.05 m, y = 5.05 m
    assert (image == EMPTY_COLOR).all(axis=-1).sum() == 400 * 400 - 2


def test_point_range_view_colours_a_pixel_by_its_closest_point() -> None:
    from sphnet.viz import point_range_view

    direction = np.array([0.8, 0.6, 0.0], dtype=np.float32)
    points = np.stack([direction * 30, direction * 5, np.array([0.0, 10.0, 3.0], np.float32)])
    image = point_range_view(points, np.array([4, 2, 5]), height=8, width=64)
    colours = {tuple(c) for c in image.reshape(-1, 3).tolist()} - {tuple(EMPTY_COLOR.tolist())}
    assert colours == {tuple(CLASS_COLORS[2].tolist()), tuple(CLASS_COLORS[5].tolist())}  # 4 is hidden


def test_save_point_views_png_writes_prediction_beside_truth(tmp_path: Path) -> None:
    from sphnet.viz import save_point_views_png

    rng = np.random.default_rng(1)
    points = rng.normal(size=(500, 3)).astype(np.float32) * 10
    save_point_views_png(
        tmp_path / "v.png", points, rng.integers(1, 6, 500), rng.integers(0, 6, 500), title="t"
    )
    assert (tmp_path / "v.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_pictures_and_clouds_of_another_taxonomy_take_its_colours_and_legend(tmp_path: Path) -> None:
    from matplotlib.image import imread

    from sphnet.data.formats import write_ply
    from sphnet.data.taxonomy import load_taxonomy

    kitti = load_taxonomy("semantickitti19")
    labels = np.arange(20).reshape(4, 5)
    np.testing.assert_array_equal(class_image(labels, taxonomy=kitti), kitti.colors[labels])
    with pytest.raises(InputArrayError, match=r"0\.\.19"):
        class_image(np.array([[20]]), taxonomy=kitti)
    save_prediction_png(tmp_path / "k.png", labels, taxonomy=kitti, title="19 classes")
    picture = (imread(tmp_path / "k.png")[..., :3] * 255).round().astype(np.uint8).reshape(-1, 3)
    drawn = {tuple(c) for c in picture.tolist()}
    assert {tuple(c) for c in kitti.colors[1:].tolist()} <= drawn  # every class in panel and legend
    points = np.random.default_rng(1).normal(size=(20, 3)).astype(np.float32)
    write_ply(
        tmp_path / "k.ply", points, labels=labels.reshape(-1), colors=kitti.colorize(labels.reshape(-1))
    )
    from plyfile import PlyData

    vertex = PlyData.read(str(tmp_path / "k.ply"))["vertex"]
    np.testing.assert_array_equal(np.stack([vertex["red"], vertex["green"], vertex["blue"]], 1), kitti.colors)
