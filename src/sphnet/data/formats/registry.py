"""The registry of file formats: every format name, extension, reader and label-file convention of
sphnet is written here once, and every list of them (format detection, ``format=`` names, file discovery
in :mod:`sphnet.inference`, the help of ``sphnet segment``, error messages) is generated from it.

Adding a point format: write its module (a reader ``path -> DecodedScan`` and its writers) and add one
:class:`PointFormat` to :data:`POINT_FORMATS`; a label format: one :class:`LabelFormat` in
:data:`LABEL_FILE_FORMATS`; a container of many scans (ROS bags): one :class:`ContainerFormat` in
:data:`CONTAINER_FORMATS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sphnet.data.formats import kitti, las, npy, npz, nuscenes, pcd, ply, rosbag, txt
from sphnet.data.formats._common import DecodedScan, LabelArrays, PathLike
from sphnet.errors import UnknownFormatError

__all__ = [
    "CONTAINER_FORMATS",
    "CONTAINER_SUFFIXES",
    "FORMATS",
    "LABEL_FILE_FORMATS",
    "LABEL_FILE_SUFFIXES",
    "LABEL_FORMATS",
    "PC_URBAN_LAYOUT",
    "POINT_FORMATS",
    "SCAN_EXTENSIONS",
    "SEMANTICKITTI_LAYOUT",
    "ContainerFormat",
    "LabelFormat",
    "LabelLayout",
    "PointFormat",
    "container_format_of",
    "detect_format",
    "label_file_format",
    "point_format",
    "point_format_of",
    "scan_stem",
]


@dataclass(frozen=True)
class LabelLayout:
    """A dataset layout that keeps the labels of ``ROOT/<scan_folder>/<stem>.<ext>`` in
    ``ROOT/<label_folder>/<stem><label_suffix>``.

    Attributes:
        datasets: who uses the layout (for the reader of this table).
        scan_folder, label_folder: folder names, matched exactly.
        label_suffix: appended to the scan's stem (:func:`scan_stem`).
    """

    datasets: str
    scan_folder: str
    label_folder: str
    label_suffix: str

    def label_path(self, scan: Path) -> Path | None:
        """Where this layout puts the label file of ``scan``; None when ``scan`` is not in the layout."""
        if scan.parent.name != self.scan_folder:
            return None
        return scan.parent.parent / self.label_folder / (scan_stem(scan) + self.label_suffix)


SEMANTICKITTI_LAYOUT = LabelLayout(
    "SemanticKITTI, SemanticPOSS, SemanticUSL, the simulator", "velodyne", "labels", ".label"
)
PC_URBAN_LAYOUT = LabelLayout("PC-Urban", "PLY", "Label", "Label.txt")


@dataclass(frozen=True)
class PointFormat:
    """One point-cloud format :func:`~sphnet.data.formats.read_scan` reads.

    Attributes:
        name: the ``format=`` value and ``Scan.metadata["format"]``.
        extensions: lower-case file-name endings with their dot; the longest matching one wins
            (``.pcd.bin`` before ``.bin``).
        reader: ``path -> DecodedScan``, raising :class:`~sphnet.errors.InputFileError` on bad content.
        summary: a few words on the content, for error messages.
        aliases: further accepted ``format=`` values (the extensions without their dot are accepted too).
        label_layouts: dataset layouts whose label file of the scan is looked for, in order.
        label_beside: suffix of the label file with the scan's stem in the scan's folder (``.label``:
            ``x.pcd`` -> ``x.label``), or None when labels are never kept so.
    """

    name: str
    extensions: tuple[str, ...]
    reader: Callable[[Path], DecodedScan]
    summary: str
    aliases: tuple[str, ...] = ()
    label_layouts: tuple[LabelLayout, ...] = (SEMANTICKITTI_LAYOUT,)
    label_beside: str | None = ".label"


@dataclass(frozen=True)
class LabelFormat:
    """One label-file format :func:`~sphnet.data.formats.read_labels` reads.

    Attributes:
        name: the ``label_format=`` value.
        extension: lower-case file-name suffix with its dot.
        reader: ``path -> LabelArrays``.
        summary: a few words on the content, for error messages.
        scan_like_suffix: the ending of this format's file names when its extension is also a scan
            extension (nuScenes ``*_lidarseg.bin``), so that file discovery does not take them for scans.
    """

    name: str
    extension: str
    reader: Callable[[Path], LabelArrays]
    summary: str
    scan_like_suffix: str | None = None


#: Every point format, in the order they are listed to users.
POINT_FORMATS: tuple[PointFormat, ...] = (
    PointFormat("kitti", (".bin",), kitti.read_kitti_bin, "KITTI float32 x 4", aliases=("semantickitti",)),
    # nuScenes-lidarseg labels are found through the dataset's tables (sphnet.data.datasets.nuscenes)
    PointFormat(
        "nuscenes",
        (".pcd.bin",),
        nuscenes.read_nuscenes_bin,
        "nuScenes float32 x 5",
        label_layouts=(),
        label_beside=None,
    ),
    PointFormat("pcd", (".pcd",), pcd.read_pcd, "PCD v0.7"),
    PointFormat("ply", (".ply",), ply.read_ply, "PLY", label_layouts=(SEMANTICKITTI_LAYOUT, PC_URBAN_LAYOUT)),
    PointFormat("las", (".las", ".laz"), las.read_las, "LAS/LAZ, needs laspy"),
    PointFormat("npy", (".npy",), npy.read_npy, "numpy [N, 3|4|5]"),
    PointFormat("npz", (".npz",), npz.read_npz, "numpy archive"),
)


@dataclass(frozen=True)
class ContainerFormat:
    """A file or folder that holds many scans (the messages of a ROS bag topic), not one.

    Attributes:
        name: the format's name (``Scan.metadata["format"]`` of its scans).
        suffixes: lower-case file-name endings of its files.
        detect: ``path -> bool``, whether a file or folder is one (a folder container has no suffix).
        summary: a few words on the content, for help and error messages.
        how: how to read its scans, for the error of :func:`~sphnet.data.formats.read_scan`.
    """

    name: str
    suffixes: tuple[str, ...]
    detect: Callable[[Path], bool]
    summary: str
    how: str


#: Every container format. Their scans are not files: ``sphnet segment`` reads a bag with ``--topic``
#: (:mod:`sphnet.inference`), the module reads them (:func:`sphnet.data.formats.rosbag.read_bag_scans`).
CONTAINER_FORMATS: tuple[ContainerFormat, ...] = (
    ContainerFormat(
        "rosbag",
        rosbag.BAG_SUFFIXES,
        rosbag.is_bag,
        "ROS1 .bag, ROS2 bag folder, .db3 or .mcap of PointCloud2 messages, needs rosbags",
        "sphnet segment BAG --topic TOPIC, or sphnet.data.formats.rosbag.read_bag_scans(BAG, TOPIC)",
    ),
)

#: Every label-file format.
LABEL_FILE_FORMATS: tuple[LabelFormat, ...] = (
    LabelFormat("kitti", ".label", kitti.read_kitti_label, "SemanticKITTI uint32"),
    LabelFormat(
        "lidarseg",
        ".bin",
        nuscenes.read_lidarseg_label,
        "nuScenes lidarseg",
        scan_like_suffix="_lidarseg.bin",
    ),
    LabelFormat("txt", ".txt", txt.read_txt_label, "one row per point"),
    LabelFormat("npy", ".npy", npy.read_npy_label, "integer [N] or [N, 2]"),
)

#: Point format names (the ``format=`` values of :func:`~sphnet.data.formats.read_scan`).
FORMATS: tuple[str, ...] = tuple(f.name for f in POINT_FORMATS)
#: Label format names (the ``label_format=`` values).
LABEL_FORMATS: tuple[str, ...] = tuple(f.name for f in LABEL_FILE_FORMATS)
#: Every point-cloud file extension, in :data:`POINT_FORMATS` order.
SCAN_EXTENSIONS: tuple[str, ...] = tuple(ext for f in POINT_FORMATS for ext in f.extensions)
#: File-name endings of container formats (bags).
CONTAINER_SUFFIXES: tuple[str, ...] = tuple(s for f in CONTAINER_FORMATS for s in f.suffixes)
#: Name endings of label files that carry a scan extension; file discovery skips them.
LABEL_FILE_SUFFIXES: tuple[str, ...] = tuple(
    f.scan_like_suffix for f in LABEL_FILE_FORMATS if f.scan_like_suffix
)

# longest extension first, so that x.pcd.bin is nuScenes, not KITTI
_BY_EXTENSION = sorted(((e, f) for f in POINT_FORMATS for e in f.extensions), key=lambda p: -len(p[0]))
_BY_NAME = {
    key: f for f in POINT_FORMATS for key in (f.name, *f.aliases, *(e.lstrip(".") for e in f.extensions))
}


def _match_extension(name: str) -> tuple[str, PointFormat] | None:
    """The registered extension ``name`` ends with (a name that is only an extension has none)."""
    low = name.lower()
    return next(((e, f) for e, f in _BY_EXTENSION if low.endswith(e) and len(low) > len(e)), None)


def container_format_of(path: PathLike) -> ContainerFormat | None:
    """The container format ``path`` is (a bag file or folder), or None."""
    p = Path(path)
    return next((f for f in CONTAINER_FORMATS if f.detect(p)), None)


def point_format_of(path: PathLike) -> PointFormat:
    """The point format of ``path`` from its extension.

    Raises:
        UnknownFormatError: the extension is not in :data:`SCAN_EXTENSIONS` (a container of scans, e.g. a
            ROS bag, says how to read it).
    """
    match = _match_extension(Path(path).name)
    container = container_format_of(path) if match is None else None
    if container is not None:
        raise UnknownFormatError(
            path,
            f"is a {container.summary.split(',')[0]} file holding many scans; read it with {container.how}",
        )
    if match is None:
        known = ", ".join(f"{'/'.join(f.extensions)} ({f.summary})" for f in POINT_FORMATS)
        raise UnknownFormatError(
            path,
            f"unknown point-cloud extension '{Path(path).suffix or '(none)'}'; known: {known}; or pass "
            f"format= one of {', '.join(FORMATS)}",
        )
    return match[1]


def detect_format(path: PathLike) -> str:
    """Return the point format of ``path`` from its extension (one of :data:`FORMATS`).

    ``*.pcd.bin`` is nuScenes (float32 x 5), any other ``*.bin`` KITTI-style (float32 x 4).

    Raises:
        UnknownFormatError: the extension is not one of :data:`SCAN_EXTENSIONS`.
    """
    return point_format_of(path).name


def point_format(name: str, path: PathLike) -> PointFormat:
    """The point format called ``name`` (a format name, an alias, or an extension with or without its
    dot; any case); ``path`` is the file it is for, named in the error.

    Raises:
        UnknownFormatError: no format has that name.
    """
    fmt = _BY_NAME.get(name.lower().lstrip("."))
    if fmt is None:
        raise UnknownFormatError(path, f"unknown format '{name}'; known: {', '.join(FORMATS)}")
    return fmt


def label_file_format(path: PathLike, name: str | None = None) -> LabelFormat:
    """The label format called ``name`` (one of :data:`LABEL_FORMATS`), or that of ``path``'s suffix.

    Raises:
        UnknownFormatError: unknown name or suffix.
    """
    if name is not None:
        fmt = next((f for f in LABEL_FILE_FORMATS if f.name == name), None)
        if fmt is None:
            raise UnknownFormatError(
                path, f"unknown label format '{name}'; known: {', '.join(LABEL_FORMATS)}"
            )
        return fmt
    suffix = Path(path).suffix.lower()
    fmt = next((f for f in LABEL_FILE_FORMATS if f.extension == suffix), None)
    if fmt is None:
        known = ", ".join(f"{f.extension} ({f.summary})" for f in LABEL_FILE_FORMATS)
        raise UnknownFormatError(
            path,
            f"unknown label-file extension '{suffix or '(none)'}'; known: {known}; or pass label_format=",
        )
    return fmt


def scan_stem(path: PathLike) -> str:
    """File name without its point-format extension (``x.pcd.bin`` -> ``x``); a name without a
    registered extension loses its last suffix."""
    name = Path(path).name
    match = _match_extension(name)
    return name[: -len(match[0])] if match is not None else Path(name).stem
