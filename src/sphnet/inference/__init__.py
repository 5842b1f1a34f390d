"""sphnet.inference: segment point clouds and files with a trained checkpoint, and evaluate it on datasets.

``Segmenter.from_checkpoint(path_or_None)`` (None: the bundled model of :mod:`sphnet.weights`) ->
``segment(points [N, 3]) -> labels [N]`` uint8 five-class ids in input order; :func:`segment_files` writes
``.label`` / PLY / PNG per scan (``sphnet segment``); :func:`evaluate` scores dataset roots
(``sphnet evaluate``).
"""

from sphnet.inference._evaluate import DatasetEvaluation, Evaluation, evaluate
from sphnet.inference._files import (
    SEMANTICKITTI_IDS,
    SegmentedFile,
    find_scans,
    iter_segment_files,
    scan_stem,
    segment_files,
)
from sphnet.inference._segmenter import (
    InferenceTimings,
    Prediction,
    ScanPrediction,
    Segmenter,
    file_row_labels,
    kept_rows,
    sensors_in_config,
)

__all__ = [
    "SEMANTICKITTI_IDS",
    "DatasetEvaluation",
    "Evaluation",
    "InferenceTimings",
    "Prediction",
    "ScanPrediction",
    "SegmentedFile",
    "Segmenter",
    "evaluate",
    "file_row_labels",
    "find_scans",
    "iter_segment_files",
    "kept_rows",
    "scan_stem",
    "segment_files",
    "sensors_in_config",
]
