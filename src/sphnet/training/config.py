"""Training configuration: a tree of dataclasses, read from YAML, overridden by ``key.sub=value`` strings.

``load_config(path, overrides)`` reads a YAML mapping, applies every ``--set key.sub=value`` override
(list entries by index: ``data.train.0.root=/data/kitti``), and checks every key and value against the
dataclass fields below. An unknown key raises :class:`sphnet.errors.ConfigError` naming the key and the
closest valid one; a value of the wrong type names the key, the expected type and the value given.
``config_to_dict`` gives plain types (saved as ``config.yaml`` in the run folder and in checkpoints).

Units: ranges in metres, angles in degrees, learning rates per optimiser step.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from sphnet._io import yaml_problem
from sphnet.errors import ConfigError, InputFileError

__all__ = [
    "AugmentationConfig",
    "DataConfig",
    "DatasetConfig",
    "LossConfig",
    "ModelConfig",
    "OptimizerConfig",
    "ProjectionConfig",
    "TrainConfig",
    "ValidationConfig",
    "apply_overrides",
    "config_from_dict",
    "config_to_dict",
    "dataset_config",
    "dataset_label",
    "dataset_options",
    "load_config",
    "save_config",
]


@dataclass
class ModelConfig:
    """Which registered model to build: ``create_model(name, **kwargs)``."""

    name: str = "sphnet_small"  # a name of sphnet.models.list_models()
    kwargs: dict[str, Any] = field(
        default_factory=dict
    )  # preset overrides (num_classes is set from the taxonomy: 6 for sphnet5, 20 for semantickitti19)
    # weights to start from (a fine-tune): a checkpoint's path or a bundled model's name; tensors the
    # checkpoint lacks (layers the kwargs add) keep their initialisation, all others must fit; its range
    # normalisation is used unless projection.range_mean / range_std are set. null: a fresh initialisation
    init: str | None = None


@dataclass
class ProjectionConfig:
    """How clouds become network inputs (sphere for SphNet, range image for the baselines)."""

    kind: Literal["auto", "sphere", "range_image"] = "auto"  # auto: sphere for SphNet, range_image otherwise
    # sphere
    bandwidth: int | None = None  # None: the model's input bandwidth
    range_mean: float | None = None  # metres; None: measured on the training scans at start-up
    range_std: float | None = None  # metres; None: measured on the training scans at start-up
    max_label_range: float | None = 50.0  # cells whose closest point is farther get label 0 (ignore)
    max_range: float = 300.0  # points farther than this (metres) are no measurements: they win no cell
    # range image
    height: int = 64  # rows
    width: int = 2048  # columns
    fov_up_deg: float | None = None  # upper edge of the vertical field of view, degrees; None: see below
    fov_down_deg: float | None = None  # lower edge; None: the largest field of view of the training sensors
    # (their shipped profiles), or +3 / -25 deg when no training sensor has a profile
    # range image: a subset of range, x, y, z, intensity; sphere: [range] (range and occupancy) or
    # [range, spread] (and the cells' depth spread, sphnet.projection.spherical)
    channels: list[str] = field(default_factory=lambda: ["range"])


@dataclass
class DatasetConfig:
    """One dataset root opened with ``sphnet.data.datasets.open_dataset(name, root, split, ...)``."""

    name: str = "simulated"  # adapter name (semantickitti, nuscenes, simulated, ...)
    root: str = ""  # dataset root folder
    split: str | None = None  # adapter split (train, val, all, ...); None: the adapter's default
    sequences: list[str] | None = None  # SemanticKITTI-layout sequences instead of a split ("all" or ids)
    # label map name or YAML path, into the run's taxonomy; None: the dataset's shipped map into it
    label_map: str | None = None
    label: str | None = None  # name in logs and metrics; None: NAME or NAME/SPLIT


@dataclass
class DataConfig:
    """Training and validation data."""

    train: list[DatasetConfig] = field(default_factory=list)  # all are mixed under the run's taxonomy
    val: list[DatasetConfig] = field(default_factory=list)  # validated one by one each epoch
    scans_per_epoch: int | None = 4000  # random scans per training dataset per epoch (paper: 4000); None: all
    val_scans: int | None = None  # scans per validation dataset (the first ones); None: all
    workers: int = 0  # DataLoader worker processes (0: load in the main process)
    cache_dir: str | None = None  # on-disk cache of projected inputs (off under random augmentation)
    point_samples: int = 8192  # labelled points per scan for the loss of a point head (models that have one)


@dataclass
class OptimizerConfig:
    """The optimiser and its schedule (defaults: the paper's recipe)."""

    name: Literal["sgd", "adamw"] = "sgd"
    lr: float = 5e-3  # learning rate at epoch 0
    momentum: float = 0.9  # SGD momentum
    nesterov: bool = True  # SGD Nesterov momentum
    weight_decay: float = 1e-4  # L2 (SGD) or decoupled (AdamW) weight decay
    betas: list[float] = field(default_factory=lambda: [0.9, 0.999])  # AdamW
    schedule: Literal["cosine", "constant"] = "cosine"  # cosine: lr_e = lr (1 + cos(pi e / epochs)) / 2
    min_lr: float = 0.0  # floor of the cosine schedule


@dataclass
class AugmentationConfig:
    """Random transforms of each training cloud before projection (:mod:`sphnet.training.augment`).

    Each transform below runs with its probability per scan (0, the default: never); its parameters are
    drawn per scan, uniformly from ``[low, high]`` ranges or from lists. The geometry of each is that of
    :mod:`sphnet.data.transforms`.
    """

    rotation: Literal["none", "z", "so3"] = "none"  # none (paper), yaw only, or uniform on SO(3)
    # a sensor that sees part of the circle: keep crop_sectors azimuth sectors, centres uniform
    crop_probability: float = 0.0
    crop_sectors: int = 1
    crop_half_width_deg: list[float] = field(default_factory=lambda: [30.0, 180.0])
    # a mast: remove occlusion_wedges thin vertical azimuth wedges, centres uniform
    occlusion_probability: float = 0.0
    occlusion_wedges: int = 1
    occlusion_half_width_deg: list[float] = field(default_factory=lambda: [1.0, 5.0])
    # the ego vehicle / a roof rack: remove points nearer than ego_range_m and below ego_elevation_deg
    ego_probability: float = 0.0
    ego_range_m: list[float] = field(default_factory=lambda: [2.0, 5.0])
    ego_elevation_deg: list[float] = field(default_factory=lambda: [-30.0, -10.0])
    # fewer beams: keep every k-th estimated beam (k from the list, offset uniform in 0..k-1)
    beam_subsample_probability: float = 0.0
    beam_subsample_steps: list[int] = field(default_factory=lambda: [2, 4])
    # dead lasers: remove this fraction of the estimated beams
    beam_dropout_probability: float = 0.0
    beam_dropout_fraction: list[float] = field(default_factory=lambda: [0.1, 0.5])
    # random point dropout: remove this fraction of the points
    point_dropout_probability: float = 0.0
    point_dropout_fraction: list[float] = field(default_factory=lambda: [0.1, 0.5])
    # Gaussian range noise along each ray, sigma in metres
    range_noise_probability: float = 0.0
    range_noise_sigma_m: list[float] = field(default_factory=lambda: [0.0, 0.1])
    # fog: extinction alpha in 1/m (visibility ln(20) / alpha: 600 m at 0.005, 50 m at 0.06), back-scatter
    fog_probability: float = 0.0
    fog_extinction_per_m: list[float] = field(default_factory=lambda: [0.005, 0.06])
    # snow: fraction of returns replaced by a flake's echo within 15 m
    snow_probability: float = 0.0
    snow_rate: list[float] = field(default_factory=lambda: [0.005, 0.05])
    # crosstalk: fraction of returns moved to a random range along their ray
    crosstalk_probability: float = 0.0
    crosstalk_fraction: list[float] = field(default_factory=lambda: [0.002, 0.02])

    def validate(self) -> None:
        """Probabilities in [0, 1], ranges [low <= high] inside their bounds; raises ConfigError."""
        bounds = {
            "crop_half_width_deg": (0.0, 180.0),
            "occlusion_half_width_deg": (0.0, 180.0),
            "ego_range_m": (0.0, float("inf")),
            "ego_elevation_deg": (-90.0, 90.0),
            "beam_dropout_fraction": (0.0, 1.0),
            "point_dropout_fraction": (0.0, 1.0),
            "range_noise_sigma_m": (0.0, float("inf")),
            "fog_extinction_per_m": (0.0, float("inf")),
            "snow_rate": (0.0, 1.0),
            "crosstalk_fraction": (0.0, 1.0),
        }
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            key = f"augmentation.{f.name}"
            if f.name.endswith("_probability") and not 0.0 <= value <= 1.0:
                raise ConfigError(f"config key '{key}': expected a probability in [0, 1], got {value}")
            if f.name in bounds:
                low, high = bounds[f.name]
                if len(value) != 2 or not low <= value[0] <= value[1] <= high:
                    raise ConfigError(
                        f"config key '{key}': expected [low, high] with {low:g} <= low <= high <= {high:g}, "
                        f"got {value}"
                    )
        for key, count in (("crop_sectors", self.crop_sectors), ("occlusion_wedges", self.occlusion_wedges)):
            if count < 1:
                raise ConfigError(f"config key 'augmentation.{key}': expected an integer >= 1, got {count}")
        if not self.beam_subsample_steps or min(self.beam_subsample_steps) < 1:
            raise ConfigError(
                "config key 'augmentation.beam_subsample_steps': expected a list of integers >= 1, "
                f"got {self.beam_subsample_steps}"
            )


@dataclass
class LossConfig:
    """Class-weighted cross-entropy plus Lovasz-softmax on the grid cells."""

    class_weights: Literal["inverse", "inverse_sqrt", "log", "none"] = "inverse"  # from labelled-cell counts
    lovasz_weight: float = 1.0  # total = CE + lovasz_weight * Lovasz
    focal_gamma: float = 0.0  # > 0: the CE weighs each cell by (1 - p)^gamma, p its class's probability
    point_weight: float = 1.0  # a point head's loss (the same CE + Lovasz on its points) counts this much
    # raw classes (names in the training label maps, e.g. [trunk, pole]) whose cells the CE weighs by their
    # own labelled-cell frequency, as if they were classes of their own; they still score as their class
    own_weight_classes: list[str] = field(default_factory=list)


@dataclass
class ValidationConfig:
    """Validation after every epoch."""

    # how points get labels (sphnet.projection.DECODERS); None: the point head where there is one, else cell
    decoder: Literal["cell", "knn", "bilinear", "head"] | None = None
    every: int = 1  # validate every this many epochs (and after the last)


@dataclass
class TrainConfig:
    """Everything a training run needs; the resolved copy is saved with the run."""

    # the classes the model learns: sphnet5 (the paper's five), semantickitti19, nuscenes16 (see
    # sphnet.data.taxonomy.available_taxonomies) or the path of a taxonomy YAML; every dataset's labels are
    # mapped into it (data.*.label_map)
    taxonomy: str = "sphnet5"
    model: ModelConfig = field(default_factory=ModelConfig)
    projection: ProjectionConfig = field(default_factory=ProjectionConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    augmentation: AugmentationConfig = field(default_factory=AugmentationConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    epochs: int = 50  # the paper: 50
    batch_size: int = 6  # scans per optimiser step and process, before accumulation (paper: 5-6)
    grad_accumulation: int = 1  # micro-batches per optimiser step
    amp: bool = True  # mixed precision on CUDA for range-image models (SphNet: float32; CPU: off)
    seed: int = 0  # seeds model init, epoch subsets, augmentation and dropout
    out_dir: str = "runs/sphnet"  # run folder: config.yaml, last.pt, best.pt, log.csv
    device: str = "auto"  # auto (cuda if available), cpu, cuda, cuda:N
    threads: int | None = None  # torch CPU threads of this process (None: torch's default)
    tensorboard: bool = False  # also log to OUT_DIR/tensorboard (needs the tensorboard package)
    log_every: int = 10  # optimiser steps between log rows
    progress: bool = True  # progress on stderr: bars on a terminal, lines in a log (rank 0 only)
    # optimiser steps with a non-finite loss or gradient that are skipped (not applied) before the run
    # stops with an error naming the epoch and step; 0: the first one stops it
    skip_nonfinite_steps: int = 0

    def validate(self) -> None:
        """Range checks that typing cannot express; raises ConfigError."""
        _check_finite(self, "")
        positive = {
            "epochs": self.epochs,
            "batch_size": self.batch_size,
            "grad_accumulation": self.grad_accumulation,
            "log_every": self.log_every,
            "validation.every": self.validation.every,
        }
        for key, value in positive.items():
            if value < 1:
                raise ConfigError(f"config key '{key}': expected an integer >= 1, got {value}")
        for key, value in (
            ("data.scans_per_epoch", self.data.scans_per_epoch),
            ("data.val_scans", self.data.val_scans),
        ):
            if value is not None and value < 1:
                raise ConfigError(f"config key '{key}': expected an integer >= 1 or null, got {value}")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"config key 'threads': expected an integer >= 1 or null, got {self.threads}")
        if self.data.workers < 0:
            raise ConfigError(f"config key 'data.workers': expected an integer >= 0, got {self.data.workers}")
        if self.optimizer.lr <= 0:
            raise ConfigError(
                f"config key 'optimizer.lr': expected a positive number, got {self.optimizer.lr}"
            )
        if self.data.point_samples < 1:
            raise ConfigError(
                f"config key 'data.point_samples': expected an integer >= 1, got {self.data.point_samples}"
            )
        for key in ("point_weight", "lovasz_weight", "focal_gamma"):
            if getattr(self.loss, key) < 0:
                raise ConfigError(
                    f"config key 'loss.{key}': expected a number >= 0, got {getattr(self.loss, key)}"
                )
        names = self.loss.own_weight_classes
        for name in names:
            if not name.strip() or names.count(name) > 1:
                raise ConfigError(
                    "config key 'loss.own_weight_classes': expected distinct raw class names of the training "
                    f"label maps (e.g. [trunk, pole]), got {names}"
                )
        if names and self.loss.class_weights == "none":
            raise ConfigError(
                "config key 'loss.own_weight_classes': weighs raw classes by their own frequency, which "
                "needs loss.class_weights other than none"
            )
        self._validate_optimizer()
        if self.skip_nonfinite_steps < 0:
            raise ConfigError(
                "config key 'skip_nonfinite_steps': expected an integer >= 0, "
                f"got {self.skip_nonfinite_steps}"
            )
        if self.seed < 0:
            raise ConfigError(f"config key 'seed': expected an integer >= 0, got {self.seed}")
        if not self.out_dir.strip():  # Path("") is the current folder: a run would land among its files
            raise ConfigError(f"config key 'out_dir': expected the run folder (a path), got {self.out_dir!r}")
        self.augmentation.validate()
        if not self.data.train:
            raise ConfigError("config key 'data.train': expected at least one dataset (name, root)")
        labels = [dataset_label(ds) for ds in self.data.val]
        for label in labels:
            if labels.count(label) > 1:
                raise ConfigError(
                    f"config key 'data.val': two validation datasets are both named '{label}'; give them "
                    "distinct 'label' values"
                )
        for group in ("train", "val"):
            for i, ds in enumerate(getattr(self.data, group)):
                if not ds.root:
                    raise ConfigError(f"config key 'data.{group}.{i}.root': expected the dataset root folder")

    def _validate_optimizer(self) -> None:
        """The optimiser's ranges (what torch would refuse with a traceback, and a schedule floor above the
        start); raises ConfigError."""
        o = self.optimizer
        if len(o.betas) != 2 or not all(0.0 <= b < 1.0 for b in o.betas):
            raise ConfigError(f"config key 'optimizer.betas': expected two numbers in [0, 1), got {o.betas}")
        for key, value in (("weight_decay", o.weight_decay), ("momentum", o.momentum)):
            if value < 0:
                raise ConfigError(f"config key 'optimizer.{key}': expected a number >= 0, got {value}")
        if o.name == "sgd" and o.nesterov and o.momentum == 0:
            raise ConfigError(
                "config key 'optimizer.momentum': Nesterov momentum (optimizer.nesterov: true) needs a "
                "momentum > 0, got 0; set optimizer.nesterov=false for plain SGD"
            )
        if not 0 <= o.min_lr <= o.lr:
            raise ConfigError(
                f"config key 'optimizer.min_lr': expected a number in [0, optimizer.lr = {o.lr:g}] (the "
                f"floor of the cosine schedule), got {o.min_lr:g}"
            )


def _check_finite(value: Any, key: str) -> None:
    """ConfigError for the first NaN or infinite number anywhere in the config (YAML reads .nan, .inf)."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            _check_finite(getattr(value, f.name), f"{key}.{f.name}" if key else f.name)
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            _check_finite(item, f"{key}.{i}")
    elif isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"config key '{key}': expected a finite number, got {value}")


def dataset_label(ds: DatasetConfig) -> str:
    """Name of a dataset in logs and metrics: ``label``, else NAME, NAME/SPLIT or NAME/SEQ+SEQ."""
    if ds.label:
        return ds.label
    if ds.sequences:
        return f"{ds.name}/{'+'.join(ds.sequences)}"
    return ds.name if ds.split is None else f"{ds.name}/{ds.split}"


# --- (de)serialisation ------------------------------------------------------------------------------


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " | ".join("null" if a is type(None) else _type_name(a) for a in typing.get_args(tp))
    if origin is list:
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    if origin is dict:
        return "mapping"
    if dataclasses.is_dataclass(tp):
        return "mapping"
    return getattr(tp, "__name__", str(tp))


_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}


def _coerce(value: Any, tp: Any, key: str, from_string: bool) -> Any:
    """``value`` as type ``tp`` (a string from ``--set`` is parsed by the type); ConfigError otherwise."""

    def bad() -> ConfigError:
        return ConfigError(f"config key '{key}': expected {_type_name(tp)}, got {value!r}")

    origin = typing.get_origin(tp)
    if tp is Any:
        return yaml.safe_load(value) if from_string else value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None or (from_string and str(value).strip().lower() in {"null", "none", "~"}):
            if type(None) in args:
                return None
            raise bad()
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key, from_string)
            except ConfigError:
                continue
        raise bad()
    if origin is Literal:
        choices = typing.get_args(tp)
        text = value.strip() if isinstance(value, str) else value
        if text in choices:
            return text
        close = difflib.get_close_matches(str(text), [str(c) for c in choices], n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(
            f"config key '{key}': expected one of {', '.join(map(repr, choices))}, got {value!r}{hint}"
        )
    if tp is bool:
        if isinstance(value, bool):
            return value
        if from_string and str(value).strip().lower() in _TRUE | _FALSE:
            return str(value).strip().lower() in _TRUE
        raise bad()
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if from_string:
            try:
                return int(str(value).strip())
            except ValueError:
                raise bad() from None
        raise bad()
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                return float(value.strip())
            except ValueError:
                raise bad() from None
        raise bad()
    if tp is str:
        if isinstance(value, str):
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            return str(value)
        raise bad()
    if origin is list:
        (item,) = typing.get_args(tp)
        if from_string:
            value = yaml.safe_load(value)
            if isinstance(value, str | int | float) and item is str:
                value = [str(v).strip() for v in str(value).split(",") if str(v).strip()]
        if not isinstance(value, list | tuple):
            raise bad()
        return [_coerce(v, item, f"{key}.{i}", False) for i, v in enumerate(value)]
    if origin is dict:
        if from_string:
            value = yaml.safe_load(value)
        if not isinstance(value, dict):
            raise bad()
        return {str(k): v for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if from_string:
            value = yaml.safe_load(value)
        if not isinstance(value, dict):
            raise bad()
        return _build(tp, value, key)
    raise bad()  # pragma: no cover - every field type is handled above


def _unknown_key(key: str, name: str, known: list[str]) -> ConfigError:
    full = f"{key}.{name}" if key else name
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    prefix = f"{key}." if key else ""
    hint = f"; did you mean '{prefix}{close[0]}'?" if close else ""
    return ConfigError(f"unknown config key '{full}'{hint} (valid here: {', '.join(known)})")


def _build(cls: type, values: dict[str, Any], key: str = "") -> Any:
    hints = _hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for name, value in values.items():
        if name not in hints:
            raise _unknown_key(key, str(name), known)
        kwargs[name] = _coerce(value, hints[name], f"{key}.{name}" if key else name, False)
    return cls(**kwargs)


def dataset_options(ds: DatasetConfig) -> dict[str, Any]:
    """The adapter options of a dataset entry for ``open_dataset``: ``sequences`` (``[all]`` -> ``"all"``) and
    ``label_map``, where the entry gives them."""
    options: dict[str, Any] = {}
    if ds.sequences is not None:
        options["sequences"] = "all" if ds.sequences == ["all"] else list(ds.sequences)
    if ds.label_map is not None:
        options["label_map"] = ds.label_map
    return options


def dataset_config(values: Any, key: str) -> DatasetConfig:
    """A :class:`DatasetConfig` from a mapping, every field checked as in a training config (``key`` names
    it in errors, e.g. ``val.0``)."""
    return _coerce(values, DatasetConfig, key, False)


def config_from_dict(values: dict[str, Any]) -> TrainConfig:
    """A :class:`TrainConfig` from a nested mapping; missing keys take the defaults."""
    if not isinstance(values, dict):
        raise ConfigError(f"config: expected a mapping at the top level, got {type(values).__name__}")
    return _build(TrainConfig, values)


def config_to_dict(config: Any) -> dict[str, Any]:
    """Plain nested dict (str, int, float, bool, None, lists, dicts) of a config dataclass."""
    return dataclasses.asdict(config)


def _without_none(tp: Any) -> Any:
    """``X`` of an optional type ``X | None`` (``list[str]`` of ``sequences``); other types as they are."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _set_path(config: Any, path: list[str], raw: str, key: str) -> None:
    """Assign the string ``raw`` at ``path`` inside ``config`` (dataclasses, lists by index, free dicts)."""
    target: Any = config
    prefix: list[str] = []
    tp: Any = type(config)
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        here = ".".join(prefix)
        if dataclasses.is_dataclass(target) and not isinstance(target, type):
            hints = _hints(type(target))
            if part not in hints:
                raise _unknown_key(here, part, [f.name for f in dataclasses.fields(target)])
            tp = hints[part]
            if last:
                setattr(target, part, _coerce(raw, tp, key, True))
                return
            child = getattr(target, part)
            if child is None and typing.get_origin(tp) in (typing.Union, types.UnionType):
                inner = next(a for a in typing.get_args(tp) if a is not type(None))
                child = [] if typing.get_origin(inner) is list else None
                setattr(target, part, child)
                tp = inner
            target = child
        elif isinstance(target, list):
            (item_tp,) = typing.get_args(_without_none(tp)) or (Any,)
            try:
                index = int(part)
            except ValueError:
                raise ConfigError(
                    f"config key '{key}': '{part}' after '{here}' must be a list index"
                ) from None
            if index == len(target) and dataclasses.is_dataclass(item_tp):
                target.append(item_tp())  # data.train.N.root=... appends dataset N
            if not 0 <= index < len(target):
                raise ConfigError(
                    f"config key '{key}': index {index} out of range for '{here}' ({len(target)} entries)"
                )
            if last:
                target[index] = _coerce(raw, item_tp, key, True)
                return
            tp = item_tp
            target = target[index]
        elif isinstance(target, dict):
            if last:
                target[part] = yaml.safe_load(raw)
                return
            target = target.setdefault(part, {})
            tp = Any
        else:
            raise ConfigError(f"config key '{key}': '{here}' holds a value, not a mapping")
        prefix.append(part)


def apply_overrides(config: TrainConfig, overrides: list[str] | tuple[str, ...]) -> TrainConfig:
    """Apply ``key.sub=value`` strings in order (values typed by the field); returns ``config``."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected KEY=VALUE, e.g. optimizer.lr=0.01")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ConfigError(f"override {item!r}: the key is empty")
        try:
            _set_path(config, key.split("."), raw, key)
        except yaml.YAMLError as err:  # safe_load refuses tags (!!python/...) and bad syntax; runs nothing
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ConfigError(f"override {item!r}: the value is not plain YAML ({first})") from None
    return config


def load_config(
    path: str | os.PathLike[str] | None, overrides: list[str] | tuple[str, ...] = ()
) -> TrainConfig:
    """Read a YAML config (None: defaults only), apply ``overrides`` and check the result."""
    values: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise InputFileError(p, "config file not found") from None
        except UnicodeDecodeError:
            raise InputFileError(p, "is not a text file (a YAML config is UTF-8 text)") from None
        except OSError as err:
            raise InputFileError(p, f"cannot read the config file ({err.strerror})") from None
        try:
            loaded = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise InputFileError(p, f"not valid YAML ({yaml_problem(err)})") from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise InputFileError(p, f"expected a YAML mapping at the top level, got {type(loaded).__name__}")
        values = loaded
    config = config_from_dict(values)
    apply_overrides(config, list(overrides))
    config.validate()
    return config


def save_config(config: TrainConfig, path: str | os.PathLike[str]) -> None:
    """Write the resolved config as YAML (atomically)."""
    from sphnet._io import atomic_open

    with atomic_open(path, "w") as fh:
        yaml.safe_dump(config_to_dict(config), fh, sort_keys=False)
