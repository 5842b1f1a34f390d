"""Evaluate a model on labelled datasets: per-point and per-cell metrics per dataset and sensor.

Metrics are those of :mod:`sphnet.evaluation.metrics` (confusion matrices pooled over every scan, ground truth
0 skipped, a prediction of 0 on a labelled point counted as an error; mIoU over the classes present and
mIoU over all classes as semantic-kitti-api, each under its name), in the classes of the predictor's
taxonomy: every root's labels are mapped into it (the dataset's shipped map into that taxonomy, or
``label_map=``).
Point metrics are computed on the points the reader kept (rows with non-finite coordinates or at the
origin have no prediction and are not scored), after back-projection with the segmenter's kNN setting.
Cell metrics are on the grid cells (or range-image pixels) that hold a labelled point, named as such.

Output: one table per dataset root (a row per sensor and the root's pooled row), plus an ``all datasets``
table with one row per root when several roots are given; ``metrics.md`` holds the tables and
``metrics.json`` the full reports (:meth:`SegmentationMetrics.report`: per-class IoU, support, confusion
matrices, mIoU, accuracy, per group), the model, and the mean time per scan and stage. Each root also gets
a :class:`RawClassBreakdown`: where the scored points of every raw dataset class went (a trunk or a pole
that a five-class model calls person shows there, merged into vegetation and man-made in the IoU table).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sphnet._io import atomic_open
from sphnet._markdown import percent, table
from sphnet._types import PathLike
from sphnet.data.datasets import open_dataset
from sphnet.data.formats.core import to_sensor_frame
from sphnet.data.taxonomy import SPHNET5, LabelMap, Taxonomy
from sphnet.errors import ConfigError, InputFileError
from sphnet.evaluation.metrics import SegmentationMetrics
from sphnet.evaluation.score import (
    SCAN_ERRORS,
    InferenceTimings,
    Predictor,
    ScanFailure,
    ScoreLoop,
    sample_source,
    score,
)

__all__ = ["DatasetEvaluation", "Evaluation", "RawClassBreakdown", "evaluate"]


@dataclass
class RawClassBreakdown:
    """Predicted classes of the scored points of each raw dataset class (ground truth > 0 after mapping).

    ``counts[raw]`` is `[C]`: how many points of raw id ``raw`` were predicted as each class of
    ``taxonomy``; ``label_map`` names the raw ids and the class each is scored as.
    """

    taxonomy: Taxonomy
    label_map: LabelMap | None = None
    counts: dict[int, np.ndarray] = field(default_factory=dict)

    def update(self, raw: np.ndarray, target: np.ndarray, pred: np.ndarray) -> None:
        """Add one scan: raw ids `[N]`, mapped ground truth `[N]` (0 = not scored), predictions `[N]`."""
        scored = np.asarray(target) > 0
        ids, row = np.unique(np.asarray(raw, dtype=np.int64)[scored], return_inverse=True)
        c = self.taxonomy.num_classes
        flat = np.bincount(row * c + np.asarray(pred, dtype=np.int64)[scored], minlength=len(ids) * c)
        for raw_id, counts in zip(ids.tolist(), flat.reshape(len(ids), c), strict=True):
            self.counts[raw_id] = self.counts.get(raw_id, 0) + counts

    def _scored_as(self, raw: int) -> str:
        cls = None if self.label_map is None else self.label_map.table.get(raw, self.label_map.default)
        return "?" if cls is None else self.taxonomy.class_names[cls]

    def _name(self, raw: int) -> str:
        return "" if self.label_map is None else self.label_map.raw_names.get(raw, "")

    def to_markdown(self, title: str) -> str:
        """One row per raw id: its name, the class it is scored as, its points, the share predicted as each
        class (percent of the row)."""
        names = self.taxonomy.class_names[1:]
        rows = []
        for raw in sorted(self.counts):
            n = self.counts[raw]
            total = int(n.sum())
            shares = [percent(x / total) for x in n[1:]]
            rows.append([str(raw), self._name(raw), self._scored_as(raw), str(total), *shares])
        header = ["raw id", "name", "scored as", "points", *(f"-> {c}" for c in names)]
        return "\n".join([f"### {title}: where each raw class went", "", *table(header, rows), ""])

    def report(self) -> dict[str, Any]:
        """JSON-safe: raw id -> name, scored-as class and predicted-class counts by class name."""
        return {
            str(raw): {
                "name": self._name(raw),
                "scored_as": self._scored_as(raw),
                "predicted": dict(zip(self.taxonomy.class_names, (int(x) for x in n), strict=True)),
            }
            for raw, n in sorted(self.counts.items())
        }


@dataclass
class DatasetEvaluation:
    """Metrics of one dataset root.

    Attributes:
        name: label of the root in tables (``<adapter>:<folder name>``).
        root: the dataset root.
        metrics: groups = the sensors of the root; ``overall`` = the whole root.
        raw_classes: the predicted classes of each raw class of the root (None: not collected).
        scans: scans scored; skipped: scans without labels (not scored), listed in ``unlabelled``.
        failures: scans that could not be read or segmented (``evaluate(..., fail_fast=False)``).
        timings: summed over the scored scans.
    """

    name: str
    root: Path
    metrics: SegmentationMetrics
    raw_classes: RawClassBreakdown | None = None
    scans: int = 0
    skipped: int = 0
    timings: InferenceTimings = field(default_factory=InferenceTimings)
    unlabelled: list[str] = field(default_factory=list)
    failures: list[ScanFailure] = field(default_factory=list)

    def to_markdown(self) -> str:
        """The root's table (sensor rows and the pooled row), and what was not scored."""
        tables = self.metrics.to_markdown(title=f"{self.name} ({self.root})")
        if self.raw_classes is not None and self.raw_classes.counts:
            tables += "\n" + self.raw_classes.to_markdown(self.name)
        notes = []
        if self.skipped:
            notes.append(f"{self.skipped} scan(s) without labels not scored")
        if self.failures:
            notes.append(f"{len(self.failures)} scan(s) could not be read or segmented")
        return tables if not notes else f"{tables}\n{self.scans} scan(s) scored; {'; '.join(notes)}.\n"


@dataclass
class Evaluation:
    """Result of :func:`evaluate`: one :class:`DatasetEvaluation` per root and the pooled metrics
    (groups = the roots' names)."""

    model: str
    datasets: list[DatasetEvaluation]
    combined: SegmentationMetrics

    @property
    def failures(self) -> list[ScanFailure]:
        """The scans of every root that could not be read or segmented."""
        return [f for d in self.datasets for f in d.failures]

    def to_markdown(self) -> str:
        """All tables: one per root, then the all-datasets table when there are several roots."""
        parts = [f"# Evaluation of {self.model}", ""]
        parts += [d.to_markdown() for d in self.datasets]
        if len(self.datasets) > 1:
            parts.append(self.combined.to_markdown(title="all datasets (one row per dataset root)"))
        return "\n".join(parts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict: model, per-root reports and timings, the pooled report."""

        def per_scan(t: InferenceTimings, n: int) -> dict[str, float | None]:
            return {k: (v / n if n else None) for k, v in t.to_dict().items()}

        return {
            "model": self.model,
            "datasets": {
                d.name: {
                    "root": str(d.root),
                    "scans": d.scans,
                    "skipped_unlabelled": d.skipped,
                    "unlabelled_scans": list(d.unlabelled),
                    "failed_scans": [{"source": f.source, "reason": f.reason} for f in d.failures],
                    "mean_seconds_per_scan": per_scan(d.timings, d.scans),
                    **d.metrics.report(),
                    **({} if d.raw_classes is None else {"raw_classes": d.raw_classes.report()}),
                }
                for d in self.datasets
            },
            "combined": self.combined.report(),
        }

    def write(self, out: PathLike) -> tuple[Path, Path]:
        """Write ``out/metrics.md`` and ``out/metrics.json`` (atomically); returns both paths."""
        folder = Path(out)
        md, js = folder / "metrics.md", folder / "metrics.json"
        with atomic_open(md, "w") as fh:
            fh.write(self.to_markdown())
        with atomic_open(js, "w") as fh:
            json.dump(_json_safe(self.to_dict()), fh, indent=2, allow_nan=False)
            fh.write("\n")
        return md, js


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _root_names(dataset: str, roots: Sequence[Path]) -> list[str]:
    names = [f"{dataset}:{r.resolve().name or r}" for r in roots]
    if len(set(names)) == len(names):
        return names
    return [f"{dataset}:{r}" for r in roots]


def _in_sensor_frame(
    samples: Iterable[Any], sensor_origin: Sequence[float] | None, loop: ScoreLoop
) -> Iterator[Any]:
    """Each sample with its scan in its sensor's frame (:func:`to_sensor_frame`); a refused scan goes to
    ``loop.fail``."""
    for sample in samples:
        if isinstance(sample, ScanFailure):
            yield sample
            continue
        try:
            scan = to_sensor_frame(sample.scan, sensor_origin)
        except SCAN_ERRORS as err:
            loop.fail(err, sample_source(sample))
            continue
        yield sample if scan is sample.scan else dataclasses.replace(sample, scan=scan)


def check_max_scans(max_scans: int | None) -> None:
    """ConfigError unless ``max_scans`` is a positive integer or None (scans per dataset root)."""
    bad = isinstance(max_scans, bool) or not isinstance(max_scans, int) or max_scans < 1
    if max_scans is not None and bad:
        raise ConfigError(f"max_scans: expected a positive integer or None, got {max_scans!r}")


def evaluate(
    predictor: Predictor,
    data: Sequence[PathLike],
    *,
    model: str = "model",
    dataset: str = "semantickitti",
    split: str | None = None,
    max_scans: int | None = None,
    progress: bool = False,
    fail_fast: bool = True,
    taxonomy: Taxonomy | None = None,
    sensor_origin: Sequence[float] | None = None,
    **dataset_options: Any,
) -> Evaluation:
    """Segment every labelled scan of each dataset root and accumulate point and cell metrics.

    Args:
        predictor: the model to evaluate (e.g. :class:`sphnet.inference.Segmenter`).
        data: dataset roots, each in the layout of the ``dataset`` adapter (SemanticKITTI layout for
            ``semantickitti`` and ``simulated``: ``ROOT/sequences/NN/{velodyne,labels}``).
        model: how tables name the model (e.g. ``Segmenter.describe()``).
        dataset: adapter name of :data:`sphnet.data.datasets.DATASETS` (aliases such as ``kitti`` work).
        split: the adapter's split (``val``, ``train``, ...); None = its default (every sequence present
            for the SemanticKITTI layout).
        max_scans: score at most this many scans per root (the first ones), None for all.
        progress: progress per root on stderr (:mod:`sphnet._progress`).
        fail_fast: the first scan that cannot be read or segmented raises its error; False: such scans are
            listed in ``DatasetEvaluation.failures`` (and :attr:`Evaluation.failures`) and the rest scored.
        taxonomy: the classes scored; None: the predictor's ``taxonomy`` attribute (a Segmenter's, from its
            checkpoint), else ``sphnet5``.
        sensor_origin: the sensor's position X, Y, Z in the scans' coordinates (georeferenced scans); None:
            each file's origin, and a scan far from it is refused (:func:`to_sensor_frame`).
        dataset_options: passed to the adapter (``sequences=[...]``, ``label_map=...``: a map into the
            taxonomy; default: the dataset's shipped map into it).

    Raises:
        InputFileError: a root that does not exist or has no labelled scan (none that failed either).
        ConfigError: unknown dataset or split, a bad ``max_scans``.
        LabelMapError: no shipped map of the dataset into the taxonomy (give ``label_map=``).
    """
    if not data:
        raise ConfigError("give at least one dataset root")
    check_max_scans(max_scans)
    roots = [Path(d) for d in data]
    for r in roots:
        if not r.exists():
            raise InputFileError(r, "no such dataset folder")
    if taxonomy is None:
        taxonomy = getattr(predictor, "taxonomy", None) or SPHNET5
    combined = SegmentationMetrics.of(taxonomy)
    results: list[DatasetEvaluation] = []
    for root, name in zip(roots, _root_names(dataset, roots), strict=True):
        ds = open_dataset(dataset, root, split=split, taxonomy=taxonomy, **dataset_options)
        raw_classes = RawClassBreakdown(taxonomy, ds.label_map)
        result = DatasetEvaluation(
            name=name, root=root, metrics=SegmentationMetrics.of(taxonomy), raw_classes=raw_classes
        )
        count = len(ds) if max_scans is None else min(len(ds), max_scans)
        loop = ScoreLoop(fail_fast=fail_fast)
        for sample, prediction in score(
            predictor,
            _in_sensor_frame(loop.read(ds, range(count)), sensor_origin, loop),
            result.metrics,
            lambda sample: f"sensor {sample.sensor}",
            loop=loop,
            progress=f"evaluate {name}" if progress else None,
            total=count,
        ):
            if sample.scan.labels is not None:
                raw_classes.update(sample.scan.labels, sample.labels, prediction.labels)
        result.scans, result.skipped, result.timings = loop.scans, loop.skipped, loop.timings
        result.unlabelled, result.failures = loop.unlabelled, loop.failures
        if result.scans == 0 and not result.failures:
            raise InputFileError(
                root,
                f"{dataset}: no labelled scan among the {count} listed "
                f"(split {split or 'default'}); evaluation needs ground-truth labels",
            )
        combined.merge_as(name, result.metrics)
        results.append(result)
    return Evaluation(model=model, datasets=results, combined=combined)
