"""Checkpoints: one dict saved with ``torch.save`` and read back with ``torch.load(weights_only=True)``.

Layout (version 2)::

    {"format": "sphnet-checkpoint", "version": 2,
     "model": {"name": registry name, "kwargs": {...}},   # create_model(name, **kwargs) rebuilds it
     "state_dict": {...},                                  # without DDP "module." prefixes
     "projection": {"kind": "sphere" | "range_image" | ..., ...},  # projection.to_dict()
     "taxonomy": {"name": "sphnet5", "class_names": [C names, "ignore" first], "colors": [[r, g, b]] * C},
     "sensors": [sensor names of the training data, in order],
     "config": {...resolved training config...},
     "training": {"epoch", "step", "optimizer", "scheduler", "scaler", "rng", ...} | None,
     "metrics": {...last validation metrics...} | None,
     "calibration": {"offsets": [C floats], ...} | None}      # optional: class logit offsets fitted later

The taxonomy is the one the model predicts (:class:`sphnet.data.taxonomy.Taxonomy`; ``colors`` may be
missing in older files, which are all ``sphnet5``). ``calibration`` (absent in older files) holds the class
logit offsets that ``sphnet calibrate`` fitted (:mod:`sphnet.evaluation.calibrate`) and where they come
from; every sphnet command adds them to the model's logits (:func:`logit_offsets`). Version 1 (no
``sensors``; the trainer wrote them into ``config.data.train[i].sensors``) still loads:
:func:`load_checkpoint` fills ``sensors`` from that config. Only tensors, dicts, lists, str, int, float,
bool and None occur inside, so that loading never unpickles code. Files are written atomically
(temporary file + rename).
"""

from __future__ import annotations

import inspect
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sphnet._io import atomic_open
from sphnet.data.taxonomy import SPHNET5, Taxonomy, available_taxonomies, load_taxonomy
from sphnet.errors import CheckpointError, ConfigError, LabelMapError
from sphnet.projection import Projection, projection_from_dict

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "TAXONOMY",
    "check_taxonomy",
    "export_weights",
    "load_checkpoint",
    "load_weights",
    "logit_offsets",
    "model_from_checkpoint",
    "plain",
    "save_checkpoint",
    "taxonomy_from_checkpoint",
]

CHECKPOINT_FORMAT = "sphnet-checkpoint"
CHECKPOINT_VERSION = 2
_READABLE_VERSIONS = (1, 2)
TAXONOMY: dict[str, Any] = SPHNET5.to_dict()
"""The default taxonomy (``sphnet5``: the paper's five classes plus class 0, ignore), as stored."""

_KEYS = ("model", "state_dict", "projection", "taxonomy", "sensors", "config", "training", "metrics")
_OPTIONAL_KEYS = ("calibration",)  # written by newer versions; older files load without them


def plain(value: Any) -> Any:
    """``value`` with tuples as lists and numpy scalars/arrays as Python numbers/tensors (safe to load).

    Raises ConfigError for anything ``torch.load(weights_only=True)`` could not read back.
    """
    if isinstance(value, np.generic):  # before the Python types: numpy.float64 subclasses float
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, torch.Tensor):
        return value
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, Mapping):
        return {(k if isinstance(k, str | int) else str(k)): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise ConfigError(f"checkpoint: cannot store a value of type {type(value).__name__} ({value!r})")


def save_checkpoint(path: str | os.PathLike[str], **parts: Any) -> None:
    """Write a checkpoint atomically.

    Args:
        parts: ``model`` ({"name", "kwargs"}), ``state_dict`` (a model's; "module." prefixes are removed),
            ``projection`` (a projection or its ``to_dict()``), and optionally ``taxonomy`` (a
            :class:`~sphnet.data.taxonomy.Taxonomy` or its ``to_dict()``; default :data:`TAXONOMY`),
            ``sensors`` (names), ``config``, ``training``, ``metrics``, ``calibration`` (``{"offsets": [C
            floats], ...}``, :func:`logit_offsets`).
    """
    unknown = sorted(set(parts) - set(_KEYS) - set(_OPTIONAL_KEYS))
    if unknown:
        known = ", ".join(_KEYS + _OPTIONAL_KEYS)
        raise ConfigError(f"save_checkpoint: unknown parts {unknown} (known: {known})")
    for required in ("model", "state_dict", "projection"):
        if required not in parts:
            raise ConfigError(f"save_checkpoint: the part '{required}' is required")
    model = parts["model"]
    if not isinstance(model, Mapping) or not isinstance(model.get("name"), str):
        raise ConfigError(f"save_checkpoint: model must be {{'name': str, 'kwargs': dict}}, got {model!r}")
    projection = parts["projection"]
    if not isinstance(projection, Mapping):
        projection = projection.to_dict()
    state = {_strip_module(k): v for k, v in parts["state_dict"].items()}
    bad = _nonfinite(state)
    if bad:
        raise CheckpointError(f"{path}: not written: the weights are not finite ({bad})")
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model": {"name": model["name"], "kwargs": plain(dict(model.get("kwargs") or {}))},
        "state_dict": state,
        "projection": plain(dict(projection)),
        "taxonomy": plain(_taxonomy_part(parts.get("taxonomy"))),
        "sensors": [str(name) for name in parts.get("sensors") or ()],
        "config": plain(parts.get("config")),
        "training": plain(parts.get("training")),
        "metrics": plain(parts.get("metrics")),
        "calibration": plain(parts.get("calibration")),
    }
    buffer = io.BytesIO()
    torch.save(ckpt, buffer)
    with atomic_open(path, "wb") as fh:
        fh.write(buffer.getbuffer())


def _taxonomy_part(taxonomy: Taxonomy | Mapping[str, Any] | None) -> Mapping[str, Any]:
    if taxonomy is None:
        return TAXONOMY
    return taxonomy.to_dict() if isinstance(taxonomy, Taxonomy) else taxonomy


def _nonfinite(state: Mapping[str, Any]) -> str | None:
    """``"N values of NAME"`` for the first floating tensor of ``state`` with NaN or inf, else None."""
    for name, value in state.items():
        if isinstance(value, torch.Tensor) and value.is_floating_point():
            count = int((~torch.isfinite(value)).sum())
            if count:
                return f"{count} NaN or infinite values in {name}"
    return None


def _strip_module(key: str) -> str:
    return key[len("module.") :] if key.startswith("module.") else key


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True``; CheckpointError (naming the file) if it is not one."""
    p = Path(path)
    if p.is_dir():
        raise CheckpointError(f"{p}: is a folder, expected a checkpoint file (e.g. RUN/best.pt)")
    if not p.is_file():
        raise CheckpointError(f"{p}: checkpoint file not found")
    try:
        ckpt = torch.load(p, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises several types (UnpicklingError, RuntimeError, EOFError, ...)
        raise CheckpointError(f"{p}: not a readable sphnet checkpoint ({_load_failure(err)})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{p}: not a sphnet checkpoint (no format '{CHECKPOINT_FORMAT}')")
    if ckpt.get("version") not in _READABLE_VERSIONS:
        raise CheckpointError(
            f"{p}: checkpoint version {ckpt.get('version')!r} is not supported "
            f"(this sphnet reads versions {', '.join(map(str, _READABLE_VERSIONS))})"
        )
    if ckpt["version"] == 1:
        ckpt["sensors"] = list(_sensors_of_version_1(ckpt.get("config")))
    missing = [k for k in _KEYS if k not in ckpt]
    if missing:
        raise CheckpointError(f"{p}: checkpoint lacks the entries {missing}")
    bad = _nonfinite(ckpt["state_dict"]) if isinstance(ckpt["state_dict"], Mapping) else None
    if bad:
        raise CheckpointError(f"{p}: the weights are not finite ({bad}); the run that wrote it diverged")
    ckpt["path"] = str(p)
    return ckpt


def _load_failure(err: Exception) -> str:
    """What torch.load found, without torch's advice to load with ``weights_only=False`` (which would run
    the file's code): the first line of its message that does not give that advice."""
    advice = ("weights_only", "weights only load failed", "check the documentation", "please file an issue")
    for line in str(err).splitlines():
        line = line.replace("WeightsUnpickler error:", "").split(" Please ")[0].strip()
        if line and not any(a in line.lower() for a in advice):
            return line[:200] + ("; sphnet never unpickles code" if "global" in line.lower() else "")
    return f"{type(err).__name__}; sphnet never unpickles code"


def _sensors_of_version_1(config: Any) -> tuple[str, ...]:
    """Sensor names a version-1 trainer recorded in ``config.data.train[i].sensors``, without repeats."""
    train = config.get("data", {}).get("train", []) if isinstance(config, Mapping) else []
    names: list[str] = []
    for entry in train if isinstance(train, list) else []:
        sensors = entry.get("sensors") if isinstance(entry, Mapping) else None
        names.extend(str(s) for s in sensors or ())
    return tuple(dict.fromkeys(names))


def export_weights(
    source: str | os.PathLike[str] | Mapping[str, Any], target: str | os.PathLike[str]
) -> None:
    """Copy a checkpoint (a file, or one already loaded by :func:`load_checkpoint`) without its training
    state (optimiser, scheduler, RNG): what inference needs."""
    ckpt = source if isinstance(source, Mapping) else load_checkpoint(source)
    keys = [k for k in _KEYS + _OPTIONAL_KEYS if k != "training" and k in ckpt]
    save_checkpoint(target, **{k: ckpt[k] for k in keys})


def _where(ckpt: Mapping[str, Any]) -> str:
    return str(ckpt.get("path", "checkpoint"))


def taxonomy_from_checkpoint(ckpt: Mapping[str, Any]) -> Taxonomy:
    """The taxonomy a checkpoint's model predicts: the shipped one of that name (its class names must
    match), or one built from the stored names and colours (a user's taxonomy).

    Raises:
        CheckpointError: no usable taxonomy entry, or class names that contradict the shipped taxonomy of
            the same name.
    """
    stored = ckpt.get("taxonomy")
    if not isinstance(stored, Mapping) or not isinstance(stored.get("class_names"), list | tuple):
        raise CheckpointError(f"{_where(ckpt)}: the checkpoint names no taxonomy (name, class_names)")
    name = str(stored.get("name", "?"))
    got = [str(n) for n in stored["class_names"]]
    if name in available_taxonomies():
        shipped = load_taxonomy(name)
        if got != list(shipped.class_names):
            raise CheckpointError(
                f"{_where(ckpt)}: the model was trained for the taxonomy '{name}' with classes {got}, "
                f"but sphnet's '{name}' has {list(shipped.class_names)}"
            )
        return shipped
    try:
        return Taxonomy.from_dict(stored, source=_where(ckpt))
    except LabelMapError as err:
        raise CheckpointError(f"{_where(ckpt)}: unusable taxonomy '{name}' ({err})") from None


def logit_offsets(ckpt: Mapping[str, Any]) -> torch.Tensor | None:
    """The class logit offsets `[C]` float32 of a calibrated checkpoint (``calibration.offsets``, one per
    class of its taxonomy, ignore included), None for a checkpoint without ``calibration``.

    Raises:
        CheckpointError: a ``calibration`` entry without C finite offsets.
    """
    entry = ckpt.get("calibration")
    if entry is None:
        return None
    classes = taxonomy_from_checkpoint(ckpt).num_classes
    offsets = entry.get("offsets") if isinstance(entry, Mapping) else None
    numbers = isinstance(offsets, list | tuple) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in offsets
    )
    if not numbers or len(offsets) != classes or not all(np.isfinite(offsets)):
        raise CheckpointError(
            f"{_where(ckpt)}: field 'calibration.offsets': expected {classes} finite numbers (one per class "
            f"of the taxonomy, ignore included), got {offsets!r}"
        )
    return torch.tensor([float(v) for v in offsets], dtype=torch.float32)


def check_taxonomy(ckpt: Mapping[str, Any], class_names: Sequence[str] | None = None) -> Taxonomy:
    """The checkpoint's taxonomy (:func:`taxonomy_from_checkpoint`); with ``class_names``, a CheckpointError
    unless its class names equal them."""
    taxonomy = taxonomy_from_checkpoint(ckpt)
    if class_names is not None and list(taxonomy.class_names) != list(class_names):
        raise CheckpointError(
            f"{_where(ckpt)}: the model was trained for the taxonomy '{taxonomy.name}' with classes "
            f"{list(taxonomy.class_names)}, expected {list(class_names)}"
        )
    return taxonomy


def _output_classes(entry: Any, kwargs: Mapping[str, Any]) -> int | None:
    """Output channels a registry factory builds: ``num_classes`` of its kwargs, else its default."""
    if "num_classes" in kwargs:
        return int(kwargs["num_classes"])
    parameter = inspect.signature(entry.factory).parameters.get("num_classes")
    if parameter is None or not isinstance(parameter.default, int):
        return None
    return parameter.default


def model_from_checkpoint(
    ckpt: Mapping[str, Any],
    class_names: Sequence[str] | None = None,
    model_name: str | None = None,
) -> tuple[torch.nn.Module, Projection]:
    """Rebuild (model in eval mode, projection) from a loaded checkpoint; the model predicts the classes
    of :func:`taxonomy_from_checkpoint`.

    Raises CheckpointError when the taxonomy is unusable or differs from ``class_names`` (when given), when
    the model's output channels differ from the taxonomy's classes, when ``model_name`` is given and
    differs, or when the weights do not fit the model they name.
    """
    from sphnet.models import create_model, model_entry

    taxonomy = check_taxonomy(ckpt, class_names)
    spec = ckpt["model"]
    try:
        entry = model_entry(spec["name"])  # old names of renamed presets resolve to the current ones
        name = entry.name
        if model_name is not None and name != model_entry(model_name).name:
            raise CheckpointError(
                f"{_where(ckpt)}: holds a '{spec.get('name')}' model, expected '{model_name}'"
            )
        kwargs = dict(spec.get("kwargs") or {})
        outputs = _output_classes(entry, kwargs)
        if outputs is not None and outputs != taxonomy.num_classes:
            raise CheckpointError(
                f"{_where(ckpt)}: the model gives {outputs} class channels, its taxonomy "
                f"'{taxonomy.name}' has {taxonomy.num_classes} classes (ignore included)"
            )
        model = create_model(name, **kwargs)
        projection = projection_from_dict(ckpt["projection"])
        projection.check_input_spec(model.input_spec)
    except ConfigError as err:
        raise CheckpointError(f"{_where(ckpt)}: cannot rebuild the model ({err})") from None
    load_weights(model, ckpt["state_dict"], where=_where(ckpt))
    model.eval()
    return model, projection


def load_weights(
    model: torch.nn.Module, state_dict: Mapping[str, torch.Tensor], where: str = "checkpoint"
) -> None:
    """``model.load_state_dict(state_dict, strict=True)`` with a CheckpointError naming what does not fit."""
    own = model.state_dict()
    missing = [k for k in own if k not in state_dict]
    unexpected = [k for k in state_dict if k not in own]
    shapes = [k for k in own if k in state_dict and tuple(own[k].shape) != tuple(state_dict[k].shape)]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (e.g. {unexpected[0]})")
        if shapes:
            k = shapes[0]
            parts.append(
                f"{len(shapes)} of another shape (e.g. {k}: {list(state_dict[k].shape)} vs "
                f"{list(own[k].shape)})"
            )
        raise CheckpointError(f"{where}: the weights do not fit the model: " + "; ".join(parts))
    model.load_state_dict(dict(state_dict), strict=True)
