"""What every format module shares: the records readers return, checked byte reading, the split of named
fields into points / labels / features, and the argument checks of the writers.

Package-internal: the format modules and :mod:`sphnet.data.formats.core` import it; other code uses the
names that :mod:`sphnet.data.formats` exports.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sphnet.errors import InputArrayError, InputFileError

PathLike = str | os.PathLike[str]

# field / property names taken as semantic labels and instances, in order of preference
LABEL_FIELDS = ("label", "semantic", "semantic_label", "class", "labels", "classification")
INSTANCE_FIELDS = ("instance", "instance_id", "instances")


@dataclass(frozen=True)
class DecodedScan:
    """The arrays a point reader decodes from one file, before the row filtering of
    :func:`sphnet.data.formats.finish_scan` turns them into a :class:`~sphnet.data.formats.Scan`.

    Attributes:
        points: `[N, 3]` coordinates as stored: float64 when the file holds doubles, else float32.
        features: named per-point arrays, each `[N]` (or `[N, count]`).
        labels: `[N]` integer raw semantic ids stored in the file, or None.
        instances: `[N]` integer instance ids stored in the file, or None.
        metadata: reader-specific keys (``pcd_data``, ``ply_format``, ``las_point_format``, ``origin``,
            ``sensor``, ...), merged into ``Scan.metadata``.
        headerless: the file is bare records (KITTI, nuScenes) whose dtype and column count are guesses,
            so a mostly non-finite or implausible cloud is refused instead of filtered.
    """

    points: np.ndarray
    features: dict[str, np.ndarray] = field(default_factory=dict)
    labels: np.ndarray | None = None
    instances: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    headerless: bool = False


class LabelArrays(NamedTuple):
    """What a label reader returns (a tuple: ``semantic, instances = read_labels(path)``).

    Attributes:
        semantic: `[N]` int64 raw semantic ids of the dataset.
        instances: `[N]` int64 instance ids, or None when the file has none.
    """

    semantic: np.ndarray
    instances: np.ndarray | None


# ---- reading


def coordinate_dtype(dtype: np.dtype) -> type[np.floating]:
    """The dtype coordinates stored as ``dtype`` are read in: float64 for a float of 8 bytes or more in
    either byte order (a big-endian ``>f8`` is as precise as a native double), float32 otherwise."""
    dtype = np.dtype(dtype)
    return np.float64 if dtype.kind == "f" and dtype.itemsize >= 8 else np.float32


def read_bytes(path: Path) -> bytes:
    """The whole file; refuses an unreadable or empty one (:class:`InputFileError`)."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise InputFileError(path, f"cannot be read ({err.strerror or err})") from err
    if not data:
        raise InputFileError(path, "is empty (0 bytes)")
    return data


def check_nonempty(path: Path) -> None:
    """Refuse an unreadable or empty file before a third-party parser sees it."""
    try:
        size = path.stat().st_size
    except OSError as err:
        raise InputFileError(path, f"cannot be read ({err.strerror or err})") from err
    if size == 0:
        raise InputFileError(path, "is empty (0 bytes)")


def read_head(path: Path, size: int) -> bytes:
    """The first ``size`` bytes of the file (fewer when it is shorter), to check a format's mark."""
    try:
        with path.open("rb") as fh:
            return fh.read(size)
    except OSError as err:
        raise InputFileError(path, f"cannot be read ({err.strerror or err})") from err


def read_records(path: Path, columns: int, dtype: str, what: str) -> np.ndarray:
    """The file as `[N, columns]` records of ``dtype``; refuses a size that is not a whole number of them.

    ``what`` names the record layout in the error message.
    """
    data = read_bytes(path)
    rec = np.dtype(dtype).itemsize * columns
    if len(data) % rec:
        raise InputFileError(
            path,
            f"size {len(data)} bytes is not a multiple of the {rec}-byte record of "
            f"{what}; truncated file, or wrong format?",
        )
    return np.frombuffer(data, dtype=dtype).reshape(-1, columns)


def split_fields(
    path: Path, arrays: Mapping[str, np.ndarray], what: str, meta: dict[str, Any]
) -> DecodedScan:
    """Named fields of a self-describing file (PCD, PLY) -> x/y/z points, label and instance fields
    (first of :data:`LABEL_FIELDS` / :data:`INSTANCE_FIELDS` present), the rest features (padding ``_``
    skipped). ``what`` names the format in error messages."""
    xyz = np.stack([np.asarray(arrays[a]).reshape(-1) for a in ("x", "y", "z")], axis=1)
    xyz = xyz.astype(coordinate_dtype(xyz.dtype), copy=False)
    labels = instances = None
    lname = next((f for f in LABEL_FIELDS if f in arrays), None)
    iname = next((f for f in INSTANCE_FIELDS if f in arrays), None)
    for name, kind in ((lname, "label"), (iname, "instance")):
        if name is None:
            continue
        vals = np.asarray(arrays[name]).reshape(xyz.shape[0], -1)[:, 0]
        if vals.dtype.kind == "f":
            if not (np.all(np.isfinite(vals)) and np.all(vals == np.round(vals))):
                raise InputFileError(path, f"{what} {kind} field '{name}' has non-integer values")
        vals = vals.astype(np.int64)
        if kind == "label":
            labels = vals
        else:
            instances = vals
    features = {}
    for name, arr in arrays.items():
        if name in ("x", "y", "z", lname, iname, "_"):
            continue
        a = np.asarray(arr)
        a = a.reshape(a.shape[0]) if a.ndim == 2 and a.shape[1] == 1 else a
        # native byte order; doubles (timestamps) stay float64 whatever their byte order
        native = a.dtype.newbyteorder("=")
        features[name] = a.astype(coordinate_dtype(a.dtype) if a.dtype.kind == "f" else native)
    return DecodedScan(xyz, features, labels, instances, meta)


# ---- writer arguments


def as_points(path: PathLike, points: np.ndarray) -> np.ndarray:
    """``points`` as an array `[N, 3]`, else :class:`InputArrayError` naming the file to be written."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputArrayError(f"{path}: expected points [N, 3], got {points.shape}")
    return points


def as_per_point(path: PathLike, name: str, values: np.ndarray | None, n: int) -> np.ndarray | None:
    """``values`` as an array `[n]` or `[n, k]` (None stays None), else :class:`InputArrayError`."""
    if values is None:
        return None
    values = np.asarray(values)
    if values.ndim not in (1, 2) or values.shape[0] != n:
        raise InputArrayError(f"{path}: expected {name} [{n}] (or [{n}, k]), got {values.shape}")
    return values


def as_id_range(path: PathLike, name: str, values: np.ndarray, high: int) -> np.ndarray:
    """``values`` as int64 `[N]` of ids in ``[0, high]``, else :class:`InputArrayError`."""
    ids = np.asarray(values)
    if ids.ndim != 1 or (ids.size and (ids.min() < 0 or ids.max() > high)):
        raise InputArrayError(
            f"{path}: {name} must be a 1-D array of values in [0, {high}], got shape {ids.shape}"
            + (f" with values in [{ids.min()}, {ids.max()}]" if ids.size and ids.ndim == 1 else "")
        )
    return ids.astype(np.int64)
