"""Export a trained checkpoint for inference outside sphnet: ONNX, TorchScript, a ``torch.export`` program, or
an inference-only checkpoint.

``export_model(checkpoint, out, format)``:

- ``"checkpoint"`` (the default of ``sphnet export``): the checkpoint without its training state
  (:func:`sphnet.checkpoint.export_weights`), loadable by every sphnet command.
- ``"onnx"``: an ONNX graph (``torch.onnx.export``, needs the extra ``onnx``), in real arithmetic
  (:func:`sphnet.nn.real_arithmetic`: the spherical transforms as matrix products, complex products as
  pairs of real ones), so that no complex tensor or FFT is left in the graph.
- ``"torchscript"``: ``torch.jit.trace`` of the same real-arithmetic network (``torch.jit.load`` reads it).
- ``"pt2"``: a ``torch.export`` program of the network as trained (complex transforms;
  ``torch.export.load(path).module()`` runs it).

The exported network takes the network input ``input`` `[1, C, H, W]` float32 and returns ``logits``
`[1, K, H, W]` (K classes, class 0 "ignore" included); a model with a point head
(``model.input_spec.point_head``, e.g. ``sphnet_hr128``) also takes the point queries ``uv`` `[M, 2]` and
``features`` `[M, C]` (M points, any number) and returns ``point_logits`` `[M, K]` as well. The projection
(points -> input, logits -> labels per point) stays in Python: ``OUT.json`` beside the export holds the
checkpoint's ``projection.to_dict()``, the model, the taxonomy (``Taxonomy.to_dict()``: name, class names
and colours, for any taxonomy the checkpoint was trained in) and the input and output names and shapes.
Feeding it (:mod:`sphnet.projection`)::

    meta = json.load(open("model.onnx.json"))
    projection = projection_from_dict(meta["projection"])
    encoded = projection.encode(points)                      # points [N, 3] float32, sensor frame
    feeds = {"input": encoded.input[None].numpy()}
    if meta["point_head"]:
        feeds |= {"uv": encoded.point_uv.numpy(), "features": encoded.point_input.numpy()}
    outputs = onnxruntime.InferenceSession("model.onnx").run(None, feeds)
    point_logits = torch.from_numpy(outputs[1]) if meta["point_head"] else None
    method = "head" if meta["point_head"] else "knn"
    labels = projection.decode(encoded, torch.from_numpy(outputs[0][0]), method=method,
                               point_logits=point_logits).points

which gives the labels of :class:`sphnet.inference.Segmenter` (its ``decoder`` chooses ``method``).

Every export but ``checkpoint`` is checked after it is written: the exported file is loaded again
(onnxruntime for ONNX, when installed) and run on an input made from a synthetic cloud, and its outputs are
compared with the PyTorch model's (:class:`ExportCheck`; ``OUT.json`` records the errors). An export whose
outputs differ by more than :data:`CHECK_TOLERANCE` of the largest PyTorch output is not written: a wrong
graph (an exporter or graph-optimiser bug) is off by the size of the logits themselves.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import math
import os
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from sphnet._io import atomic_open, check_output_file
from sphnet.checkpoint import (
    export_weights,
    load_checkpoint,
    logit_offsets,
    model_from_checkpoint,
    taxonomy_from_checkpoint,
)
from sphnet.errors import ConfigError, OptionalDependencyError, OutputError
from sphnet.nn import PointQueries, real_arithmetic
from sphnet.projection import Projection
from sphnet.weights import resolve_weights

__all__ = [
    "CHECK_TOLERANCE",
    "EXPORT_FORMATS",
    "METADATA_FORMAT",
    "ExportCheck",
    "ExportResult",
    "export_model",
    "export_network",
    "metadata_path",
]

#: The ``format=`` values of :func:`export_model` (``sphnet export --format``).
EXPORT_FORMATS = ("checkpoint", "onnx", "torchscript", "pt2")
#: ``format`` of the JSON written beside an export.
METADATA_FORMAT = "sphnet-export"
#: Largest max |exported - PyTorch| / max |PyTorch| per output that the check accepts. Measured exports
#: differ by under 1e-6 (float32 sums in another order, tests/export/test_export_formats.py asserts 1e-5).
CHECK_TOLERANCE = 1e-4

_CELL_INPUTS = ("input",)
_POINT_INPUTS = ("input", "uv", "features")
_CELL_OUTPUTS = ("logits",)
_POINT_OUTPUTS = ("logits", "point_logits")


@dataclass(frozen=True)
class ExportCheck:
    """How the exported file, loaded again, agrees with the PyTorch model on one input.

    Attributes:
        runtime: what ran the export (``onnxruntime``, ``torch.jit``, ``torch.export``).
        max_abs_error: per output name, max |exported - PyTorch|.
        max_rel_error: per output name, max |exported - PyTorch| / max |PyTorch|.
        points: M of the check (a different M from the traced one, so a fixed M would show).
    """

    runtime: str
    max_abs_error: dict[str, float]
    max_rel_error: dict[str, float]
    points: int | None


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_model` wrote.

    Attributes:
        path: the export. format: one of :data:`EXPORT_FORMATS`.
        metadata: the JSON beside it (None for ``checkpoint``).
        inputs, outputs: the exported graph's names (empty for ``checkpoint``).
        check: the comparison with PyTorch, or None (``checkpoint``, ``check=False``, or ONNX without
            onnxruntime).
    """

    path: Path
    format: str
    metadata: Path | None
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    check: ExportCheck | None


def metadata_path(out: str | os.PathLike[str]) -> Path:
    """The JSON written beside an export: ``OUT.json`` (``model.onnx`` -> ``model.onnx.json``)."""
    return Path(f"{os.fspath(out)}.json")


class _Cells(nn.Module):
    """input `[1, C, H, W]` -> logits `[1, K, H, W]` (+ the checkpoint's logit offsets `[K]`, if any)."""

    def __init__(self, model: nn.Module, offsets: torch.Tensor | None = None) -> None:
        super().__init__()
        self.model = model
        self.register_buffer("offsets", offsets, persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.model(x)
        return logits if self.offsets is None else logits + self.offsets[:, None, None]


class _CellsAndPoints(nn.Module):
    """input `[1, C, H, W]`, uv `[M, 2]`, features `[M, C]` -> logits `[1, K, H, W]`, point logits
    `[M, K]` (each + the checkpoint's logit offsets `[K]`, if any)."""

    def __init__(self, model: nn.Module, offsets: torch.Tensor | None = None) -> None:
        super().__init__()
        self.model = model
        self.register_buffer("offsets", offsets, persistent=False)

    def forward(
        self, x: torch.Tensor, uv: torch.Tensor, features: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        # every point belongs to image 0; zeros_like keeps M symbolic in the exported graph
        queries = PointQueries(uv, features, torch.zeros_like(uv[:, 0], dtype=torch.int64))
        logits, point_logits = self.model(x, queries)
        if self.offsets is None:
            return logits, point_logits
        return logits + self.offsets[:, None, None], point_logits + self.offsets


def _example_cloud(points: int = 4096, seed: int = 0) -> np.ndarray:
    """A synthetic sensor-frame cloud `[N, 3]`: a ring of beams from -25 to +5 degrees, 3-60 m away."""
    rng = np.random.default_rng(seed)
    azimuth = rng.uniform(-math.pi, math.pi, points)
    elevation = np.radians(rng.uniform(-25.0, 5.0, points))
    distance = rng.uniform(3.0, 60.0, points)
    return np.stack(
        [
            distance * np.cos(elevation) * np.cos(azimuth),
            distance * np.cos(elevation) * np.sin(azimuth),
            distance * np.sin(elevation),
        ],
        axis=1,
    ).astype(np.float32)


def _example_inputs(projection: Projection, point_head: bool, points: int) -> tuple[torch.Tensor, ...]:
    encoded = projection.encode(_example_cloud(points))
    x = encoded.input[None].float().contiguous()
    if not point_head:
        return (x,)
    return x, encoded.point_uv.float().contiguous(), encoded.point_input.float().contiguous()


@contextlib.contextmanager
def _quiet_exporters() -> Iterator[None]:
    """Hide the exporters' warnings and log lines (tracer warnings on shape checks, no torchvision)."""
    loggers = [logging.getLogger(name) for name in ("torch.onnx", "torch.export", "torch._export")]
    levels = [lg.level for lg in loggers]
    try:
        for lg in loggers:
            lg.setLevel(logging.ERROR)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def _dynamic_points(point_head: bool) -> dict[str, Any] | None:
    if not point_head:
        return None
    points = torch.export.Dim("points")
    return {"x": None, "uv": {0: points}, "features": {0: points}}


def _onnx_bytes(wrapper: nn.Module, args: tuple[torch.Tensor, ...], point_head: bool, what: str) -> bytes:
    for package in ("onnx", "onnxscript"):
        try:
            __import__(package)
        except ImportError as err:
            raise OptionalDependencyError(package, "onnx", what) from err
    with real_arithmetic():
        wrapper(*args)  # builds the transform tables outside the tracer (the caches keep real tensors)
        program = torch.onnx.export(
            wrapper,
            args,
            dynamo=True,
            input_names=list(_POINT_INPUTS if point_head else _CELL_INPUTS),
            output_names=list(_POINT_OUTPUTS if point_head else _CELL_OUTPUTS),
            dynamic_shapes=_dynamic_points(point_head),
            optimize=True,
            verbose=False,
        )
    return program.model_proto.SerializeToString()


def _torchscript_bytes(wrapper: nn.Module, args: tuple[torch.Tensor, ...]) -> bytes:
    with real_arithmetic():
        wrapper(*args)
        traced = torch.jit.trace(wrapper, args, check_trace=False)
    buffer = io.BytesIO()
    torch.jit.save(traced, buffer)
    return buffer.getvalue()


@contextlib.contextmanager
def _frozen(module: nn.Module) -> Iterator[None]:
    """``module``'s parameters without ``requires_grad`` while the block runs (restored after it)."""
    trainable = [p for p in module.parameters() if p.requires_grad]
    try:
        for p in trainable:
            p.requires_grad_(False)
        yield
    finally:
        for p in trainable:
            p.requires_grad_(True)


def _pt2_bytes(wrapper: nn.Module, args: tuple[torch.Tensor, ...], point_head: bool) -> bytes:
    """The saved ``torch.export`` program of ``wrapper``, an inference program: its parameters do not require
    grad. (The transforms write into preallocated buffers, ``bmm(..., out=)``, which autograd refuses once a
    parameter requires grad: a program exported from trainable parameters fails when called, as
    ``torch.export.load(OUT).module()(...)`` is, outside ``torch.no_grad()``.)"""
    wrapper(*args)
    buffer = io.BytesIO()
    with _frozen(wrapper):  # the program holds the wrapper's own parameters: save it before they thaw
        program = torch.export.export(wrapper, args, dynamic_shapes=_dynamic_points(point_head))
        torch.export.save(program, buffer)
    return buffer.getvalue()


def _run_export(
    data: bytes, format: str, args: tuple[torch.Tensor, ...]
) -> tuple[str, list[np.ndarray]] | None:
    """Load the exported bytes again and run them on ``args``; None for ONNX without onnxruntime."""
    if format == "onnx":
        try:
            import onnxruntime
        except ImportError:
            return None
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        session = onnxruntime.InferenceSession(data, options, providers=["CPUExecutionProvider"])
        names = [i.name for i in session.get_inputs()]
        return "onnxruntime", list(
            session.run(None, dict(zip(names, (a.numpy() for a in args), strict=True)))
        )
    if format == "torchscript":
        module, runtime = torch.jit.load(io.BytesIO(data)), "torch.jit"
    else:
        module, runtime = torch.export.load(io.BytesIO(data)).module(), "torch.export"
    outputs = module(*args)
    outputs = outputs if isinstance(outputs, tuple | list) else (outputs,)
    return runtime, [o.detach().numpy() for o in outputs]


def _compare(
    runtime: str,
    got: list[np.ndarray],
    expected: tuple[torch.Tensor, ...],
    names: tuple[str, ...],
    points: int | None,
) -> ExportCheck:
    abs_err, rel_err = {}, {}
    for name, a, b in zip(names, got, expected, strict=True):
        ref = b.detach().numpy().astype(np.float64)
        if a.shape != ref.shape:
            raise RuntimeError(
                f"export check: output '{name}' has shape {a.shape}, PyTorch gives {ref.shape}"
            )
        err = float(np.abs(a.astype(np.float64) - ref).max()) if ref.size else 0.0
        abs_err[name] = err
        rel_err[name] = err / max(float(np.abs(ref).max()) if ref.size else 0.0, 1e-30)
    return ExportCheck(runtime, abs_err, rel_err, points)


def export_network(
    model: nn.Module,
    projection: Projection,
    format: str,
    *,
    check: bool = True,
    what: str = "the model",
    logit_offsets: torch.Tensor | None = None,
) -> tuple[bytes, ExportCheck | None]:
    """The exported bytes of ``model`` (``format`` onnx, torchscript or pt2) and their check against PyTorch.

    ``what`` names the model in errors. The model is put in eval mode; its input comes from ``projection``.
    ``logit_offsets`` `[K]` (a calibrated checkpoint's, :func:`sphnet.checkpoint.logit_offsets`) are added
    to the exported logits.

    Raises:
        ConfigError: an unknown format. OptionalDependencyError: ONNX without onnx/onnxscript.
        RuntimeError: the check found outputs off by more than :data:`CHECK_TOLERANCE`.
    """
    if format not in EXPORT_FORMATS or format == "checkpoint":
        raise ConfigError(f"export format: expected one of onnx, torchscript, pt2, got {format!r}")
    model = model.float().eval()
    point_head = bool(model.input_spec.point_head)
    wrapper = (_CellsAndPoints if point_head else _Cells)(model, logit_offsets).eval()
    args = _example_inputs(projection, point_head, 4096)
    with torch.no_grad(), _quiet_exporters():
        if format == "onnx":
            data = _onnx_bytes(wrapper, args, point_head, f"exporting {what} to ONNX")
        elif format == "torchscript":
            data = _torchscript_bytes(wrapper, args)
        else:
            data = _pt2_bytes(wrapper, args, point_head)
        if not check:
            return data, None
        # another cloud, with another number of points than the traced one
        probe = _example_inputs(projection, point_head, 3000)
        expected = wrapper(*probe)
        expected = expected if isinstance(expected, tuple) else (expected,)
    with _quiet_exporters():  # the export runs as a user runs it: grad mode on
        ran = _run_export(data, format, probe)
    if ran is None:
        return data, None
    names = _POINT_OUTPUTS if point_head else _CELL_OUTPUTS
    result = _compare(*ran, expected, names, int(probe[1].shape[0]) if point_head else None)
    bad = {k: v for k, v in result.max_rel_error.items() if not v <= CHECK_TOLERANCE}
    if bad:
        raise RuntimeError(
            f"export check: the {format} export of {what} run by {result.runtime} differs from PyTorch by "
            + ", ".join(f"{k} {v:.2g}" for k, v in bad.items())
            + f" of the largest output (accepted: {CHECK_TOLERANCE:g}); nothing was written. This is a bug "
            "of the exporter or of sphnet's real-arithmetic path: please report it; another --format may work"
        )
    return data, result


def _plain(value: Any) -> Any:
    """Checkpoint values as JSON (tensors become lists)."""
    if isinstance(value, torch.Tensor):
        return value.tolist()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def refuse_the_source(source: str | os.PathLike[str], path: Path | None) -> None:
    """Refuse to write ``path`` when it is the checkpoint file being read (export, calibrate): it would be
    overwritten."""
    if path is not None and path.exists() and os.path.exists(source) and os.path.samefile(source, path):
        raise OutputError(path, "is the checkpoint being read; choose another output file")


def export_model(
    checkpoint: str | os.PathLike[str],
    out: str | os.PathLike[str],
    format: str = "checkpoint",
    *,
    check: bool = True,
) -> ExportResult:
    """Export ``checkpoint`` (a path or a bundled model's name) to ``out`` in ``format`` (module docstring).

    Args:
        checkpoint: a sphnet checkpoint (``runs/NAME/best.pt``) or a name of
            :func:`sphnet.weights.available_weights`.
        out: the file to write; ``out.json`` beside it for every format but ``checkpoint``.
        format: one of :data:`EXPORT_FORMATS`.
        check: run the written export again and compare it with PyTorch (:class:`ExportCheck`).

    Raises:
        ConfigError: an unknown format. CheckpointError: not a checkpoint, or one whose model cannot be
        rebuilt (in every format). OutputError: ``out`` cannot be written, or it (or ``out.json``) is the
        checkpoint file itself. OptionalDependencyError: ONNX without the extra.
    """
    if format not in EXPORT_FORMATS:
        raise ConfigError(f"export format: expected one of {', '.join(EXPORT_FORMATS)}, got {format!r}")
    target = check_output_file(out)
    source = resolve_weights(checkpoint)
    meta_path = None if format == "checkpoint" else check_output_file(metadata_path(target))
    for path in (target, meta_path):
        refuse_the_source(source, path)
    ckpt = load_checkpoint(source, map_location="cpu")
    model, projection = model_from_checkpoint(ckpt)  # every format: a model that cannot be rebuilt is refused
    if meta_path is None:
        export_weights(ckpt, target)
        return ExportResult(target, format, None, (), (), None)
    offsets = logit_offsets(ckpt)
    data, result = export_network(
        model, projection, format, check=check, what=str(checkpoint), logit_offsets=offsets
    )
    point_head = bool(model.input_spec.point_head)
    inputs = _POINT_INPUTS if point_head else _CELL_INPUTS
    outputs = _POINT_OUTPUTS if point_head else _CELL_OUTPUTS
    example = _example_inputs(projection, point_head, 16)
    with torch.no_grad():
        produced = (_CellsAndPoints if point_head else _Cells)(model, offsets)(*example)
    produced = produced if isinstance(produced, tuple) else (produced,)
    meta = {
        "format": METADATA_FORMAT,
        "version": 1,
        "export_format": format,
        "file": target.name,
        "source": str(checkpoint),
        "model": _plain(ckpt.get("model")),
        "point_head": point_head,
        "inputs": _describe(example, inputs),
        "outputs": _describe(produced, outputs),
        "projection": projection.to_dict(),
        "taxonomy": taxonomy_from_checkpoint(ckpt).to_dict(),  # name, class names, colours [K, 3]
        "logit_offsets": None if offsets is None else offsets.tolist(),  # already in the outputs
        "check": None if result is None else asdict(result),
    }
    with atomic_open(target, "wb") as fh:
        fh.write(data)
    with atomic_open(meta_path, "w") as fh:
        json.dump(meta, fh, indent=2)
        fh.write("\n")
    return ExportResult(target, format, meta_path, inputs, outputs, result)


def _describe(tensors: tuple[torch.Tensor, ...], names: tuple[str, ...]) -> list[dict[str, Any]]:
    """Name, shape (the point axis as "M") and dtype of each graph input or output."""
    # the point tensors (uv, features, point logits) follow the image tensor, their first axis is M
    return [
        {"name": n, "shape": list(t.shape) if i == 0 else ["M", *t.shape[1:]], "dtype": "float32"}
        for i, (n, t) in enumerate(zip(names, tensors, strict=True))
    ]
