"""Sensor pictures (range image + bird's-eye view)."""

from __future__ import annotations

import numpy as np

from sphnet.data.sensors import load_sensor
from sphnet.data.simulate import generate_scene, scan_scene
from sphnet.data.simulate.pictures import bev_image, label_colors, range_image, write_sensor_picture


def test_picture_is_a_small_png(tmp_path):
    out = write_sensor_picture(tmp_path / "vlp16.png", "vlp16")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) < 300_000


def test_range_image_has_one_pixel_per_return_and_road_is_coloured():
    scan = scan_scene(generate_scene("urban", 0), "vlp16")
    img = range_image(scan, load_sensor("vlp16"))
    assert img.shape == (16, 1800, 3)
    assert (img.sum(-1) > 0).sum() == len(scan)  # black only where there is no return
    assert (img.reshape(-1, 3) == label_colors(np.array([40]))[0]).all(-1).any()
    assert bev_image(scan).shape == (400, 400, 3)
