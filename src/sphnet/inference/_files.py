"""Segment scan files and write the results: ``.label``, coloured PLY and a PNG of the grid per scan.

Output per scan ``<stem>`` (``000123.bin`` -> ``000123``; ``x.pcd.bin`` -> ``x``):
    * ``<stem>.label``: SemanticKITTI label file, one little-endian uint32 per row of the input file, in
      the order read (semantic id in the lower 16 bits, instance 0). Rows the reader dropped (non-finite
      coordinates, points at the origin) get 0. Ids (``label_ids``): ``"class"``, the class ids of the
      model's taxonomy (``"sphnet5"``: the same, for a five-class model); ``"semantickitti"``, raw
      SemanticKITTI ids, the inverse of the taxonomy's SemanticKITTI map (19 classes: semantic-kitti-api's
      learning_map_inv; five classes: one representative id per class, 0 unlabeled, 10 car, 30 person,
      40 road, 50 building, 70 vegetation); ``"auto"`` (default): raw SemanticKITTI ids for scans in the
      SemanticKITTI layout when the taxonomy has such a map, class ids otherwise.
    * ``<stem>.ply``: the kept points with ``red green blue`` (class colour of the taxonomy) and ``label``
      (class id).
    * ``<stem>.png``: input range, prediction on the grid (sphere or range image), the taxonomy's legend.
A scan found under an input folder in the SemanticKITTI layout (``.../sequences/NN/velodyne/<stem>.bin``)
goes to ``OUT/sequences/NN/predictions/<stem>.*``, where semantic-kitti-api looks for predictions; when its
ids are raw SemanticKITTI ids the api's dataset config for the taxonomy is written beside,
``OUT/semantic-kitti-api.yaml`` (:data:`API_CONFIG`; pass it as the api's ``--datacfg``; every split lists
the sequences under ``OUT/sequences``). Another scan found under a folder ``D`` goes to ``OUT/<path relative
to D without its suffix>.*``, so sequences of a dataset keep apart; a scan named on the command line goes to
``OUT/<stem>.*``. A ROS bag is one entry with the stem of a file, and each message of its topic a scan
(:mod:`sphnet.inference._bags`).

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
import yaml

from sphnet._io import (
    FOLDER_MARK,
    atomic_files,
    atomic_open,
    check_output_folder,
    folder_lock,
    recover_folder,
)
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
from sphnet.data.taxonomy import LabelMap, Taxonomy, load_label_map, semantic_kitti_api_config
from sphnet.errors import ConfigError, InputFileError, LabelMapError, UnknownFormatError
from sphnet.evaluation.score import SCAN_ERRORS, InferenceTimings, ScoreLoop
from sphnet.inference._bags import count_scans, segment_bag
from sphnet.inference._segmenter import ScanPrediction, Segmenter
from sphnet.viz import save_prediction_png

__all__ = [
    "API_CONFIG",
    "LABEL_IDS",
    "SEMANTICKITTI_IDS",
    "SegmentedFile",
    "find_scans",
    "iter_segment_files",
    "kitti_layout_stem",
    "scan_stem",
    "segment_files",
]

LabelIds = Literal["auto", "class", "sphnet5", "semantickitti"]
#: The choices of ``label_ids`` (see the module).
LABEL_IDS: tuple[str, ...] = ("auto", "class", "sphnet5", "semantickitti")
#: The semantic-kitti-api dataset config written beside SemanticKITTI-layout predictions.
API_CONFIG = "semantic-kitti-api.yaml"

#: Representative SemanticKITTI raw id per ``sphnet5`` class id (the inverse of its semantickitti map:
#: 0, 10, 30, 40, 50, 70). Other taxonomies: ``load_label_map("semantickitti", taxonomy).inverse()``.
SEMANTICKITTI_IDS = load_label_map("semantickitti").inverse()


@dataclass
class SegmentedFile:
    """What :func:`segment_files` wrote for one scan.

    Attributes:
        source: the scan file.
        label_path, ply_path, png_path: outputs (None when not written).
        points_read: rows in the file (= entries of the ``.label`` file).
        points_segmented: points the network saw (rows minus those the reader dropped).
        points_beyond_range: points beyond the projection's maximum range (labelled 0, like dropped rows).
        class_counts: `[C]` number of file rows per class id of the taxonomy (dropped rows count as 0).
        timings: seconds per stage (reading, sampling, network, back-projection).
        label_ids: what the ``.label`` file holds: ``"class"`` ids or raw ``"semantickitti"`` ids.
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
    label_ids: str = "class"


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


def kitti_layout_stem(scan: PathLike) -> Path | None:
    """``sequences/NN/predictions/<stem>`` for a scan at ``.../sequences/NN/velodyne/<stem>.<ext>`` (the
    SemanticKITTI layout, as semantic-kitti-api reads predictions), else None."""
    p = Path(scan)
    if p.parent.name == "velodyne" and p.parent.parent.parent.name == "sequences":
        return Path("sequences", p.parent.parent.name, "predictions", scan_stem(p))
    return None


def find_scans(
    inputs: Sequence[PathLike], exclude: PathLike | None = None, format: str | None = None
) -> list[tuple[Path, Path]]:
    """List scan files and the output stem of each: ``[(scan, relative output path without suffix)]``.

    Files are taken as given (without ``format``, their extension must be a known one); folders are
    searched recursively, in sorted order, for files with a point-cloud extension
    (``formats.detect_format``), skipping hidden files, nuScenes ``*_lidarseg.bin`` label files, anything
    under ``exclude`` (the output folder), folders that sphnet writes (those holding the mark file
    ``.sphnet``: earlier outputs) and symbolic links to folders (which could loop). A scan found in the
    SemanticKITTI layout gets ``sequences/NN/predictions/<stem>`` (:func:`kitti_layout_stem`), one named as
    a file its stem.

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
            found += [(f, kitti_layout_stem(f) or f.relative_to(p).parent / scan_stem(f)) for f in files]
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


class _LabelIds:
    """How the ``.label`` ids of one run are chosen (``label_ids`` of :func:`segment_files`)."""

    def __init__(self, label_ids: str, taxonomy: Taxonomy) -> None:
        if label_ids not in LABEL_IDS:
            raise ConfigError(f"label ids: expected one of {', '.join(LABEL_IDS)}, got {label_ids!r}")
        if label_ids == "sphnet5" and taxonomy.name != "sphnet5":
            raise ConfigError(
                f"label ids 'sphnet5': the model predicts the taxonomy '{taxonomy.name}'; "
                "use 'class' for its class ids"
            )
        self.choice = label_ids
        self.kitti: LabelMap | None = None
        try:
            self.kitti = load_label_map("semantickitti", taxonomy)
        except LabelMapError:
            if label_ids == "semantickitti":
                raise ConfigError(
                    f"label ids 'semantickitti': sphnet has no map of SemanticKITTI ids into the model's "
                    f"taxonomy '{taxonomy.name}'; use 'class'"
                ) from None
        self.raw = None if self.kitti is None else self.kitti.inverse()
        if self.raw is not None and (self.raw < 0).any():
            self.raw, self.kitti = None, None  # a class without a raw id cannot be written as one

    def kind(self, rel: Path) -> str:
        """``"semantickitti"`` or ``"class"`` for a scan written to ``OUT/rel``."""
        if self.choice == "semantickitti" or (
            self.choice == "auto" and self.raw is not None and _api_layout(rel)
        ):
            return "semantickitti"
        return "class"

    def words(self, row_labels: np.ndarray, kind: str) -> np.ndarray:
        """The ``.label`` ids `[N]` int64 of class labels `[N]`."""
        labels = row_labels.astype(np.int64)
        return labels if kind == "class" else self.raw[labels]  # type: ignore[index]


def _api_layout(rel: Path) -> bool:
    """Whether ``OUT/rel`` is in semantic-kitti-api's layout (``sequences/NN/predictions/<stem>``)."""
    parts = rel.parts
    return len(parts) == 4 and parts[0] == "sequences" and parts[2] == "predictions"


def _write_api_config(out_dir: Path, kitti: LabelMap) -> Path:
    """``OUT/semantic-kitti-api.yaml`` for the sequences with predictions under ``OUT/sequences``."""
    root = out_dir / "sequences"
    sequences = sorted(
        d.name for d in root.iterdir() if d.name.isdigit() and any((d / "predictions").glob("*.label"))
    )
    path = out_dir / API_CONFIG
    with atomic_open(path, "w") as fh:
        fh.write(
            f"# semantic-kitti-api dataset config for sphnet's taxonomy '{kitti.taxonomy.name}' (written by "
            "sphnet segment): python evaluate_semantics.py --dataset ROOT --predictions OUT "
            f"--datacfg OUT/{API_CONFIG}\n"
        )
        yaml.safe_dump(semantic_kitti_api_config(kitti, sequences), fh, sort_keys=False)
    return path


def _drop_stale_api_config(out_dir: Path, scans: Sequence[tuple[Path, Path]], ids: _LabelIds) -> None:
    """Delete ``OUT/semantic-kitti-api.yaml`` of an earlier run when this run writes class ids into the
    api layout: the config maps raw SemanticKITTI ids, and read with it the class ids would be scored as
    other classes (1 is the api's "outlier", 2..5 are not in its map at all). Done before the first scan
    is committed, so that an interrupted run leaves no config beside class-id predictions either."""
    stale = (out_dir / API_CONFIG).is_file()
    if stale and any(
        _api_layout(rel) and ids.kind(rel) == "class" for scan, rel in scans if not is_bag(scan)
    ):
        with atomic_files() as files:
            files.remove(out_dir / API_CONFIG)


def iter_segment_files(
    segmenter: Segmenter,
    inputs: Sequence[PathLike],
    out: PathLike,
    *,
    format: str | None = None,
    label_ids: LabelIds = "auto",
    ply: bool = True,
    png: bool = True,
    progress: bool = False,
    loop: ScoreLoop | None = None,
    topic: str | None = None,
    labelled_bag: bool = False,
    sensor_origin: Sequence[float] | None = None,
) -> Iterator[SegmentedFile]:
    """:func:`segment_files`, yielding each result as soon as its files are written (the api config after
    the last one)."""
    loop = ScoreLoop() if loop is None else loop
    out_dir = check_output_folder(out)
    ids = _LabelIds(label_ids, segmenter.taxonomy)  # validate before any work
    scans = find_scans(inputs, exclude=out_dir, format=format)
    bar = None
    if progress:
        from sphnet._progress import Progress

        bar = Progress(total=count_scans(scans, topic), desc="segment")
    try:
        with folder_lock(out_dir, "sphnet segment") as lock:
            recover_folder(out_dir, recursive=True)
            _drop_stale_api_config(out_dir, scans, ids)
            kitti_raw = False
            for scan_path, rel in scans:
                if is_bag(scan_path):  # a scan per message
                    bag = segment_bag(
                        segmenter,
                        scan_path,
                        out_dir / rel,
                        _segment_one,
                        bar,
                        topic=topic,
                        ids=ids,
                        kind=ids.kind(rel),
                        ply=ply,
                        png=png,
                        loop=loop,
                        labelled_bag=labelled_bag,
                        sensor_origin=sensor_origin,
                    )
                    for written in bag:
                        lock.keep()
                        yield written
                    continue
                written = _segment_one(
                    segmenter,
                    scan_path,
                    out_dir / rel,
                    format,
                    ids,
                    ids.kind(rel),
                    ply,
                    png,
                    loop,
                    sensor_origin,
                )
                if bar is not None:
                    bar.update(1)
                if written is not None:
                    lock.keep()
                    kitti_raw |= written.label_ids == "semantickitti" and _api_layout(rel)
                    yield written
            if kitti_raw and ids.kitti is not None:
                _write_api_config(out_dir, ids.kitti)
    finally:
        if bar is not None:
            bar.close()


def _png_title(scan_path: Path, segmenter: Segmenter) -> str:
    """The PNG's title: the scan's file name above the model (two lines: on one line they are wider than
    the picture of a sphere and the figure cuts them off at both sides)."""
    return f"{_printable(scan_path.name)}\n{segmenter.describe().split(' from ')[0]}"


def _segment_one(
    segmenter: Segmenter,
    scan_path: Path,
    base: Path,
    format: str | None,
    ids: _LabelIds,
    kind: str,
    ply: bool,
    png: bool,
    loop: ScoreLoop,
    sensor_origin: Sequence[float] | None,
    read: Callable[[], ScanPrediction] | None = None,
) -> SegmentedFile | None:
    """Segment one scan and commit its outputs together (``.label`` ids of ``kind``); None when it failed
    (listed in ``loop``).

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
        result = (
            segmenter.segment_file(scan_path, format, sensor_origin=sensor_origin) if read is None else read()
        )
    except SCAN_ERRORS as err:
        loop.fail(err, str(scan_path))
        return None
    pred = result.prediction
    taxonomy = segmenter.taxonomy
    with atomic_files() as files:
        write_kitti_label(files.temporary(label_path), ids.words(result.row_labels, kind))
        if ply:
            features = {}
            if result.scan.intensity is not None and result.scan.intensity.ndim == 1:
                features["intensity"] = result.scan.intensity.astype(np.float32)
            write_ply(
                files.temporary(ply_path),
                result.scan.points,
                labels=pred.labels.astype(np.int32),
                colors=taxonomy.colorize(pred.labels),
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
                title=_png_title(scan_path, segmenter),
                taxonomy=taxonomy,
            )
        else:
            files.remove(png_path)
    counts = np.bincount(result.row_labels, minlength=taxonomy.num_classes)[: taxonomy.num_classes].tolist()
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
        label_ids=kind,
    )


def segment_files(
    segmenter: Segmenter,
    inputs: Sequence[PathLike],
    out: PathLike,
    *,
    format: str | None = None,
    label_ids: LabelIds = "auto",
    ply: bool = True,
    png: bool = True,
    progress: bool = False,
    loop: ScoreLoop | None = None,
    topic: str | None = None,
    labelled_bag: bool = False,
    sensor_origin: Sequence[float] | None = None,
) -> list[SegmentedFile]:
    """Segment every scan of ``inputs`` (files, or folders searched recursively) into ``out``.

    Args:
        segmenter: the model (:meth:`Segmenter.from_checkpoint`).
        inputs: scan files and folders.
        out: output folder (created).
        format: point format for every file (``formats.FORMATS``); from each extension when None.
        label_ids: ``"auto"``, ``"class"``, ``"sphnet5"`` or ``"semantickitti"`` (see the module).
        ply, png: also write the coloured PLY / the PNG of the grid.
        progress: report progress on stderr (:mod:`sphnet._progress`: a bar on a terminal, else lines).
        loop: counts, summed timings and failures of the run; with ``ScoreLoop(fail_fast=False)`` a scan
            that cannot be read or segmented is listed in ``loop.failures`` and the others are segmented
            (default: the first such scan raises its error).
        topic: the PointCloud2 topic of ROS bags among the inputs (None: a bag's only one).
        labelled_bag: also write a copy of each bag with the labelled clouds (:mod:`sphnet.inference._bags`).
        sensor_origin: the sensor's position X, Y, Z in the files' coordinates (georeferenced scans);
            None: each file's origin (:func:`sphnet.data.formats.core.to_sensor_frame`).

    Raises:
        InputFileError / UnknownFormatError: a missing input, a folder without scans, an unreadable file.
        ConfigError: output name clashes, an output that would overwrite a scan's own label file, label
            ids the taxonomy cannot be written as.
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
            sensor_origin=sensor_origin,
        )
    )
