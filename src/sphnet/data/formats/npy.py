"""``.npy`` point clouds and label arrays (numpy's single-array format; S2AE's N x 5 layout).

A scan is a numeric array `[N, 3|4|5]`: ``x, y, z[, intensity[, label]]``. A label file is an integer
array `[N]` (semantic ids) or `[N, 2]` (semantic, instance). Never unpickled: object arrays are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sphnet._io import atomic_open
from sphnet.data.formats._common import (
    DecodedScan,
    LabelArrays,
    PathLike,
    as_per_point,
    as_points,
    check_nonempty,
    coordinate_dtype,
    read_head,
)
from sphnet.errors import InputArrayError, InputFileError

__all__ = ["read_npy", "read_npy_label", "write_npy"]


def _load_npy(path: Path) -> np.ndarray:
    check_nonempty(path)
    if read_head(path, 6) != b"\x93NUMPY":
        raise InputFileError(path, "is not a .npy file (it does not start with numpy's '\\x93NUMPY' mark)")
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as err:
        raise InputFileError(
            path,
            f"cannot be loaded without pickle ({err}); object arrays (S2AE "
            "archives of ragged clouds) are not read: one cloud a file",
        ) from err
    except (OSError, EOFError) as err:
        raise InputFileError(path, f"is not a valid .npy file or is truncated ({err})") from err
    if not isinstance(arr, np.ndarray):
        raise InputFileError(path, "holds an archive, not one array; name it .npz")
    return arr


def read_npy(path: Path) -> DecodedScan:
    """Points `[N, 3]` (float64 if stored so), feature ``intensity`` (column 4) and labels (column 5).

    Raises:
        InputFileError: not a numeric `[N, 3|4|5]` array, a non-integer label column, a pickled array.
    """
    arr = _load_npy(path)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4, 5) or arr.dtype.kind not in "fiu":
        raise InputFileError(
            path,
            "expected a numeric array [N, 3|4|5] (x, y, z[, intensity[, label]]), "
            f"got {arr.dtype} {arr.shape}",
        )
    xyz = arr[:, :3].astype(coordinate_dtype(arr.dtype))
    features = {"intensity": arr[:, 3].astype(np.float32)} if arr.shape[1] >= 4 else {}
    labels = None
    if arr.shape[1] == 5:
        col = arr[:, 4]
        ok = np.isfinite(col) & (col == np.round(col)) if col.dtype.kind == "f" else np.ones(len(col), bool)
        if not ok.all():
            raise InputFileError(path, "column 5 (label) has non-integer values")
        labels = col.astype(np.int64)
    return DecodedScan(xyz, features, labels)


def read_npy_label(path: Path) -> LabelArrays:
    """Semantic ids `[N]` int64 and instance ids (column 2 of an `[N, 2]` array, else None)."""
    arr = _load_npy(path)
    if arr.dtype.kind not in "iu" or arr.ndim not in (1, 2) or (arr.ndim == 2 and arr.shape[1] not in (1, 2)):
        raise InputFileError(
            path, f"labels must be an integer array [N] or [N, 2], got {arr.dtype} {arr.shape}"
        )
    arr = arr.astype(np.int64).reshape(arr.shape[0], -1)
    return LabelArrays(arr[:, 0].copy(), (arr[:, 1].copy() if arr.shape[1] == 2 else None))


def write_npy(
    path: PathLike, points: np.ndarray, intensity: np.ndarray | None = None, labels: np.ndarray | None = None
) -> None:
    """Write ``[N, 3|4|5]`` float32 (x, y, z[, intensity[, label]]) as ``.npy`` (S2AE's N x 5 layout).

    A label column needs an intensity column (zeros are written when ``intensity`` is None).

    Raises:
        InputArrayError: an array of the wrong shape, or labels of magnitude >= 2**24 (not exact in
            float32).
    """
    points = as_points(path, points)
    n = points.shape[0]
    cols = [points.astype(np.float32)]
    if intensity is not None or labels is not None:
        inten = np.zeros(n) if intensity is None else as_per_point(path, "intensity", intensity, n)
        cols.append(inten.reshape(n, 1))
    if labels is not None:
        labels = as_per_point(path, "labels", labels, n)
        if labels.size and np.abs(labels).max() >= 1 << 24:
            raise InputArrayError(f"{path}: labels >= 2**24 are not exact in float32; use write_npz")
        cols.append(labels.reshape(n, 1))
    arr = np.concatenate([c.astype(np.float32) for c in cols], axis=1)
    with atomic_open(path, "wb") as fh:
        np.save(fh, arr, allow_pickle=False)
