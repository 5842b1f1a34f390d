"""sphnet.inference: segment point clouds and files with a trained checkpoint.

``Segmenter.from_checkpoint(path_or_None)`` (None: the bundled model of :mod:`sphnet.weights`) ->
``segment(points [N, 3]) -> labels [N]`` uint8 class ids of the checkpoint's taxonomy
(``Segmenter.taxonomy``) in input order; :func:`segment_files` writes ``.label`` / PLY / PNG per scan
(``sphnet segment``; SemanticKITTI-layout inputs in semantic-kitti-api's layout, with its config). Scoring
on labelled datasets is :func:`sphnet.evaluation.evaluate`.
"""

from sphnet.evaluation.score import InferenceTimings, Prediction
from sphnet.inference._files import (
    API_CONFIG,
    LABEL_IDS,
    SEMANTICKITTI_IDS,
    SegmentedFile,
    find_scans,
    iter_segment_files,
    kitti_layout_stem,
    scan_stem,
    segment_files,
)
from sphnet.inference._segmenter import ScanPrediction, Segmenter, file_row_labels, kept_rows

__all__ = [
    "API_CONFIG",
    "LABEL_IDS",
    "SEMANTICKITTI_IDS",
    "InferenceTimings",
    "Prediction",
    "ScanPrediction",
    "SegmentedFile",
    "Segmenter",
    "file_row_labels",
    "find_scans",
    "iter_segment_files",
    "kept_rows",
    "kitti_layout_stem",
    "scan_stem",
    "segment_files",
]
