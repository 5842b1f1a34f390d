"""One scoring loop for every caller: training validation, ``sphnet evaluate``, the demo and the studies.

``score(predictor, samples, metrics, groups)`` reads labelled samples one by one, segments each with the
predictor (anything with ``predict(points, labels, *, intensity) -> Prediction``, such as
:class:`sphnet.inference.Segmenter`), adds point and cell results to ``metrics`` under the groups the
sample belongs to, and yields every (sample, prediction) so that callers can write outputs as they go.

Failures are part of the loop's contract, kept in its :class:`ScoreLoop`:

* samples without labels are not scored; they are counted in ``skipped`` and listed in ``unlabelled``;
* a scan that cannot be read or segmented (:data:`SCAN_ERRORS`: a bad file, labels outside the map, a
  cloud the projection refuses) stops the loop with its error when ``fail_fast`` (the default), else it is
  listed in ``failures`` (a :class:`ScanFailure`: the file and the reason) and the loop goes on. Errors that
  are no one scan's fault (an output that cannot be written, a checkpoint or configuration error) always
  stop it. Reading goes through :meth:`ScoreLoop.read` so that a bad file does not end the iteration;
  loaders that read in worker processes hand a bad scan over as a :class:`ScanFailure` item.

Every per-scan loop of sphnet (``sphnet segment`` too) keeps its counts and failures in a ScoreLoop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from sphnet.errors import CheckpointError, ConfigError, InputFileError, OutputError, SphnetError
from sphnet.evaluation.metrics import SegmentationMetrics

__all__ = [
    "SCAN_ERRORS",
    "InferenceTimings",
    "Prediction",
    "Predictor",
    "ScanFailure",
    "ScoreLoop",
    "score",
]

#: What one bad scan raises: its file is unreadable or malformed, its labels or points are refused.
SCAN_ERRORS: tuple[type[BaseException], ...] = (SphnetError, OSError)
# ... except these, which are no one scan's fault: the run cannot go on
_RUN_ERRORS = (OutputError, CheckpointError, ConfigError)


@dataclass
class InferenceTimings:
    """Seconds spent per stage of one scan (or summed over several): the paper's runtime split.

    Attributes:
        reading: reading the file (0 when points are passed in memory).
        sampling: points to the network input (grid or range image), incl. the copy to the device.
        network: the forward pass.
        back_projection: cells to points, incl. kNN refinement and the copy back to the CPU.
    """

    reading: float = 0.0
    sampling: float = 0.0
    network: float = 0.0
    back_projection: float = 0.0

    @property
    def total(self) -> float:
        """reading + sampling + network + back_projection."""
        return self.reading + self.sampling + self.network + self.back_projection

    def __add__(self, other: InferenceTimings) -> InferenceTimings:
        return InferenceTimings(
            self.reading + other.reading,
            self.sampling + other.sampling,
            self.network + other.network,
            self.back_projection + other.back_projection,
        )

    def to_dict(self) -> dict[str, float]:
        """Plain dict with the four stages and ``total``."""
        return {
            "reading": self.reading,
            "sampling": self.sampling,
            "network": self.network,
            "back_projection": self.back_projection,
            "total": self.total,
        }


@dataclass
class Prediction:
    """The result of segmenting one scan.

    Attributes:
        labels: `[N]` uint8 class of every input point, in input order (0 only for points beyond the
            projection's maximum range: no measurement, no prediction).
        cell_labels: `[H, W]` uint8 predicted class of every cell / pixel (also of empty ones).
        occupancy: `[H, W]` bool, the cell holds a point.
        cell_range: `[H, W]` float32 range in metres of each cell's closest point, 0 where empty.
        cell_target: `[H, W]` int64 ground-truth class of each cell (0 = ignore / empty) when labels were
            given, else None.
        beyond_range: points beyond the projection's maximum range (labelled 0).
        timings: seconds per stage.
    """

    labels: np.ndarray
    cell_labels: np.ndarray
    occupancy: np.ndarray
    cell_range: np.ndarray
    cell_target: np.ndarray | None
    beyond_range: int = 0
    timings: InferenceTimings = field(default_factory=InferenceTimings)


class Predictor(Protocol):
    """Anything that segments a cloud: points `[N, 3]`, labels `[N]` (for cell targets), intensity `[N]`."""

    def predict(self, points: Any, labels: Any = None, *, intensity: Any = None) -> Prediction: ...


@dataclass(frozen=True)
class ScanFailure:
    """A scan that could not be read or segmented: ``source`` (its file, or where it is listed) and
    ``reason`` (one line); ``str()`` is ``"source: reason"``."""

    source: str
    reason: str

    @classmethod
    def from_error(cls, err: BaseException, source: str) -> ScanFailure:
        """The failure of ``err`` (an InputFileError or OSError names its own file; else ``source``)."""
        if isinstance(err, InputFileError):
            return cls(err.path, err.problem)
        if isinstance(err, OSError) and err.filename is not None:
            return cls(str(err.filename), err.strerror or type(err).__name__)
        return cls(source, " ".join(str(err).split()) or type(err).__name__)

    def error(self) -> InputFileError:
        """The failure as an exception (for a failure handed over by a worker process)."""
        return InputFileError(self.source, self.reason)

    def __str__(self) -> str:
        return f"{self.source}: {self.reason}"


@dataclass
class ScoreLoop:
    """Counts and failures of a :func:`score` run (or another per-scan loop), filled while it is consumed.

    Attributes:
        scans: scans scored (or segmented); points: their labelled points (segmented: their file rows);
            timings: their summed stages.
        skipped: scans without labels, not scored; unlabelled: their files, in order.
        fail_fast: the first scan that cannot be read or segmented stops the loop with its error (the
            default); False: it is listed in ``failures`` and the loop goes on.
        failures: the scans that could not be read or segmented, in order (only when not ``fail_fast``).
    """

    scans: int = 0
    skipped: int = 0
    points: int = 0
    timings: InferenceTimings = field(default_factory=InferenceTimings)
    fail_fast: bool = True
    failures: list[ScanFailure] = field(default_factory=list)
    unlabelled: list[str] = field(default_factory=list)

    def fail(self, err: BaseException, source: str) -> None:
        """Handle the error of one scan: re-raise it when ``fail_fast`` or when it is not one scan's fault
        (not in :data:`SCAN_ERRORS`, or an output, checkpoint or configuration error), else list it."""
        if self.fail_fast or isinstance(err, _RUN_ERRORS) or not isinstance(err, SCAN_ERRORS):
            raise err
        self.failures.append(ScanFailure.from_error(err, source))

    def add(self, failure: ScanFailure) -> None:
        """List a failure found elsewhere (a worker process); raises it when ``fail_fast``."""
        if self.fail_fast:
            raise failure.error()
        self.failures.append(failure)

    def read(self, dataset: Any, indices: Iterable[int]) -> Iterator[Any]:
        """``dataset[i]`` for every index; a scan that cannot be read goes to :meth:`fail`."""
        for i in indices:
            try:
                sample = dataset[i]
            except SCAN_ERRORS as err:
                self.fail(err, f"{getattr(dataset, 'root', type(dataset).__name__)}: scan {i}")
                continue
            yield sample


def sample_source(sample: Any) -> str:
    """Where a sample comes from in messages: its scan file, else its scan id."""
    scan = getattr(sample, "scan", None)
    path = getattr(scan, "metadata", {}).get("path") if scan is not None else None
    return str(path or getattr(sample, "scan_id", "scan"))


def score(
    predictor: Predictor,
    samples: Iterable[Any],
    metrics: SegmentationMetrics,
    groups: Callable[[Any], str | Sequence[str]],
    *,
    loop: ScoreLoop | None = None,
    progress: str | None = None,
    total: int | None = None,
) -> Iterator[tuple[Any, Prediction]]:
    """Segment and score every labelled sample; yields ``(sample, prediction)`` in order.

    Args:
        predictor: segments one cloud (:class:`Predictor`).
        samples: :class:`sphnet.data.datasets.Sample`-like objects (``points``, ``labels``, ``scan``).
        metrics: receives point metrics (predicted vs ground-truth label of every point) and cell metrics
            (predicted vs target class of every cell) of each scan under ``groups(sample)``.
        groups: the metric group name(s) of a sample (e.g. its sensor).
        loop: counts of scored and skipped scans, points, summed stage timings and failures, updated as
            it runs; its ``fail_fast`` decides whether a bad scan stops the loop (see the module).
        progress: a progress report with this description (None: none; :class:`sphnet._progress.Progress`:
            a bar on a terminal, lines in a log); ``total`` its length.

    Items of ``samples`` may be :class:`ScanFailure` records (a loader's scans that could not be read).
    """
    loop = ScoreLoop() if loop is None else loop
    bar = None
    if progress is not None:
        from sphnet._progress import Progress

        bar = Progress(total=total, desc=progress)
    try:
        iterator = iter(samples)
        while True:
            t0 = time.perf_counter()
            try:
                sample = next(iterator)
            except StopIteration:
                return
            reading = time.perf_counter() - t0
            if bar is not None:
                bar.update(1)
            if isinstance(sample, ScanFailure):
                loop.add(sample)
                continue
            if sample.labels is None:
                loop.skipped += 1
                loop.unlabelled.append(sample_source(sample))
                continue
            try:
                prediction = predictor.predict(sample.points, sample.labels, intensity=sample.scan.intensity)
            except SCAN_ERRORS as err:
                loop.fail(err, sample_source(sample))
                continue
            prediction.timings.reading = reading
            metrics.update(
                groups(sample),
                point_pred=prediction.labels,
                point_target=sample.labels,
                cell_pred=prediction.cell_labels,
                cell_target=prediction.cell_target,
            )
            loop.scans += 1
            loop.points += len(sample.labels)
            loop.timings = loop.timings + prediction.timings
            yield sample, prediction
    finally:
        if bar is not None:
            bar.close()
