"""A2D2 (Audi) semantic LiDAR, labelled through the camera label images.

Layout (``ROOT`` = the semantic set): ``ROOT/cams_lidars.json`` (camera models), ``ROOT/class_list.json``
(``"#rrggbb": "class name"``), and per drive ``ROOT/<drive>/lidar/cam_<view>/*_lidar_<view>_*.npz``
(``points`` `[N, 3]` in the vehicle frame, ``reflectance``, ``row``, ``col`` = pixel of the point in the
*undistorted* camera image) with ``ROOT/<drive>/label/cam_<view>/*_label_<view>_*.png`` (RGB class colours,
*distorted* as recorded).

Labels: each point's ``(row, col)`` is sent through the camera's lens model into the distorted label image
(the mapping ``cv2.undistort`` evaluates for every pixel), and the nearest pixel's colour gives the class
name, whose index in ``label_maps/a2d2.yaml`` (0..54) is the raw id; colours missing from
``class_list.json`` and points outside the image get raw id 255. Nearest-pixel lookup, unlike the
original's bilinear undistortion of the image, never invents colours at class boundaries.

Lens models, for normalised undistorted coordinates ``(x, y) = K_new^-1 (col, row)``:
    Telecam (radial-tangential, D = k1 k2 p1 p2 k3): ``r2 = x^2 + y^2``,
    ``x_d = x (1 + k1 r2 + k2 r2^2 + k3 r2^3) + 2 p1 x y + p2 (r2 + 2 x^2)`` (y likewise);
    Fisheye (equidistant, D = k1..k4): ``theta = atan(r)``,
    ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``, ``x_d = x theta_d / r``;
then ``(col_d, row_d) = K_orig (x_d, y_d)`` with ``K_new = CamMatrix``, ``K_orig = CamMatrixOriginal``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from sphnet.data.datasets._base import LidarDataset, PathLike, visible_files
from sphnet.data.formats import Scan, read_scan
from sphnet.data.taxonomy import LabelMap, load_label_map
from sphnet.errors import InputFileError, OptionalDependencyError

__all__ = ["UNKNOWN_COLOUR_ID", "A2D2Dataset", "distort_pixels"]

#: Raw id given to pixels whose colour is not in class_list.json, and to points outside the image.
UNKNOWN_COLOUR_ID = 255


def distort_pixels(
    cols: np.ndarray, rows: np.ndarray, camera: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray]:
    """Map pixels `[N]` of the undistorted image to `[N]` float pixels of the original (distorted) image.

    ``camera`` is one entry of ``cams_lidars.json["cameras"]`` (``CamMatrix``, ``CamMatrixOriginal``,
    ``Distortion``, ``Lens`` = ``Telecam`` or ``Fisheye``); formulas in the module docstring.
    """
    k_new = np.asarray(camera["CamMatrix"], dtype=np.float64).reshape(3, 3)
    k_dist = np.asarray(camera["CamMatrixOriginal"], dtype=np.float64).reshape(3, 3)
    d = np.asarray(camera["Distortion"], dtype=np.float64).ravel()
    lens = str(camera.get("Lens", "Telecam"))
    y = (rows - k_new[1, 2]) / k_new[1, 1]
    x = (cols - k_new[0, 2] - k_new[0, 1] * y) / k_new[0, 0]
    if lens == "Fisheye":
        k = np.zeros(4)
        k[: min(4, d.size)] = d[:4]
        r = np.hypot(x, y)
        theta = np.arctan(r)
        t2 = theta * theta
        theta_d = theta * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
        scale = np.divide(theta_d, r, out=np.ones_like(r), where=r > 1e-12)
        xd, yd = x * scale, y * scale
    elif lens == "Telecam":
        k = np.zeros(5)
        k[: min(5, d.size)] = d[:5]
        k1, k2, p1, p2, k3 = k
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    else:
        raise ValueError(f"unknown A2D2 lens '{lens}' (expected Telecam or Fisheye)")
    return k_dist[0, 0] * xd + k_dist[0, 1] * yd + k_dist[0, 2], k_dist[1, 1] * yd + k_dist[1, 2]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise InputFileError(path, "A2D2 file is missing") from err
    except (OSError, json.JSONDecodeError) as err:
        raise InputFileError(path, f"is not valid JSON ({err})") from err


class A2D2Dataset(LidarDataset):
    """A2D2 per-camera LiDAR files (each a partial field of view, several VLP-16s merged).

    Args:
        root: the semantic set's root (holding ``cams_lidars.json`` and ``class_list.json``).
        split: ``all`` (no official LiDAR split).
        cameras: views to keep (``front_center``, ...); all when None.
        undistort: map points into the distorted label image through the lens model (default True;
            False looks the label image up at the stored row/col directly).
        label_map: raw -> class map (default ``a2d2``).
    """

    name = "a2d2"
    default_sensor = "vlp16"
    default_label_map = "a2d2"

    def __init__(
        self,
        root: PathLike,
        split: str = "all",
        *,
        cameras: list[str] | None = None,
        undistort: bool = True,
        label_map: str | PathLike | LabelMap | None = None,
    ) -> None:
        super().__init__(root, split, label_map=label_map)
        self._check_split(split)
        self.undistort = undistort
        self._cameras = _read_json(self.root / "cams_lidars.json").get("cameras", {}) if undistort else {}
        class_list = _read_json(self.root / "class_list.json")
        index = {_norm(v): k for k, v in load_label_map("a2d2").raw_names.items() if k != UNKNOWN_COLOUR_ID}
        # colour -> raw id as one lookup table over 24-bit RGB codes
        self._colour_ids: dict[int, int] = {}
        for hexcode, cname in class_list.items():
            try:
                code = int(str(hexcode).lstrip("#"), 16)
            except ValueError as err:
                raise InputFileError(self.root / "class_list.json", f"bad colour key {hexcode!r}") from err
            if _norm(cname) not in index:
                raise InputFileError(self.root / "class_list.json", f"unknown A2D2 class name {cname!r}")
            self._colour_ids[code] = index[_norm(cname)]
        for npz in visible_files(self.root, "*/lidar/cam_*/*.npz"):
            view = npz.parent.name[len("cam_") :]
            if cameras is not None and view not in cameras:
                continue
            label = (
                npz.parent.parent.parent
                / "label"
                / npz.parent.name
                / npz.name.replace("_lidar_", "_label_").replace(".npz", ".png")
            )
            self._items.append((view, npz, label if label.is_file() else None))

    def _pixel_labels(self, png: Path, scan: Scan, view: str) -> np.ndarray:
        try:
            from PIL import Image
        except ImportError as err:
            raise OptionalDependencyError("pillow", "a2d2", "reading A2D2 label images") from err
        try:
            with Image.open(png) as img:
                rgb = np.asarray(img.convert("RGB"), dtype=np.int64)
        except OSError as err:
            raise InputFileError(png, f"label image cannot be read ({err})") from err
        for key in ("row", "col"):
            if key not in scan.features:
                raise InputFileError(scan.metadata["path"], f"A2D2 npz has no '{key}' array")
        rows = scan.features["row"].astype(np.float64)
        cols = scan.features["col"].astype(np.float64)
        if self.undistort:
            if view not in self._cameras:
                raise InputFileError(self.root / "cams_lidars.json", f"no camera '{view}'")
            cols, rows = distort_pixels(cols, rows, self._cameras[view])
        r = np.floor(rows + 0.5).astype(np.int64)
        c = np.floor(cols + 0.5).astype(np.int64)
        h, w = rgb.shape[:2]
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        codes = np.full(r.shape, -1, dtype=np.int64)
        px = rgb[r[inside], c[inside]]
        codes[inside] = (px[:, 0] << 16) | (px[:, 1] << 8) | px[:, 2]
        table = np.array(sorted(self._colour_ids.items()), dtype=np.int64).reshape(-1, 2)  # [K, (code, id)]
        pos = np.clip(np.searchsorted(table[:, 0], codes), 0, max(len(table) - 1, 0))
        raw = np.full(r.shape, UNKNOWN_COLOUR_ID, dtype=np.int64)
        if len(table):
            hit = table[pos, 0] == codes
            raw[hit] = table[pos[hit], 1]
        return raw

    def _read(self, item: object) -> tuple[Scan, str, str]:
        view, npz, png = item  # type: ignore[misc]
        scan = read_scan(npz, "npz", find_labels=False)
        if png is not None:
            scan.labels = self._pixel_labels(png, scan, view)
            scan.metadata["label_path"] = str(png)
        scan.metadata.update(sensor=self.default_sensor, camera=view, frame="vehicle")
        drive = npz.parent.parent.parent.name
        return scan, self.default_sensor, f"{drive}/{view}/{npz.stem}"


def _norm(name: str) -> str:
    return " ".join(str(name).lower().split())
