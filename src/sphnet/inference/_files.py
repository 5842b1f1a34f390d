"""Segment scan files and write the results: ``.label``, coloured PLY and a PNG of the grid per scan.

Output per scan ``<stem>`` (``000123.bin`` -> ``000123``; ``x.pcd.bin`` -> ``x``):
    * ``<stem>.label``: SemanticKITTI label file, one little-endian uint32 per row of the input file, in
      the order read (semantic id in the lower 16 bits, instance 0). Rows the reader dropped (non-finite
      coordinates, points at the origin) get 0. Ids are sphnet's five classes (0..5) by default, or with
      ``label_ids="semantickitti"`` one representative SemanticKITTI id per class (0 unlabeled, 10 car,
      30 person, 40 road, 50 building, 70 vegetation), readable by SemanticKITTI tools.
    * ``<stem>.ply``: the kept points with ``red green blue`` (class colour) and ``label`` (five-class id).
    * ``<stem>.png``: input range, prediction on the grid (sphere or range image).
A scan named on the command line goes to ``OUT/<stem>.*``; a scan found under a folder ``D`` goes to
``OUT/<path relative to D without its suffix>.*``, so sequences of a dataset keep apart. A ROS bag is one
entry with the stem of a file, and each message of its topic a scan (:mod:`sphnet.inference._bags`).

The outputs of one scan are committed together (:func:`sphnet._io.atomic_files`): a scan has its complete
set of files or none (an output this run does not write, e.g. ``png=False``, is removed from an earlier
set). The output folder is locked while a run writes it (a second run into it is refused), and the
temporaries and half-done commits a killed run left there are cleaned up when the next run starts. The
lock file ``OUT/.sphnet`` marks the folder as sphnet's own: :func:`find_scans` does not take the files
below such a folder for scans.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from sphnet._io import FOLDER_MARK, atomic_files, check_output_folder, folder_lock, recover_folder
from sphnet._types import PathLike
from sphnet.data.formats import (
    LABEL_FILE_SUFFIXES,
    SCAN_EXTENSIONS,
    detect_format,
    find_label_file,
    scan_stem,
    write_kitti_label,
    write_ply,
)
from sphnet.data.formats.rosbag import is_bag
from sphnet.errors import ConfigError, InputFileError, UnknownFormatError
from sphnet.evaluation.score import SCAN_ERRORS, InferenceTimings, ScoreLoop
from sphnet.inference._bags import count_scans, segment_bag
from sphnet.inference._segmenter import ScanPrediction, Segmenter
from sphnet.viz import save_prediction_png

__all__ = [
    "SEMANTICKITTI_IDS",
    "SegmentedFile",
    "find_scans",
    "iter_segment_files",
    "scan_stem",
    "segment_files",
]

LabelIds = Literal["sphnet5", "semantickitti"]

#: Representative SemanticKITTI raw id per five-class id (the semantickitti label map sends each back).
SEMANTICKITTI_IDS = np.array([0, 10, 30, 40, 50, 70], dtype=np.int64)


@dataclass
class SegmentedFile:
    """What :func:`segment_files` wrote for one scan.

    Attributes:
        source: the scan file.
        label_path, ply_path, png_path: outputs (None when not written).
        points_read: rows in the file (= entries of the ``.label`` file).
        points_segmented: points the network saw (rows minus those the reader dropped).
        points_beyond_range: points beyond the projection's maximum range (labelled 0, like dropped rows).
        class_counts: `[6]` number of file rows per class id (dropped rows count as 0).
        timings: seconds per stage (reading, sampling, network, back-projection).
    """

    source: Path
    label_path: Path | None
    ply_path: Path | None
    png_path: Path | None
    points_read: int
    points_segmented: int
    points_beyond_range: int
    class_counts: list[int]
    timings: InferenceTimings


def _is_scan_file(path: Path) -> bool:
    if not path.is_file() or path.name.startswith(".") or path.name.lower().endswith(LABEL_FILE_SUFFIXES):
        return False
    try:
        detect_format(path)
    except UnknownFormatError:
        return False
    return True


def _is_below(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def _folder_scans(folder: Path, skip: str | None) -> list[Path]:
    """Scan files below ``folder``: symbolic links to folders are not followed (no loops), folders that
    hold sphnet's mark (its own outputs) and ``skip`` are left out; sorted."""
    files: list[Path] = []
    for here, dirs, names in os.walk(folder, followlinks=False):
        kept = []
        for d in dirs:
            sub = os.path.join(here, d)
            if os.path.isfile(os.path.join(sub, FOLDER_MARK)) or (
                skip is not None and _is_below(os.path.realpath(sub), skip)
            ):
                continue
            kept.append(d)
        bags = [d for d in kept if is_bag(Path(here, d))]  # a ROS2 bag folder is one entry, not searched
        dirs[:] = [d for d in kept if d not in bags]
        found = (Path(here, n) for n in [*names, *bags])
        files += [f for f in found if _is_scan_file(f) or (is_bag(f) and not f.name.startswith("."))]
    return sorted(files)


def find_scans(
    inputs: Sequence[PathLike], exclude: PathLike | None = None, format: str | None = None
) -> list[tuple[Path, Path]]:
    """List scan files and the output stem of each: ``[(scan, relative output path without suffix)]``.

    Files are taken as given (without ``format``, their extension must be a known one); folders are
    searched recursively, in sorted order, for files with a point-cloud extension
    (``formats.detect_format``), skipping hidden files, nuScenes ``*_lidarseg.bin`` label files, anything
    under ``exclude`` (the output folder), folders that sphnet writes (those holding the mark file
    ``.sphnet``: earlier outputs) and symbolic links to folders (which could loop).

    Raises:
        InputFileError: an input that does not exist (or a broken link), or a folder without scan files.
        UnknownFormatError: a file given by name whose extension is not a point-cloud format.
        ConfigError: two scans that would write the same output files, or an input folder that lies in
            the output folder.
    """
    if not inputs:
        raise ConfigError("give at least one scan file or folder")
    skip = os.path.realpath(exclude) if exclude is not None else None
    found: list[tuple[Path, Path]] = []
    for entry in inputs:
        p = Path(entry)
        if p.is_dir() and not is_bag(p):
            if skip is not None and _is_below(os.path.realpath(p), skip):
                raise ConfigError(
                    f"the output folder {exclude} is the input folder {p} or holds it; choose another --out"
                )
            files = _folder_scans(p, skip)
            if not files:
                raise InputFileError(p, f"folder holds no scan files ({', '.join(SCAN_EXTENSIONS)})")
            found += [(f, f.relative_to(p).parent / scan_stem(f)) for f in files]
        elif p.is_file() or is_bag(p):
            if format is None and not is_bag(p):
                detect_format(p)
            found.append((p, Path(scan_stem(p))))
        elif p.is_symlink():
            raise InputFileError(p, "is a broken symbolic link (or a loop of links)")
        else:
            raise InputFileError(p, "no such file or folder")
    seen: dict[Path, Path] = {}
    for scan, rel in found:
        if rel in seen and os.path.realpath(seen[rel]) != os.path.realpath(scan):
            raise ConfigError(
                f"{seen[rel]} and {scan} would both write {rel}.label; segment them into "
                "different --out folders, or pass their parent folder instead"
            )
        seen[rel] = scan
    unique: dict[str, tuple[Path, Path]] = {}
    for scan, rel in found:
        unique.setdefault(os.path.realpath(scan), (scan, rel))
    return list(unique.values())


def _printable(name: str) -> str:
    """A file name as text: bytes that are not UTF-8 (kept by Python as surrogates) become U+FFFD."""
    return name.encode("utf-8", "surrogateescape").decode("utf-8", "replace")


def _label_words(row_labels: np.ndarray, label_ids: LabelIds) -> np.ndarray:
    if label_ids == "sphnet5":
        return row_labels.astype(np.int64)
    if label_ids == "semantickitti":
        return SEMANTICKITTI_IDS[row_labels.astype(np.int64)]
    raise ConfigError(f"label ids: expected 'sphnet5' or 'semantickitti', got {label_ids!r}")


def iter_segment_files(
    segmenter: Segmenter,
    inputs: Sequence[PathLike],
    out: PathLike,
    *,
    format: str | None = None,
    label_ids: LabelIds = "sphnet5",
    ply: bool = True,
    png: bool = True,
    progress: bool = False,
    loop: ScoreLoop | None = None,
    topic: str | None = None,
    labelled_bag: bool = False,
) -> Iterator[SegmentedFile]:
    """:func:`segment_files`, yielding each result as soon as its files are written."""
    loop = ScoreLoop() if loop is None else loop
    out_dir = check_output_folder(out)
    _label_words(np.zeros(1, dtype=np.uint8), label_ids)  # validate before any work
    scans = find_scans(inputs, exclude=out_dir, format=format)
    bar = None
    if progress:
        from sphnet._progress import Progress

        bar = Progress(total=count_scans(scans, topic), desc="segment")
    try:
        with folder_lock(out_dir, "sphnet segment") as lock:
            recover_folder(out_dir, recursive=True)
            for scan_path, rel in scans:
                if is_bag(scan_path):  # a scan per message
                    bag = segment_bag(
                        segmenter,
                        scan_path,
                        out_dir / rel,
                        _segment_one,
                        bar,
                        topic=topic,
                        label_ids=label_ids,
                        ply=ply,
                        png=png,
                        loop=loop,
                        labelled_bag=labelled_bag,
                    )
                    for written in bag:
                        lock.keep()
                        yield written
                    continue
                written = _segment_one(segmenter, scan_path, out_dir / rel, format, label_ids, ply, png, loop)
                if bar is not None:
                    bar.update(1)
                if written is not None:
                    lock.keep()
                    yield written
    finally:
        if bar is not None:
            bar.close()


def _segment_one(
    segmenter: Segmenter,
    scan_path: Path,
    base: Path,
    format: str | None,
    label_ids: LabelIds,
    ply: bool,
    png: bool,
    loop: ScoreLoop,
    read: Callable[[], ScanPrediction] | None = None,
) -> SegmentedFile | None:
    """Segment one scan and commit its outputs together; None when it failed (listed in ``loop``).

    ``read`` reads and segments the scan when it is not a file of its own (a bag message).
    """
    label_path = base.with_name(base.name + ".label")
    ply_path = base.with_name(base.name + ".ply")
    png_path = base.with_name(base.name + ".png")
    beside = find_label_file(scan_path)
    if beside is not None and os.path.realpath(beside) == os.path.realpath(label_path):
        raise ConfigError(
            f"{label_path} is the label file of {scan_path}; choose another --out "
            "folder so that it is not overwritten"
        )
    try:
        result = segmenter.segment_file(scan_path, format) if read is None else read()
    except SCAN_ERRORS as err:
        loop.fail(err, str(scan_path))
        return None
    pred = result.prediction
    with atomic_files() as files:
        write_kitti_label(files.temporary(label_path), _label_words(result.row_labels, label_ids))
        if ply:
            features = {}
            if result.scan.intensity is not None and result.scan.intensity.ndim == 1:
                features["intensity"] = result.scan.intensity.astype(np.float32)
            write_ply(
                files.temporary(ply_path),
                result.scan.points,
                labels=pred.labels.astype(np.int32),
                features=features,
            )
        else:
            files.remove(ply_path)
        if png:
            save_prediction_png(
                files.temporary(png_path),
                pred.cell_labels,
                occupancy=pred.occupancy,
                cell_range=pred.cell_range,
                axes=segmenter.projection.axes,
                title=f"{_printable(scan_path.name)}: {segmenter.describe().split(' from ')[0]}",
            )
        else:
            files.remove(png_path)
    counts = np.bincount(result.row_labels, minlength=6)[:6].tolist()
    loop.scans += 1
    loop.points += int(result.row_labels.shape[0])
    loop.timings = loop.timings + pred.timings
    return SegmentedFile(
        source=scan_path,
        label_path=label_path,
        ply_path=ply_path if ply else None,
        png_path=png_path if png else None,
        points_read=int(result.row_labels.shape[0]),
        points_segmented=len(result.scan),
        points_beyond_range=pred.beyond_range,
        class_counts=[int(c) for c in counts],
        timings=pred.timings,
    )


def segment_files(
    segmenter: Segmenter,
    inputs: Sequence[PathLike],
    out: PathLike,
    *,
    format: str | None = None,
    label_ids: LabelIds = "sphnet5",
    ply: bool = True,
    png: bool = True,
    progress: bool = False,
    loop: ScoreLoop | None = None,
    topic: str | None = None,
    labelled_bag: bool = False,
) -> list[SegmentedFile]:
    """Segment every scan of ``inputs`` (files, or folders searched recursively) into ``out``.

    Args:
        segmenter: the model (:meth:`Segmenter.from_checkpoint`).
        inputs: scan files and folders.
        out: output folder (created).
        format: point format for every file (``formats.FORMATS``); from each extension when None.
        label_ids: ``"sphnet5"`` (five-class ids) or ``"semantickitti"`` (representative raw ids).
        ply, png: also write the coloured PLY / the PNG of the grid.
        progress: report progress on stderr (:mod:`sphnet._progress`: a bar on a terminal, else lines).
        loop: counts, summed timings and failures of the run; with ``ScoreLoop(fail_fast=False)`` a scan
            that cannot be read or segmented is listed in ``loop.failures`` and the others are segmented
            (default: the first such scan raises its error).
        topic: the PointCloud2 topic of ROS bags among the inputs (None: a bag's only one).
        labelled_bag: also write a copy of each bag with the labelled clouds (:mod:`sphnet.inference._bags`).

    Raises:
        InputFileError / UnknownFormatError: a missing input, a folder without scans, an unreadable file.
        ConfigError: output name clashes, or an output that would overwrite a scan's own label file.
        OutputError: ``out`` cannot be written (checked before any scan is read), another run writes it.
    """
    return list(
        iter_segment_files(
            segmenter,
            inputs,
            out,
            format=format,
            label_ids=label_ids,
            ply=ply,
            png=png,
            progress=progress,
            loop=loop,
            topic=topic,
            labelled_bag=labelled_bag,
        )
    )
