"""Reading a scan whatever its format: the :class:`Scan` record, :func:`read_scan`, :func:`read_labels`,
label-file discovery, the row filtering every reader's output goes through (:func:`finish_scan`) and the
sensor-frame rule of segmentation (:func:`to_sensor_frame`).

Sensor frame: sphnet segments a scan as its sensor saw it, the sensor at the origin (the SphNet sphere and
range images are centred there). A LiDAR driver writes scans so; a georeferenced scan (UTM coordinates
x ~ 5e5, y ~ 5e6) or a map tile is not, and projected from the origin its points would all fall in a few
cells far away. :func:`to_sensor_frame` refuses a cloud whose median range from the file's origin exceeds
:data:`SENSOR_FRAME_MAX_M`, naming the fix: the sensor's position in the file's coordinates
(``--sensor-origin X Y Z``), by which the points are re-centred.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sphnet.data.formats._common import DecodedScan, LabelArrays, PathLike, coordinate_dtype
from sphnet.data.formats.registry import label_file_format, point_format, point_format_of, scan_stem
from sphnet.errors import InputArrayError, InputFileError, UnknownFormatError

__all__ = [
    "SENSOR_FRAME_MAX_M",
    "ZERO_RANGE_M",
    "Scan",
    "find_label_file",
    "finish_scan",
    "read_labels",
    "read_scan",
    "to_sensor_frame",
]

#: Points closer to the origin than this (metres) are "at the origin": dropped, counted.
ZERO_RANGE_M = 1e-6
#: A cloud whose median range from its sensor exceeds this (metres) is not in its sensor's frame: no LiDAR
#: sees half of its returns beyond 1 km (the projections end at 300 m), a georeferenced cloud always does.
SENSOR_FRAME_MAX_M = 1000.0


@dataclass
class Scan:
    """One LiDAR scan as read from disk.

    Attributes:
        points: `[N, 3]` float32 coordinates in metres (frame as stored in the file).
        features: named per-point arrays, each `[N]` (or `[N, count]`), e.g. ``"intensity"``.
        labels: `[N]` int64 raw semantic ids of the dataset, or None when the scan has no labels.
        instances: `[N]` int64 instance ids, or None.
        metadata: ``path``, ``format``, ``label_path``, ``points_read`` (rows in the file),
            ``dropped_nonfinite``, ``dropped_zero_range``, ``duplicates`` (points whose coordinates
            bitwise equal an earlier point's; kept), ``kept_rows`` (`[N]` file row of each point, only
            when rows were dropped), ``sensor`` (name or None) and reader-specific keys.

    Raises:
        InputArrayError: (on construction) an array whose shape does not match ``points``.
    """

    points: np.ndarray
    features: dict[str, np.ndarray] = field(default_factory=dict)
    labels: np.ndarray | None = None
    instances: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.points.shape[0]
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise InputArrayError(f"Scan.points must be [N, 3], got {self.points.shape}")
        for name, arr in self.features.items():
            if arr.shape[0] != n:
                raise InputArrayError(f"Scan feature '{name}' has {arr.shape[0]} rows, expected {n}")
        for name, arr in (("labels", self.labels), ("instances", self.instances)):
            if arr is not None and arr.shape != (n,):
                raise InputArrayError(f"Scan.{name} must be [{n}], got {arr.shape}")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def intensity(self) -> np.ndarray | None:
        """`[N]` intensity / remission, or None when the file has none."""
        return self.features.get("intensity")


# --------------------------------------------------------------------------------------------------
# label discovery


def find_label_file(path: PathLike, format: str | None = None) -> Path | None:
    """Label file beside a scan in an official layout, or None when there is none.

    The point format's conventions (``label_layouts`` and ``label_beside`` of its
    :class:`~sphnet.data.formats.registry.PointFormat`), tried in order:

    * ``.../velodyne/000123.bin`` -> ``.../labels/000123.label`` (SemanticKITTI, POSS, USL, simulator);
    * ``.../PLY/name.ply`` -> ``.../Label/nameLabel.txt`` (PC-Urban);
    * otherwise a ``.label`` file with the same stem in the same folder.

    nuScenes-lidarseg labels are found through its tables (``sphnet.data.datasets``).

    Args:
        path: the scan file.
        format: its point format (a ``format=`` value); from the extension when None. A file whose
            extension is not registered gets the conventions of KITTI scans.
    """
    p = Path(path)
    if format is not None:
        fmt = point_format(format, p)
    else:
        try:
            fmt = point_format_of(p)
        except UnknownFormatError:  # read with format= despite its name: SemanticKITTI's conventions
            fmt = point_format("kitti", p)
    candidates = [c for c in (layout.label_path(p) for layout in fmt.label_layouts) if c is not None]
    if fmt.label_beside is not None:
        candidates.append(p.parent / (scan_stem(p) + fmt.label_beside))
    return next((c for c in candidates if c.is_file()), None)


# --------------------------------------------------------------------------------------------------
# reading


def read_labels(path: PathLike, format: str | None = None) -> LabelArrays:
    """Read a label file into raw semantic ids `[N]` int64 and instance ids `[N]` int64 (or None).

    Formats (:data:`~sphnet.data.formats.LABEL_FORMATS`): ``kitti`` (``.label``: uint32, semantic = lower
    16 bits, instance = upper 16), ``lidarseg`` (``.bin``: uint8 nuScenes category index), ``txt``
    (PC-Urban style: one row per point, column 0 the class id, optional column 1 the instance id),
    ``npy`` (integer array `[N]` or `[N, 2]`).

    Returns:
        ``(semantic, instances)`` as a :class:`~sphnet.data.formats.LabelArrays` tuple.

    Raises:
        InputFileError: missing, empty, truncated or malformed file.
        UnknownFormatError: unknown extension or format.
    """
    p = Path(path)
    fmt = label_file_format(p, format)
    if not p.is_file():
        raise InputFileError(p, "no such label file")
    return fmt.reader(p)


def read_scan(
    path: PathLike,
    format: str | None = None,
    label_path: PathLike | None = None,
    *,
    label_format: str | None = None,
    find_labels: bool = True,
) -> Scan:
    """Read a point cloud (and its labels) into a :class:`Scan`.

    Args:
        path: the scan file.
        format: one of :data:`~sphnet.data.formats.FORMATS` (or an alias / extension); from the extension
            when None.
        label_path: a separate label file (``.label``, lidarseg ``.bin``, ``.txt``, ``.npy``). When None
            and ``find_labels`` is true, the label file of an official layout is used if it exists
            (:func:`find_label_file`); labels stored inside the file (PCD/PLY ``label`` field, LAS
            ``classification``, npz ``labels``) are used otherwise.
        label_format: format of ``label_path`` (one of :data:`~sphnet.data.formats.LABEL_FORMATS`); from
            its extension if None.
        find_labels: look for a label file beside the scan.

    Returns:
        The scan; rows with non-finite coordinates or range <= :data:`ZERO_RANGE_M` are dropped (with
        their labels, counted in metadata ``dropped_nonfinite`` / ``dropped_zero_range``). Duplicate
        points are kept; ``metadata["duplicates"]`` counts the points that repeat an earlier point's
        coordinates bit for bit. Float64 clouds (LAS/LAZ, PCD/PLY/npy with doubles) whose coordinates
        exceed 8192 m, where float32 loses millimetres, are shifted by an origin recorded in
        ``metadata["origin"]`` (``points = stored - origin``): the LAS header offset, plus the per-axis
        median rounded to metres where that does not bring them within 8192 m. Sensor-frame scans never
        reach that far; segmentation puts such clouds back in their sensor's frame
        (:func:`to_sensor_frame`).

    Raises:
        UnknownFormatError: unknown extension or format name.
        InputFileError: missing, empty, truncated or malformed file, label count != point count.
        OptionalDependencyError: LAS/LAZ without laspy.
    """
    p = Path(path)
    fmt = point_format_of(p) if format is None else point_format(format, p)
    if not p.is_file():
        raise InputFileError(p, "no such file")
    decoded = fmt.reader(p)
    meta = {"path": str(p), "format": fmt.name, "label_path": None, "sensor": None, **decoded.metadata}
    if label_path is None and find_labels:
        label_path = find_label_file(p, fmt.name)
    if label_path is not None:
        labels, instances = read_labels(label_path, label_format)
        meta["label_path"] = str(label_path)
        if labels.shape[0] != decoded.points.shape[0]:
            raise InputFileError(
                label_path,
                f"has {labels.shape[0]} labels but the scan {p} has "
                f"{decoded.points.shape[0]} points; the counts must be equal",
            )
        decoded = dataclasses.replace(decoded, labels=labels, instances=instances)
    return finish_scan(p, dataclasses.replace(decoded, metadata=meta))


# --------------------------------------------------------------------------------------------------
# the shared row filtering


def finish_scan(path: PathLike, decoded: DecodedScan) -> Scan:
    """Turn a reader's arrays into a :class:`Scan`: drop the rows with a non-finite coordinate or range
    <= :data:`ZERO_RANGE_M` (with their labels, features and instances), shift far float64 clouds,
    count duplicates, and fill the metadata keys of :class:`Scan` (on a copy of ``decoded.metadata``).

    Every reader's output goes through it (dataset adapters that decode files themselves, e.g.
    :mod:`sphnet.data.datasets.waymo`, call it too).

    Raises:
        InputFileError: no points, no valid point, or (``decoded.headerless``) mostly non-finite or
            implausible coordinates, the mark of a wrong dtype or column count (a minority is kept).
    """
    path = Path(path)
    meta = dict(decoded.metadata)
    xyz, features = decoded.points, decoded.features
    labels, instances = decoded.labels, decoded.instances
    n = xyz.shape[0]
    if n == 0:
        raise InputFileError(path, "contains no points")
    xyz = np.asarray(xyz, dtype=coordinate_dtype(xyz.dtype))
    finite = np.isfinite(xyz).all(axis=1)
    n_nonfinite = int(n - finite.sum())
    if decoded.headerless:
        _check_records(path, xyz, finite)
    # "at the origin" is judged on the coordinates as stored (a reader's own shift, LAS's header offset,
    # added back): a far cloud shifted by its median must not lose the point that lies at the median
    stored = xyz if "origin" not in meta else xyz + np.asarray(meta["origin"])
    with np.errstate(invalid="ignore", over="ignore"):
        rng = np.sqrt((stored.astype(np.float64) ** 2).sum(axis=1))
    at_origin = finite & (rng <= ZERO_RANGE_M)
    if xyz.dtype == np.float64 and finite.any():
        xyz = _shift_far_cloud(xyz, finite, meta)
    keep = finite & ~at_origin
    n_zero = int(at_origin.sum())
    if not keep.any():
        raise InputFileError(path, f"no valid points: {n_nonfinite} non-finite, {n_zero} at the origin")
    if not keep.all():
        xyz = xyz[keep]
        features = {k: v[keep] for k, v in features.items()}
        labels = None if labels is None else labels[keep]
        instances = None if instances is None else instances[keep]
        meta["kept_rows"] = np.flatnonzero(keep)  # file row of every kept point, to write outputs per row
    points = np.ascontiguousarray(xyz, dtype=np.float32)
    if not points.flags.writeable:  # a view of the file's bytes (one record): torch wants writable memory
        points = points.copy()
    meta.update(
        points_read=n,
        dropped_nonfinite=n_nonfinite,
        dropped_zero_range=n_zero,
        duplicates=_count_duplicates(points),
    )
    return Scan(
        points=points,
        features=features,
        labels=None if labels is None else labels.astype(np.int64, copy=False),
        instances=None if instances is None else instances.astype(np.int64, copy=False),
        metadata=meta,
    )


def _shift_far_cloud(xyz: np.ndarray, finite: np.ndarray, meta: dict[str, Any]) -> np.ndarray:
    """``xyz`` less the per-axis median rounded to metres, added to ``meta["origin"]`` (a reader's own shift,
    e.g. a LAS header offset of 0), for float64 clouds still beyond 8192 m, where float32 keeps less than a
    millimetre; ``xyz`` itself otherwise."""
    if np.abs(xyz[finite]).max() <= 8192.0:
        return xyz
    shift = np.round(np.median(xyz[finite], axis=0))
    meta["origin"] = (np.asarray(meta.get("origin", (0.0, 0.0, 0.0)), dtype=np.float64) + shift).tolist()
    return xyz - shift


def _median_range(points: np.ndarray, offset: np.ndarray) -> float:
    """Median of ``|points + offset|`` (metres), in float64."""
    return float(np.median(np.linalg.norm(points.astype(np.float64) + offset, axis=1)))


def to_sensor_frame(scan: Scan, sensor_origin: Sequence[float] | None = None) -> Scan:
    """The scan with its points relative to its sensor, which sits at ``sensor_origin`` in the file's
    coordinates (default: the file's origin, as LiDAR drivers write scans).

    ``points = stored - sensor_origin`` (float64, then float32), where ``stored = points + origin`` are the
    file's coordinates (``metadata["origin"]``: a reader's precision shift, :func:`read_scan`); the result
    records ``metadata["origin"] = sensor_origin``. A scan already relative to the file's origin and not
    shifted is returned as it is.

    Raises:
        InputFileError: the median range from the sensor exceeds :data:`SENSOR_FRAME_MAX_M` (a georeferenced
            scan or a map tile without ``sensor_origin``, or a ``sensor_origin`` outside the cloud): the
            message says how to pass the sensor's position.
        InputArrayError: ``sensor_origin`` is not three finite numbers.
    """
    origin = np.asarray(scan.metadata.get("origin", (0.0, 0.0, 0.0)), dtype=np.float64)
    if sensor_origin is None:
        sensor = np.zeros(3)
    else:
        sensor = np.asarray(sensor_origin, dtype=np.float64)
        if sensor.shape != (3,) or not np.isfinite(sensor).all():
            raise InputArrayError(
                f"sensor origin: expected three finite numbers X Y Z, got {sensor_origin!r}"
            )
    offset = origin - sensor
    where = scan.metadata.get("path", "scan")
    if len(scan) and _median_range(scan.points, offset) > SENSOR_FRAME_MAX_M:
        median = np.median(scan.points.astype(np.float64), axis=0) + origin
        at = " ".join(f"{v:.1f}" for v in median)
        if sensor_origin is None:
            raise InputFileError(
                where,
                f"the points lie {_median_range(scan.points, offset):.0f} m from the file's origin (median "
                "range), not around a sensor at 0, 0, 0: sphnet segments scans in their sensor's frame, and "
                "a georeferenced scan or a map tile is not one. Give the sensor's position in the file's "
                f"coordinates with --sensor-origin X Y Z (sensor_origin= in Python); the cloud's median is "
                f"at {at}",
            )
        raise InputFileError(
            where,
            f"the points lie {_median_range(scan.points, offset):.0f} m from the sensor origin "
            f"{' '.join(f'{v:g}' for v in sensor)} given (median range); the sensor's position lies inside "
            f"its scan (the cloud's median is at {at})",
        )
    if not offset.any():
        return scan
    points = (scan.points.astype(np.float64) + offset).astype(np.float32)
    metadata = {**scan.metadata, "origin": sensor.tolist(), "sensor_origin": sensor.tolist()}
    return dataclasses.replace(scan, points=points, metadata=metadata)


def _check_records(path: Path, xyz: np.ndarray, finite: np.ndarray) -> None:
    """Refuse bare records whose coordinates are mostly what only a wrong dtype or stride produces:
    non-finite, beyond 100 km or denormal-tiny non-zero. A minority of such rows is kept (non-finite rows
    are dropped by :func:`finish_scan`, far points are labelled 0 by the projection beyond its maximum
    range), as in every other format: one rule for all readers."""
    n = xyz.shape[0]
    with np.errstate(invalid="ignore"):
        a = np.abs(xyz)
        absurd = finite & ((a > 1e5) | ((a > 0) & (a < 1e-20))).any(axis=1)
    bad = int((~finite).sum() + absurd.sum())
    if n >= 8 and bad > n // 2:
        raise InputFileError(
            path,
            f"{bad} of {n} points have non-finite coordinates or coordinates beyond 100 km or below "
            "1e-20 m; wrong dtype or column count?",
        )


def _count_duplicates(points: np.ndarray) -> int:
    """Number of points whose float32 coordinates repeat an earlier point's, bit for bit.

    Sorts a 64-bit hash of the coordinate bits and checks the rows of equal hashes; if a hash collision
    joins different rows, falls back to an exact (slower) unique over the rows.
    """
    pts = np.ascontiguousarray(points, dtype=np.float32)
    bits = pts.view(np.uint32).astype(np.uint64)
    h = ((bits[:, 0] << np.uint64(32)) | bits[:, 1]) ^ (bits[:, 2] * np.uint64(0x9E3779B97F4A7C15))
    order = np.argsort(h)
    hs = h[order]
    same = hs[1:] == hs[:-1]
    if not same.any():
        return 0
    a, b = order[:-1][same], order[1:][same]
    if np.array_equal(bits[a], bits[b]):
        return int(same.sum())
    rows = pts.view(np.dtype((np.void, 12))).ravel()
    return int(rows.shape[0] - np.unique(rows).shape[0])
