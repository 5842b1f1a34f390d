"""PCD v0.7 point clouds (Point Cloud Library), with the LZF codec of ``DATA binary_compressed``
(the C module of python-neo-lzf, a dependency of sphnet).

Header lines ``FIELDS / SIZE / TYPE / COUNT / WIDTH / HEIGHT / POINTS / DATA``, then the body: ``ascii``
(one row per point), ``binary`` (packed little-endian records) or ``binary_compressed`` (uint32 compressed
and uncompressed sizes, then one LZF block holding every field's values in turn, as PCL writes it). PCL's
``binary`` writer stretches the file with zero bytes to a page more than the records (a file of
``getpagesize() + POINTS x record`` bytes); such a zero tail, shorter than :data:`PCL_PADDING_MAX` bytes, is
ignored, as PCL's reader ignores it (a ``binary_compressed`` body is read to the size its prefix gives).
Fields ``x y z`` are the points; a ``label`` / ``instance`` field (see ``_common.LABEL_FIELDS``) the labels;
the others features.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from sphnet._io import atomic_open
from sphnet.data.formats._common import (
    DecodedScan,
    PathLike,
    as_per_point,
    as_points,
    read_bytes,
    split_fields,
)
from sphnet.errors import ConfigError, InputArrayError, InputFileError, OptionalDependencyError

__all__ = ["PCD_DATA", "PCL_PADDING_MAX", "lzf_compress", "lzf_decompress", "read_pcd", "write_pcd"]

#: The body encodings of PCD v0.7 (the ``DATA`` header line; ``data=`` of :func:`write_pcd`).
PCD_DATA = ("ascii", "binary", "binary_compressed")
#: Longest zero tail after a ``binary`` body that is taken for PCL's page padding (bytes): PCL writes a file
#: of one page (4 KiB, 16 KiB or 64 KiB, by the machine) plus the records, so the tail is a page less the
#: header.
PCL_PADDING_MAX = 65536

_PCD_TYPES = {
    ("F", 4): "<f4",
    ("F", 8): "<f8",
    ("U", 1): "<u1",
    ("U", 2): "<u2",
    ("U", 4): "<u4",
    ("U", 8): "<u8",
    ("I", 1): "<i1",
    ("I", 2): "<i2",
    ("I", 4): "<i4",
    ("I", 8): "<i8",
}


@dataclass
class _PcdHeader:
    fields: list[str]
    sizes: list[int]
    types: list[str]
    counts: list[int]
    points: int
    data: str


def _parse_pcd_header(path: Path, raw: bytes) -> tuple[_PcdHeader, int]:
    """Parse the text header; return it and the byte offset of the body."""
    keys: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise InputFileError(path, "PCD header ends before its DATA line; truncated or not a PCD file")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, rest = line.partition(" ")
        keys[key.upper()] = rest.split()
        if key.upper() == "DATA":
            break
        if len(keys) > 16:
            raise InputFileError(path, "no DATA line in the first header lines; not a PCD file?")
    try:
        fields = keys["FIELDS"]
        sizes = [int(v) for v in keys["SIZE"]]
        types = [t.upper() for t in keys["TYPE"]]
        counts = [int(v) for v in keys.get("COUNT", ["1"] * len(fields))]
        width = int(keys["WIDTH"][0])
        height = int(keys.get("HEIGHT", ["1"])[0])
        points = int(keys.get("POINTS", [str(width * height)])[0])
        data = keys["DATA"][0].lower()
    except (KeyError, IndexError, ValueError) as err:
        raise InputFileError(path, f"PCD header is missing or has a malformed {err} entry") from err
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise InputFileError(
            path,
            f"PCD header FIELDS/SIZE/TYPE/COUNT lengths differ: {len(fields)}, "
            f"{len(sizes)}, {len(types)}, {len(counts)}",
        )
    bad_counts = [f"{f} {c}" for f, c in zip(fields, counts, strict=True) if c < 1 or (f in "xyz" and c != 1)]
    if bad_counts:
        raise InputFileError(
            path,
            f"PCD COUNT {', '.join(bad_counts)}: every field needs COUNT >= 1, and x, y and z COUNT 1",
        )
    if min(width, height, points) < 0:
        raise InputFileError(path, f"PCD WIDTH {width}, HEIGHT {height}, POINTS {points} must be >= 0")
    for t, s in zip(types, sizes, strict=True):
        if (t, s) not in _PCD_TYPES:
            raise InputFileError(path, f"PCD TYPE {t} with SIZE {s} is not supported")
    if data not in PCD_DATA:
        raise InputFileError(path, f"PCD DATA '{data}' is not one of {', '.join(PCD_DATA)}")
    if points != width * height:
        raise InputFileError(path, f"PCD POINTS {points} != WIDTH {width} x HEIGHT {height}")
    return _PcdHeader(fields, sizes, types, counts, points, data), pos


def _pcd_columns(h: _PcdHeader) -> list[tuple[str, str, int]]:
    rows = zip(h.fields, h.sizes, h.types, h.counts, strict=True)
    return [(f, _PCD_TYPES[(t, s)], c) for f, s, t, c in rows]


def _is_pcl_padding(body: bytes, size: int) -> bool:
    """Whether the bytes of ``body`` after its first ``size`` are PCL's page padding: fewer than
    :data:`PCL_PADDING_MAX`, all zero."""
    tail = body[size:]
    return len(tail) < PCL_PADDING_MAX and not tail.strip(b"\0")


def read_pcd(path: Path) -> DecodedScan:
    """Points, labels and features of a PCD file (any of :data:`PCD_DATA`); metadata ``pcd_data``.

    Raises:
        InputFileError: truncated or malformed header or body, no ``x y z`` fields.
    """
    raw = read_bytes(path)
    h, body_at = _parse_pcd_header(path, raw)
    body = raw[body_at:]
    cols = _pcd_columns(h)
    n = h.points
    arrays: dict[str, np.ndarray] = {}
    if h.data == "binary":
        record = sum(np.dtype(dt).itemsize * c for _, dt, c in cols)
        size = n * record  # checked before numpy builds the record type: a huge COUNT cannot be one
        if len(body) < size:
            raise InputFileError(
                path,
                f"PCD binary body has {len(body)} bytes, expected POINTS {n} x {record} = {size}; "
                "truncated file?",
            )
        if len(body) > size and not _is_pcl_padding(body, size):
            raise InputFileError(
                path,
                f"PCD binary body has {len(body)} bytes, expected POINTS {n} x {record} = {size}; the "
                f"{len(body) - size} bytes after the records are not the zero padding (under "
                f"{PCL_PADDING_MAX} bytes) PCL writes: wrong SIZE, COUNT or POINTS in the header?",
            )
        dtype = np.dtype([(f"f{i}", dt, (c,)) for i, (_, dt, c) in enumerate(cols)])
        rec = np.frombuffer(body, dtype=dtype, count=n)
        for i, (name, _, _) in enumerate(cols):
            arrays[name] = rec[f"f{i}"]
    elif h.data == "binary_compressed":
        if len(body) < 8:
            raise InputFileError(path, "PCD binary_compressed body is shorter than its 8-byte size prefix")
        csize, usize = struct.unpack("<II", body[:8])
        if len(body) - 8 < csize:
            raise InputFileError(
                path, f"PCD compressed body has {len(body) - 8} bytes, header says {csize}; truncated file?"
            )
        expected = sum(n * np.dtype(dt).itemsize * c for _, dt, c in cols)
        if usize != expected:
            raise InputFileError(
                path, f"PCD uncompressed size {usize} != POINTS {n} x point size ({expected})"
            )
        try:
            flat = lzf_decompress(
                body[8 : 8 + csize], usize, feature=f"reading {path} (PCD binary_compressed)"
            )
        except OptionalDependencyError:  # a ValueError too, but not the file's fault
            raise
        except ValueError as err:
            raise InputFileError(path, f"PCD binary_compressed body is corrupt: {err}") from err
        off = 0
        for name, dt, c in cols:  # PCL stores one block per field: [points, count]
            nbytes = n * np.dtype(dt).itemsize * c
            arrays[name] = np.frombuffer(flat[off : off + nbytes], dtype=dt).reshape(n, c)
            off += nbytes
    else:
        tokens = body.split()
        width = sum(c for _, _, c in cols)
        if len(tokens) != n * width:
            raise InputFileError(
                path,
                f"PCD ascii body has {len(tokens)} values, expected POINTS {n} x "
                f"{width} = {n * width}; truncated file or wrong column count?",
            )
        try:
            table = np.array(tokens, dtype=np.float64).reshape(n, width)
        except ValueError as err:
            raise InputFileError(path, f"PCD ascii body has a non-numeric value ({err})") from err
        off = 0
        for name, dt, c in cols:
            arrays[name] = table[:, off : off + c].astype(dt)
            off += c
    missing = [a for a in ("x", "y", "z") if a not in arrays]
    if missing:
        raise InputFileError(
            path, f"PCD has no field(s) {', '.join(missing)} (fields: {', '.join(h.fields)})"
        )
    return split_fields(path, arrays, "PCD", {"pcd_data": h.data})


# ---- LZF (the compression of PCD binary_compressed), by the C module ``lzf`` of python-neo-lzf


def _lzf(feature: str) -> Any:
    """The module ``lzf``; OptionalDependencyError naming ``feature`` when it is not installed."""
    try:
        import lzf  # type: ignore[import-not-found]
    except ImportError as err:
        raise OptionalDependencyError("python-neo-lzf", "pcd", feature) from err
    return lzf


def lzf_decompress(data: bytes, size: int, *, feature: str = "LZF decompression") -> bytes:
    """Decompress LZF ``data`` into exactly ``size`` bytes.

    Raises:
        ValueError: corrupt stream or a size that does not match.
        OptionalDependencyError: python-neo-lzf is not installed (``feature`` says what needed it).
    """
    if size == 0:
        return b""
    out = _lzf(feature).decompress(data, size)  # None when the output does not fit in size bytes
    if out is None or len(out) != size:
        raise ValueError(f"LZF stream does not decompress to {size} bytes")
    return out


def lzf_compress(data: bytes, *, feature: str = "LZF compression") -> bytes:
    """Compress ``data`` with LZF; the output always decodes with :func:`lzf_decompress`.

    Data that does not compress comes out slightly longer (one control byte per 32 literal bytes).

    Raises:
        OptionalDependencyError: python-neo-lzf is not installed (``feature`` says what needed it).
    """
    if not data:
        return b""
    out = _lzf(feature).compress(data, len(data) + len(data) // 16 + 64)  # room for the worst case
    if out is None:  # liblzf's bound is len + len / 32 + 1: never reached
        raise RuntimeError(f"LZF could not compress {len(data)} bytes into {len(data) * 17 // 16 + 64}")
    return out


# numpy dtype (without byte order) -> PCD (TYPE, SIZE): the inverse of _PCD_TYPES
_NUMPY_TO_PCD = {dt[1:]: key for key, dt in _PCD_TYPES.items()}


def write_pcd(
    path: PathLike,
    points: np.ndarray,
    features: Mapping[str, np.ndarray] | None = None,
    labels: np.ndarray | None = None,
    data: Literal["ascii", "binary", "binary_compressed"] = "binary",
) -> None:
    """Write a PCD v0.7 file (fields ``x y z``, the features in order, then ``label`` uint32).

    Args:
        points: `[N, 3]` metres (float32). features: named `[N]` arrays (float -> F4). labels: `[N]` ids
            >= 0. data: body encoding; ``binary_compressed`` stores one LZF-compressed block per field,
            as PCL does.

    Raises:
        InputArrayError: an array of the wrong shape, negative labels, a field name that is not one word
            or a dtype PCD cannot store.
        ConfigError: ``data`` not one of :data:`PCD_DATA`.
    """
    if data not in PCD_DATA:
        raise ConfigError(f"{path}: PCD data must be one of {', '.join(PCD_DATA)}, got {data!r}")
    points = as_points(path, points)
    n = points.shape[0]
    cols: list[tuple[str, np.ndarray]] = [(a, points[:, i].astype("<f4")) for i, a in enumerate("xyz")]
    for name, values in (features or {}).items():
        values = as_per_point(path, name, values, n)
        if values.ndim != 1:
            raise InputArrayError(f"{path}: PCD feature '{name}' must be [N], got {values.shape}")
        if " " in name or not name:
            raise InputArrayError(f"{path}: PCD field name {name!r} must be one word")
        cols.append(
            (
                name,
                values.astype("<f4")
                if values.dtype.kind == "f" and values.dtype.itemsize < 8
                else values.astype(values.dtype.newbyteorder("<")),
            )
        )
    if labels is not None:
        labels = as_per_point(path, "labels", labels, n)
        if labels.size and labels.min() < 0:
            raise InputArrayError(f"{path}: PCD labels must be >= 0 (stored as uint32)")
        cols.append(("label", labels.astype("<u4")))
    for name, values in cols:
        if values.dtype.str[1:] not in _NUMPY_TO_PCD:
            raise InputArrayError(
                f"{path}: PCD field '{name}' has dtype {values.dtype}; PCD stores "
                "float32/64 and (u)int8/16/32/64"
            )
    spec = [_NUMPY_TO_PCD[v.dtype.str[1:]] for _, v in cols]
    header = (
        "\n".join(
            [
                "# .PCD v0.7 - Point Cloud Data file format (written by sphnet)",
                "VERSION 0.7",
                "FIELDS " + " ".join(name for name, _ in cols),
                "SIZE " + " ".join(str(s) for _, s in spec),
                "TYPE " + " ".join(t for t, _ in spec),
                "COUNT " + " ".join("1" for _ in cols),
                f"WIDTH {n}",
                "HEIGHT 1",
                "VIEWPOINT 0 0 0 1 0 0 0",
                f"POINTS {n}",
                f"DATA {data}",
            ]
        )
        + "\n"
    )
    buf = io.BytesIO()
    buf.write(header.encode("ascii"))
    if data == "binary":
        rec = np.empty(n, dtype=[(f"f{i}", v.dtype) for i, (_, v) in enumerate(cols)])
        for i, (_, v) in enumerate(cols):
            rec[f"f{i}"] = v
        buf.write(rec.tobytes())
    elif data == "binary_compressed":
        raw = b"".join(np.ascontiguousarray(v).tobytes() for _, v in cols)
        comp = lzf_compress(raw, feature=f"writing {path} (PCD binary_compressed)")
        buf.write(struct.pack("<II", len(comp), len(raw)))
        buf.write(comp)
    else:  # ascii
        for row in zip(*(v.tolist() for _, v in cols), strict=True):
            buf.write(
                (" ".join(repr(float(x)) if isinstance(x, float) else str(x) for x in row) + "\n").encode(
                    "ascii"
                )
            )
    with atomic_open(path, "wb") as fh:
        fh.write(buf.getvalue())
