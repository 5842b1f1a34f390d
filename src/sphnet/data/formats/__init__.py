"""Point-cloud and label file formats (readers and writers).

Conventions:
    * Points are ``[N, 3]`` float32 coordinates in metres, in the frame the file stores them (the sensor
      frame for KITTI, nuScenes, SemanticPOSS, SemanticUSL and the simulator); nothing is transformed,
      except float64 clouds more than 8192 m from their origin (shifted, see :func:`read_scan`).
    * Raw labels are ``[N]`` int64 dataset ids (SemanticKITTI: lower 16 bits of the ``.label`` word;
      nuScenes-lidarseg: the uint8 category index); instances ``[N]`` int64 or None.
    * Per-point features are named arrays ``[N]`` (``intensity``, ``ring``, ...), float32 unless the file
      stores integers; an attribute with several values per point is ``[N, count]``.
    * All binary formats are little-endian. Every write is atomic (temporary file, then rename).

Validation, the same for every reader: an empty or truncated file, a wrong record size, a label count that
differs from the point count and an unknown extension raise :class:`~sphnet.errors.InputFileError` (or its
subclass :class:`~sphnet.errors.UnknownFormatError`) naming the file and the problem. Rows with a NaN or
infinite coordinate and rows at the origin (range <= :data:`ZERO_RANGE_M`) are dropped together with
their labels, and counted in ``Scan.metadata``; duplicate points are kept and counted. Writers refuse
arrays of the wrong shape or range with :class:`~sphnet.errors.InputArrayError` naming the file and the
expected form.

Layout: :mod:`.registry` lists every format (name, extensions, reader, label-file conventions) and is
the only place they are written down; :mod:`.core` reads any of them (:func:`read_scan`,
:func:`read_labels`, :func:`finish_scan`); one module per format holds its reader and writers
(:mod:`.kitti`, :mod:`.nuscenes`, :mod:`.pcd`, :mod:`.ply`, :mod:`.las`, :mod:`.npy`, :mod:`.npz`,
:mod:`.txt`). A ROS bag holds many scans (the messages of a PointCloud2 topic): :mod:`.rosbag` reads them
(``read_bag_scans``) and writes labelled copies; ``read_scan`` refuses a bag with a message saying so.
"""

from sphnet.data.formats._common import DecodedScan, LabelArrays
from sphnet.data.formats.core import ZERO_RANGE_M, Scan, find_label_file, finish_scan, read_labels, read_scan
from sphnet.data.formats.kitti import write_kitti_bin, write_kitti_label
from sphnet.data.formats.npy import write_npy
from sphnet.data.formats.npz import write_npz
from sphnet.data.formats.nuscenes import write_lidarseg_label, write_nuscenes_bin
from sphnet.data.formats.pcd import lzf_compress, lzf_decompress, write_pcd
from sphnet.data.formats.ply import write_ply
from sphnet.data.formats.registry import (
    FORMATS,
    LABEL_FILE_SUFFIXES,
    LABEL_FORMATS,
    SCAN_EXTENSIONS,
    detect_format,
    scan_stem,
)

__all__ = [
    "FORMATS",
    "LABEL_FILE_SUFFIXES",
    "LABEL_FORMATS",
    "SCAN_EXTENSIONS",
    "ZERO_RANGE_M",
    "DecodedScan",
    "LabelArrays",
    "Scan",
    "detect_format",
    "find_label_file",
    "finish_scan",
    "lzf_compress",
    "lzf_decompress",
    "read_labels",
    "read_scan",
    "scan_stem",
    "write_kitti_bin",
    "write_kitti_label",
    "write_lidarseg_label",
    "write_npy",
    "write_npz",
    "write_nuscenes_bin",
    "write_pcd",
    "write_ply",
]
