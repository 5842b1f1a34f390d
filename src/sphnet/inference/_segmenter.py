"""Segment point clouds with a trained checkpoint: points -> grid -> network -> labels per point.

Conventions: points `[N, 3]` float32 metres in the sensor frame (as read by :mod:`sphnet.data.formats`;
files far from their origin are refused or re-centred by :func:`sphnet.data.formats.core.to_sensor_frame`);
labels are the class ids of the checkpoint's taxonomy (:attr:`Segmenter.taxonomy`, a
:class:`sphnet.data.taxonomy.Taxonomy`; ``sphnet5``: 0 ignore, 1 vehicle, 2 person, 3 ground, 4 man-made,
5 vegetation) as uint8, one per input point in input order. Class 0 is never predicted: its logit is set to
-inf before the argmax, so every point gets one of the real classes (class 0 exists only as "no ground
truth"). Timings are wall-clock seconds, with CUDA synchronised before each clock read.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from sphnet._device import select_device
from sphnet._types import PathLike
from sphnet.checkpoint import (
    load_checkpoint,
    logit_offsets,
    model_from_checkpoint,
    taxonomy_from_checkpoint,
)
from sphnet.data.formats import Scan, read_scan
from sphnet.data.formats.core import to_sensor_frame
from sphnet.data.taxonomy import SPHNET5, Taxonomy
from sphnet.errors import CheckpointError, ConfigError
from sphnet.evaluation.score import InferenceTimings, Prediction
from sphnet.nn import PointQueries
from sphnet.projection import DECODERS, Projection

__all__ = ["ScanPrediction", "Segmenter", "file_row_labels", "kept_rows"]


@dataclass
class ScanPrediction:
    """One file segmented: the scan as read, the prediction on its points, and labels per file row.

    Attributes:
        scan: the scan as read (rows with non-finite coordinates or at the origin are dropped by the reader).
        prediction: the prediction on ``scan.points``.
        row_labels: `[points_read]` uint8, one label per row of the file in file order; rows the reader
            dropped get 0 (ignore).
    """

    scan: Scan
    prediction: Prediction
    row_labels: np.ndarray


def kept_rows(scan: Scan) -> np.ndarray | None:
    """`[len(scan)]` int64 file rows of the scan's points, or None when the reader dropped no row."""
    rows = scan.metadata.get("kept_rows")
    return None if rows is None else np.asarray(rows, dtype=np.int64)


def file_row_labels(scan: Scan, labels: np.ndarray) -> np.ndarray:
    """Labels `[points_read]` uint8 in file-row order from labels `[len(scan)]` of the kept points; 0 for
    rows the reader dropped (non-finite or at the origin)."""
    rows = kept_rows(scan)
    if rows is None:
        return np.asarray(labels, dtype=np.uint8)
    out = np.zeros(int(scan.metadata["points_read"]), dtype=np.uint8)
    out[rows] = labels
    return out


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class Segmenter:
    """A trained network with its input projection, ready to label point clouds.

    ``Segmenter.from_checkpoint(path_or_None)`` loads a sphnet checkpoint (None: the bundled model);
    ``segment(points)`` returns `[N]` uint8 labels; ``predict`` also returns the grid and stage timings;
    ``segment_file`` reads a scan file first.

    Args:
        model: network mapping `[batch, C_in, H, W]` -> logits `[batch, C, H, W]`.
        projection: the :class:`~sphnet.projection.Projection` the model was trained with.
        device: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"``, ``"cuda:N"``.
        decoder: how points get labels (:data:`sphnet.projection.DECODERS`): ``"head"`` (the learned point
            head; the default of models that have one), ``"knn"`` (the default of the others: each point its
            cell's class, refined by the kNN vote; the sphere re-labels the points that lost their cell,
            range images every point), ``"cell"`` or ``"bilinear"`` (range-gated interpolation).
        checkpoint: the loaded checkpoint dict (for ``config``, ``seen_sensors``, ``describe``), if any.
        source: where the weights came from (path), for messages.
        taxonomy: the classes the model predicts; None: the checkpoint's, else ``sphnet5``.
        logit_offsets: `[C]` added to the network's cell and point logits before any decoder reads them
            (fitted by ``sphnet calibrate``, :mod:`sphnet.evaluation.calibrate`, for the decoder its
            checkpoint entry names; a class prior shift, added whatever the decoder); None: none.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        projection: Projection,
        *,
        device: str | torch.device = "cpu",
        decoder: str | None = None,
        checkpoint: Mapping[str, Any] | None = None,
        source: str | None = None,
        taxonomy: Taxonomy | None = None,
        logit_offsets: torch.Tensor | Sequence[float] | None = None,
    ) -> None:
        self.point_head = bool(model.input_spec.point_head)
        decoder = ("head" if self.point_head else "knn") if decoder is None else decoder
        if decoder not in DECODERS:
            raise ConfigError(f"decoder: expected one of {', '.join(DECODERS)}, got {decoder!r}")
        if decoder == "head" and not self.point_head:
            raise ConfigError("decoder 'head': this model has no point head; use knn, cell or bilinear")
        self.device = select_device(device)
        self.model = model.to(self.device).eval()
        self.projection = projection
        self.decoder = decoder
        self.checkpoint = dict(checkpoint) if checkpoint is not None else {}
        self.source = source
        if taxonomy is None:
            taxonomy = taxonomy_from_checkpoint(self.checkpoint) if "taxonomy" in self.checkpoint else SPHNET5
        self.taxonomy = taxonomy
        self.logit_offsets = None
        if logit_offsets is not None:
            try:
                offsets = torch.as_tensor(logit_offsets, dtype=torch.float32)
            except (TypeError, ValueError, RuntimeError):
                offsets = torch.full((0,), math.nan)
            if offsets.shape != (taxonomy.num_classes,) or not bool(torch.isfinite(offsets).all()):
                raise ConfigError(
                    f"logit_offsets: expected {taxonomy.num_classes} finite numbers (one per class of "
                    f"'{taxonomy.name}', ignore included), got {list(offsets.shape)}"
                )
            self.logit_offsets = offsets.to(self.device)

    @classmethod
    def from_checkpoint(
        cls,
        path: PathLike | None = None,
        device: str | torch.device = "cpu",
        *,
        decoder: str | None = None,
        calibrated: bool = True,
    ) -> Segmenter:
        """Load a sphnet checkpoint (``None``: the bundled model; a name of
        :func:`sphnet.weights.available_weights`: that bundled model); ``calibrated``: with the checkpoint's
        logit offsets (:func:`sphnet.checkpoint.logit_offsets`) where it has them, False: without.

        Raises:
            CheckpointError: missing file, not a sphnet checkpoint, another format/version, a model that
                cannot be rebuilt from its weights, or a taxonomy that does not fit the model.
            ConfigError: an unusable device.
        """
        from sphnet.weights import resolve_weights

        path = resolve_weights(path)  # None: the bundled model; a bundled name, e.g. sphnet_small_sim
        dev = select_device(device)
        ckpt = load_checkpoint(path, map_location="cpu")
        model, projection = model_from_checkpoint(ckpt)  # checks the taxonomy and that the weights fit
        offsets = logit_offsets(ckpt) if calibrated else None
        return cls(
            model,
            projection,
            device=dev,
            decoder=decoder,
            checkpoint=ckpt,
            source=str(path),
            taxonomy=taxonomy_from_checkpoint(ckpt),
            logit_offsets=offsets,
        )

    # ------------------------------------------------------------------------------------------------
    @property
    def config(self) -> dict[str, Any]:
        """The resolved training config stored in the checkpoint ({} when none)."""
        cfg = self.checkpoint.get("config")
        return dict(cfg) if isinstance(cfg, Mapping) else {}

    @property
    def seen_sensors(self) -> tuple[str, ...]:
        """Sensors of the model's training data, as its checkpoint records them (() when unknown)."""
        return tuple(self.checkpoint.get("sensors") or ())

    def describe(self) -> str:
        """One line: model name, input geometry, taxonomy, logit offsets of the real classes (where it has
        them), source (a bundled model by its name)."""
        from sphnet.weights import available_weights, bundled_weights_path

        spec = self.checkpoint.get("model") or {}
        name = spec.get("name", type(self.model).__name__) if isinstance(spec, Mapping) else "model"
        source = self.source or "memory"
        stem = os.path.splitext(os.path.basename(source))[0]
        bundled = stem in available_weights() and os.path.isfile(source)
        if bundled and os.path.samefile(source, bundled_weights_path(stem)):
            source = f"the bundled model {stem}"  # reports then carry no path of this machine
        geometry = f"{self.projection.describe()}; taxonomy {self.taxonomy.name}"
        if self.logit_offsets is not None:
            geometry += "; logit offsets " + " ".join(f"{v:+.2f}" for v in self.logit_offsets.tolist()[1:])
        return f"{name} ({geometry}) from {source} on {self.device}"

    # ------------------------------------------------------------------------------------------------
    def segment(self, points: np.ndarray | torch.Tensor) -> np.ndarray:
        """Labels `[N]` uint8 (class ids of :attr:`taxonomy`) for points `[N, 3]` in the sensor frame, in
        input order.

        Raises:
            InputArrayError: points not `[N, 3]` real numbers, or an empty cloud.
        """
        return self.predict(points).labels

    def predict(
        self,
        points: np.ndarray | torch.Tensor,
        labels: np.ndarray | torch.Tensor | None = None,
        *,
        intensity: np.ndarray | torch.Tensor | None = None,
    ) -> Prediction:
        """Segment points `[N, 3]`; with ground-truth ``labels`` `[N]` the cell targets are filled too.

        ``intensity`` `[N]` feeds an intensity channel where the projection has one (the sphere's input is
        range and occupancy only).

        Stages: sampling = projection.encode(points) -> input `[C, H, W]`; network = model(input[None]) ->
        logits `[C, H, W]` (+ :attr:`logit_offsets`); back-projection = projection.decode(...) -> labels
        `[N]` and cells `[H, W]` (never class 0).
        """
        return self._predict(points, labels, intensity)[0]

    def predict_scores(
        self,
        points: np.ndarray | torch.Tensor,
        labels: np.ndarray | torch.Tensor,
        *,
        intensity: np.ndarray | torch.Tensor | None = None,
    ) -> tuple[Prediction, torch.Tensor, torch.Tensor]:
        """:meth:`predict` with ``labels``, and the scores its decoder's argmax reads with their targets:
        `[M, C]` float32 and `[M]` int64 on the CPU, :attr:`logit_offsets` included. Decoder ``head``: the
        point logits of the N points and their labels (0 beyond the maximum range); the other decoders:
        the cell logits of the H * W cells and their targets (0: empty or unlabelled)."""
        if labels is None:
            raise ConfigError("predict_scores: needs the points' labels")
        return self._predict(points, labels, intensity, scores=True)

    def _predict(
        self,
        points: np.ndarray | torch.Tensor,
        labels: np.ndarray | torch.Tensor | None,
        intensity: np.ndarray | torch.Tensor | None,
        *,
        scores: bool = False,
    ) -> tuple[Prediction, torch.Tensor, torch.Tensor]:
        t0 = time.perf_counter()
        encoded = self.projection.encode(
            _on_device(points, self.device), _on_device(labels, self.device), intensity=intensity
        )
        _sync(self.device)
        t1 = time.perf_counter()
        with torch.inference_mode():
            x = encoded.input[None].to(self.device)
            point_logits = None
            if self.decoder == "head":
                n = encoded.num_points
                queries = PointQueries(
                    encoded.point_uv, encoded.point_input, torch.zeros(n, dtype=torch.int64)
                )
                logits, point_logits = self.model(x, queries.to(self.device))
            else:
                logits = self.model(x)
            logits = logits[0]
            if logits.shape[0] != self.taxonomy.num_classes:
                raise CheckpointError(
                    f"{self.source or 'model'}: the network gives {logits.shape[0]} class channels, its "
                    f"taxonomy '{self.taxonomy.name}' has {self.taxonomy.num_classes} (ignore included)"
                )
            logits = logits.float()
            if self.logit_offsets is not None:
                logits = logits + self.logit_offsets[:, None, None]
                if point_logits is not None:
                    point_logits = point_logits.float() + self.logit_offsets
            _sync(self.device)
            t2 = time.perf_counter()
            decoded = self.projection.decode(encoded, logits, method=self.decoder, point_logits=point_logits)
            out = decoded.points.to("cpu", torch.uint8).numpy()
            cells = decoded.cells.to("cpu", torch.uint8).numpy()
            _sync(self.device)
        t3 = time.perf_counter()
        target = None if encoded.target is None else encoded.target.to("cpu", torch.int64).numpy()
        prediction = Prediction(
            labels=out,
            cell_labels=cells,
            occupancy=encoded.occupancy.to("cpu").numpy().astype(bool),
            cell_range=encoded.cell_range.to("cpu", torch.float32).numpy(),
            cell_target=target,
            beyond_range=int((~encoded.point_in_range).sum()) if encoded.point_in_range is not None else 0,
            timings=InferenceTimings(0.0, t1 - t0, t2 - t1, t3 - t2),
        )
        if not scores:
            return prediction, torch.empty(0), torch.empty(0)
        if point_logits is not None:
            score, target_of = point_logits, torch.as_tensor(labels).reshape(-1).to("cpu", torch.int64)
            if encoded.point_in_range is not None:  # never decoded: no measurement (module docstring)
                target_of = target_of.masked_fill(~encoded.point_in_range.cpu(), 0)
        else:
            score, target_of = logits.flatten(1).T, torch.from_numpy(target).reshape(-1)
        # clones made outside inference mode: tensors the caller may change in place
        return prediction, score.to("cpu", torch.float32).clone(), target_of.to("cpu", torch.int64).clone()

    def segment_file(
        self,
        path: PathLike,
        format: str | None = None,
        *,
        with_labels: bool = False,
        sensor_origin: Sequence[float] | None = None,
    ) -> ScanPrediction:
        """Read a scan file (any format of :func:`sphnet.data.formats.read_scan`) and segment it.

        Args:
            path: the scan file.
            format: the point format when the extension does not tell (one of ``formats.FORMATS``).
            with_labels: read the label file beside the scan too (raw ids, kept in ``scan.labels``).
            sensor_origin: the sensor's position X, Y, Z in the file's coordinates (a georeferenced scan);
                None: the file's origin (:func:`~sphnet.data.formats.core.to_sensor_frame`).

        Raises:
            InputFileError / UnknownFormatError: missing, unreadable or empty file, unknown format, a cloud
                far from its sensor (the message says how to give ``sensor_origin``).
        """
        t0 = time.perf_counter()
        scan = to_sensor_frame(read_scan(path, format, find_labels=with_labels), sensor_origin)
        return self.segment_scan(scan, reading=time.perf_counter() - t0)

    def segment_scan(self, scan: Scan, *, reading: float = 0.0) -> ScanPrediction:
        """Segment a scan already read and in its sensor's frame (a file's, a bag message's); ``reading``
        its reading seconds."""
        prediction = self.predict(scan.points, intensity=scan.intensity)
        prediction.timings.reading = reading
        row_labels = file_row_labels(scan, prediction.labels)
        return ScanPrediction(scan=scan, prediction=prediction, row_labels=row_labels)


def _on_device(values: object, device: torch.device) -> object:
    """Numeric numpy arrays and tensors on ``device`` (anything else is left for the projection to refuse)."""
    if device.type == "cpu" or values is None:
        return values
    if isinstance(values, np.ndarray) and values.dtype.kind in "fiu":
        return torch.from_numpy(np.ascontiguousarray(values)).to(device)
    if isinstance(values, torch.Tensor):
        return values.to(device)
    return values
