"""``.npz`` point clouds (numpy archives of named arrays; A2D2's layout is read too).

The points are the float array `[N, 3]` named ``points`` (or ``xyz``, ``pcloud_points``); ``labels`` and
``instances`` integer `[N]` (also named ``label`` / ``semantic`` / ``instance``); every other array with N
rows is a feature (A2D2's ``reflectance`` is read as ``intensity``). Never unpickled.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from sphnet._io import atomic_open
from sphnet.data.formats._common import (
    DecodedScan,
    PathLike,
    as_per_point,
    as_points,
    check_nonempty,
    coordinate_dtype,
    read_head,
)
from sphnet.errors import InputArrayError, InputFileError

__all__ = ["read_npz", "write_npz"]

_NPZ_POINT_KEYS = ("points", "xyz", "pcloud_points")
_NPZ_ALIASES = {
    "reflectance": "intensity",
    "pcloud_attr.reflectance": "intensity",
    "label": "labels",
    "semantic": "labels",
    "instance": "instances",
}
_RESERVED = ("points", "labels", "instances")


def read_npz(path: Path) -> DecodedScan:
    """Points `[N, 3]` (float64 if stored so), labels, instances and per-point features of an archive.

    Raises:
        InputFileError: not an archive, truncated, no points array, labels or intensity of the wrong form.
    """
    check_nonempty(path)
    if read_head(path, 2) != b"PK":
        raise InputFileError(path, "is not a .npz archive (it does not start with the 'PK' of a zip file)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except ValueError as err:
        raise InputFileError(path, f"cannot be loaded without pickle ({err})") from err
    except Exception as err:  # zipfile.BadZipFile, EOFError, OSError
        raise InputFileError(
            path, f"is not a valid .npz archive or is truncated ({type(err).__name__})"
        ) from err
    key = next((k for k in _NPZ_POINT_KEYS if k in arrays), None)
    if key is None:
        raise InputFileError(
            path,
            f"has no points array (looked for {', '.join(_NPZ_POINT_KEYS)}; "
            f"found {', '.join(arrays) or 'nothing'})",
        )
    pts = arrays.pop(key)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype.kind != "f":
        raise InputFileError(path, f"'{key}' must be a float array [N, 3], got {pts.dtype} {pts.shape}")
    n = pts.shape[0]
    named = {_NPZ_ALIASES.get(k, k): v for k, v in arrays.items()}
    labels = named.pop("labels", None)
    instances = named.pop("instances", None)
    for name, arr in (("labels", labels), ("instances", instances)):
        if arr is None:
            continue
        if arr.shape != (n,) or arr.dtype.kind not in "iu":
            raise InputFileError(
                path, f"'{name}' must be an integer array [{n}], got {arr.dtype} {arr.shape}"
            )
    features = {}
    for name, arr in named.items():
        if arr.ndim >= 1 and arr.shape[0] == n:
            features[name] = arr.astype(np.float32) if name == "intensity" else arr
        elif arr.ndim >= 1 and arr.shape[0] != n and name == "intensity":
            raise InputFileError(path, f"'intensity' has {arr.shape[0]} rows, points have {n}")
    return DecodedScan(
        pts.astype(coordinate_dtype(pts.dtype)),
        features,
        None if labels is None else labels.astype(np.int64),
        None if instances is None else instances.astype(np.int64),
    )


def write_npz(
    path: PathLike,
    points: np.ndarray,
    features: Mapping[str, np.ndarray] | None = None,
    labels: np.ndarray | None = None,
    instances: np.ndarray | None = None,
) -> None:
    """Write an ``.npz`` archive: ``points`` `[N, 3]` float32, each feature by name, ``labels`` and
    ``instances`` `[N]` int64 when given (read back by :func:`~sphnet.data.formats.read_scan`).

    Raises:
        InputArrayError: an array of the wrong shape, or a feature named ``points``, ``labels`` or
            ``instances``.
    """
    points = as_points(path, points)
    n = points.shape[0]
    arrays: dict[str, np.ndarray] = {"points": points.astype(np.float32)}
    for name, values in (features or {}).items():
        if name in _RESERVED:
            raise InputArrayError(
                f"{path}: feature name '{name}' is reserved ({', '.join(_RESERVED)}); rename the feature"
            )
        arrays[name] = as_per_point(path, name, values, n)
    if labels is not None:
        arrays["labels"] = as_per_point(path, "labels", labels, n).astype(np.int64)
    if instances is not None:
        arrays["instances"] = as_per_point(path, "instances", instances, n).astype(np.int64)
    with atomic_open(path, "wb") as fh:
        np.savez(fh, **arrays)
