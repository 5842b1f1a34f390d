"""The SphNet paper's four studies with one command: ``sphnet reproduce STUDY --preset P --out DIR``.

Bernreiter et al., "SphNet: A Spherical Network for Semantic Pointcloud Segmentation" (ICRA 2022), measure

=============  ==================================================================================
study          what is run
=============  ==================================================================================
cross-sensor   SphNet and five range-image baselines trained jointly on urban scans of the five
               training sensors (nuScenes HDL-32E, SemanticKITTI HDL-64E, SemanticPOSS Pandora 40,
               Waymo top, A2D2 VLP-16); per-sensor per-point mIoU / accuracy and their mean, and the
               unseen OS1-64 45 deg (PC-Urban); cell metrics beside (the paper's Table I)
new-domain     the same models on off-road scans of the OS1-64 45 deg (SemanticUSL-like): per-class
               IoU (Table II)
rotations      the HDL-64E validation scans rotated about the sensor origin by 0..180 deg about roll
               Rx(a), pitch Ry(a) and yaw Rz(a), and by the paper's own rotation Rz(a) Ry(a) Rx(a)
               (S2AE ``SphSampling_KITTI.ipynb``: ``Rotation.from_euler('xyz', [a, a, a])``); mIoU
               against angle, one PNG per axis (Fig. 5)
runtime        seconds per component (reading, sampling, network, back-projection) per model on the
               CPU and, when present, on CUDA with the card's name (Sec. IV-D)
=============  ==================================================================================

Every model trains with the same trainer (:mod:`sphnet.training`), data, epochs, scans and recipe; the
range-image models read a range image spanning the largest vertical field of view of the training sensors
(:class:`~sphnet.training.config.ProjectionConfig`: ``fov_* = None``), as in the paper. The recipe of
the ``micro`` and ``cpu`` presets is the bundled model's (optimiser, schedule, augmentations and loss read
from its checkpoint's config); the ``paper`` preset keeps the paper's (the defaults of
:class:`~sphnet.training.config.TrainConfig`: SGD, no augmentation). After the short trainings of
``micro`` and ``cpu`` the BatchNorm statistics of every model are estimated again over training scans
(:func:`recalibrate_bn`) before any study evaluates it.

Presets (:data:`PRESETS`): ``micro`` runs every study end to end in about a minute (tests), ``cpu`` all four
on a 2-core machine in about 70 minutes at the reduced sizes it states, ``paper`` the paper's protocol
(bandwidth 50, 4000 scans per dataset, 50 epochs, 64 x 2048 range images) for a GPU. ``data="sim"``
simulates the scans (:func:`sphnet.data.simulate.write_dataset`); a YAML file points the same studies at
real datasets (:func:`load_study_data`).

Layout of ``DIR``: ``state/data`` (simulated scans), ``state/models/<model>`` (training run folders,
resumed after a kill), ``state/results/<study>/<model>.json`` (one result per model and study, reused);
at the top: ``<study>.md``, ``<study>.json``, the PNG plots, ``configs/<model>.yaml`` (the resolved
training configs) and ``README.md`` (the tables of every study run so far). A killed run continues where
it stopped: finished data, trainings and results are kept, a training resumes from its last epoch (resume
is bit-identical on the CPU with the same thread count), so a resumed study equals an uninterrupted one.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import re
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:
    from sphnet.training.config import TrainConfig

from sphnet._device import cpu_model, machine_info
from sphnet._io import atomic_open, recover_folder
from sphnet._markdown import percent, table
from sphnet.errors import ConfigError, InputFileError

__all__ = [
    "MODELS",
    "PAPER",
    "PRESETS",
    "SPHNETS",
    "STUDIES",
    "TRAIN_SENSORS",
    "UNSEEN_SENSOR",
    "ModelChoice",
    "Preset",
    "StudyData",
    "load_study_data",
    "recalibrate_bn",
    "reproduce",
    "rotation_levels",
    "training_config",
    "write_reports",
]

PathLike = str | os.PathLike[str]

#: The studies, in the order ``all`` runs them.
STUDIES = ("cross-sensor", "new-domain", "rotations", "runtime")

#: The five training sensors and the dataset each stands for (the paper's Table I).
TRAIN_SENSORS: dict[str, str] = {
    "hdl32e": "nuScenes",
    "hdl64e": "SemanticKITTI",
    "pandora40": "SemanticPOSS",
    "waymo_top": "Waymo",
    "vlp16": "A2D2",
}
#: The sensor never seen in training (PC-Urban, SemanticUSL: Ouster OS1-64, 45 deg).
UNSEEN_SENSOR = "os1_64"

#: Model keys in table order, and how the paper names them.
MODELS: dict[str, str] = {
    "sphnet": "SphNet",
    "sphnet_paper_layers": "SphNet, paper layers",
    "squeezeseg": "SqueezeSeg",
    "squeezesegv2": "SqueezeSegV2",
    "rangenet": "RangeNet++",
    "mininet3d": "3D-MiniNet",
    "salsanext": "SalsaNext",
}

#: The SphNets among :data:`MODELS`: the preset's SphNet (for micro and cpu the bundled model's
#: high-resolution architecture, whose S2 layers at the input bandwidth are equivariant to yaw only) and the
#: paper's architecture (S2 lifting and SO(3) convolutions at every level, equivariant to every rotation up
#: to sampling), which the paper preset has as its SphNet. The others are the range-image baselines.
SPHNETS = ("sphnet", "sphnet_paper_layers")

#: The paper's own figures on real data (percent), for the tables. Table I: mean mIoU over the five
#: training datasets and on the unseen PC-Urban; Table II: SemanticUSL mIoU and vegetation IoU; Sec. IV-D:
#: about 60 ms per scan for SphNet on a GPU. The paper's baselines on PC-Urban reach at most 27.3 and on
#: SemanticUSL at most 22.7 (vegetation 0.0); per-baseline values of those two columns are not given here.
PAPER: dict[str, Any] = {
    "cross_sensor_mean": {
        "sphnet": 49.0,
        "salsanext": 44.1,
        "mininet3d": 42.6,
        "squeezesegv2": 39.1,
        "rangenet": 38.0,
        "squeezeseg": 9.5,
    },
    "unseen": {"sphnet": 41.8, "best baseline": 27.3},
    "new_domain": {"sphnet": 30.1, "best baseline": 22.7},
    "new_domain_vegetation": {"sphnet": 49.3, "every baseline": 0.0},
    "runtime_gpu_seconds": {"sphnet": 0.060},
}


@dataclass(frozen=True)
class ModelChoice:
    """The registered model standing for a key of :data:`MODELS`: ``create_model(name, **kwargs)``."""

    name: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Preset:
    """The sizes of one protocol.

    Attributes:
        name: ``micro``, ``cpu``, ``paper`` (or a caller's own).
        models: model key (of :data:`MODELS`) -> the registered model standing for it.
        recipe: ``bundled`` (the bundled model's optimiser, augmentation and loss) or ``paper``.
        train_scans: simulated training scans per sensor.
        eval_scans: scans per validation sensor, unseen sensor and new domain (simulated, or the first ones
            of a dataset).
        rotation_scans: validation scans of the rotation study; rotation_step_deg: its angle step (0..180).
        runtime_scans: scans timed per model and device (after one warm-up scan).
        epochs, scans_per_epoch (per training sensor and epoch), batch_size: the training budget.
        range_height, range_width: range-image size of the baselines.
        workers: data-loading processes per training run (0: in the training process).
        bn_scans: training scans over which the BatchNorm statistics of every trained model are estimated
            again after training (0: the running averages of training are kept; see :func:`recalibrate_bn`).
    """

    name: str
    models: Mapping[str, ModelChoice]
    recipe: str
    train_scans: int
    eval_scans: int
    rotation_scans: int
    rotation_step_deg: float
    runtime_scans: int
    epochs: int
    scans_per_epoch: int | None
    batch_size: int
    range_height: int
    range_width: int
    workers: int = 0
    bn_scans: int = 0

    def describe(self) -> str:
        """One line of the sizes, for the reports."""
        per_epoch = "all" if self.scans_per_epoch is None else str(self.scans_per_epoch)
        return (
            f"preset {self.name}: {self.train_scans} training scans per sensor ({per_epoch} per sensor and "
            f"epoch), {self.epochs} epochs, batch {self.batch_size}, recipe {self.recipe}; range images "
            f"{self.range_height} x {self.range_width}; {self.eval_scans} evaluation scans per sensor, "
            f"{self.rotation_scans} rotated scans every {self.rotation_step_deg:g} deg, "
            f"{self.runtime_scans} timed scans; BatchNorm re-estimated over {self.bn_scans} scans; models "
            + ", ".join(f"{MODELS[k]} = {c.name}" for k, c in self.models.items())
        )


PRESETS: dict[str, Preset] = {
    "micro": Preset(
        name="micro",
        models={
            "sphnet": ModelChoice("sphnet_hr_tiny"),
            "sphnet_paper_layers": ModelChoice("sphnet_tiny"),
            "squeezeseg": ModelChoice("squeezeseg"),
            "squeezesegv2": ModelChoice("squeezesegv2"),
            "rangenet": ModelChoice("rangenet_darknet21"),
            "mininet3d": ModelChoice("mininet3d_tiny"),
            "salsanext": ModelChoice("salsanext"),
        },
        recipe="bundled",
        train_scans=2,
        eval_scans=1,
        rotation_scans=1,
        rotation_step_deg=90.0,
        runtime_scans=1,
        epochs=1,
        scans_per_epoch=2,
        batch_size=2,
        range_height=16,
        range_width=128,
        bn_scans=2,
    ),
    "cpu": Preset(
        name="cpu",
        models={
            "sphnet": ModelChoice("sphnet_hr128"),
            "sphnet_paper_layers": ModelChoice("sphnet_small"),
            "squeezeseg": ModelChoice("squeezeseg"),
            "squeezesegv2": ModelChoice("squeezesegv2"),
            "rangenet": ModelChoice("rangenet_darknet21"),
            "mininet3d": ModelChoice("mininet3d"),
            "salsanext": ModelChoice("salsanext"),
        },
        recipe="bundled",
        train_scans=80,
        eval_scans=8,
        rotation_scans=4,
        rotation_step_deg=15.0,
        runtime_scans=8,
        epochs=4,
        scans_per_epoch=40,
        batch_size=4,
        range_height=64,
        range_width=512,
        bn_scans=40,
    ),
    "paper": Preset(
        name="paper",
        models={
            "sphnet": ModelChoice("sphnet_paper"),
            "squeezeseg": ModelChoice("squeezeseg"),
            "squeezesegv2": ModelChoice("squeezesegv2"),
            "rangenet": ModelChoice("rangenet_darknet53"),
            "mininet3d": ModelChoice("mininet3d"),
            "salsanext": ModelChoice("salsanext"),
        },
        recipe="paper",
        train_scans=4000,
        eval_scans=500,
        rotation_scans=500,
        rotation_step_deg=15.0,
        runtime_scans=100,
        epochs=50,
        scans_per_epoch=4000,
        batch_size=6,
        range_height=64,
        range_width=2048,
        workers=8,
    ),
}
"""The shipped presets by name."""


# ----------------------------------------------------------------------------------------------------- data


_DATA_GROUPS = ("train", "val", "unseen", "new_domain", "rotation")


@dataclass(frozen=True)
class StudyData:
    """The datasets of the studies; each entry is a ``data.train``-style mapping (name, root, split,
    sequences, label_map, label) and ``label`` names it in the tables.

    Attributes:
        train: the training datasets (one per sensor); val: the validation datasets (same sensors);
        unseen: datasets of sensors not trained on; new_domain: another environment; rotation: the scans
        the rotation and runtime studies use (default: the first validation dataset).
        simulated: the scans were simulated by :func:`reproduce`.
    """

    train: tuple[dict[str, Any], ...]
    val: tuple[dict[str, Any], ...]
    unseen: tuple[dict[str, Any], ...]
    new_domain: tuple[dict[str, Any], ...]
    rotation: tuple[dict[str, Any], ...]
    simulated: bool = False


def _entries(file: Path, group: str, values: Any) -> tuple[dict[str, Any], ...]:
    """The datasets of one group of a study data file, each checked like a training config's ``data.train``
    entry (roots relative to the file), with distinct labels and existing roots."""
    from sphnet.data.datasets import adapter_name
    from sphnet.training.config import dataset_config, dataset_label

    if not isinstance(values, list) or not values:
        raise ConfigError(f"{file}: key '{group}': expected a list of datasets (name, root), got {values!r}")
    entries: list[dict[str, Any]] = []
    for i, value in enumerate(values):
        try:
            ds = dataset_config(value, f"{group}.{i}")
            adapter_name(ds.name)
        except ConfigError as err:
            raise ConfigError(f"{file}: {err}") from None
        if not ds.root:
            raise ConfigError(f"{file}: config key '{group}.{i}.root': expected the dataset root folder")
        root = Path(ds.root).expanduser()
        root = root if root.is_absolute() else file.parent / root
        if not root.exists():
            raise InputFileError(root, f"no such dataset folder ({file}: {group}.{i}.root)")
        entry = {**dataclasses.asdict(ds), "root": str(root), "label": dataset_label(ds)}
        if any(e["label"] == entry["label"] for e in entries):
            raise ConfigError(
                f"{file}: key '{group}': two datasets are both named {entry['label']!r}; give them distinct "
                "'label' values"
            )
        entries.append(entry)
    return tuple(entries)


def load_study_data(path: PathLike) -> StudyData:
    """Read a YAML file naming the studies' datasets::

        train:      [{name: semantickitti, root: /data/kitti, sequences: ["00"], label: SemanticKITTI}, ...]
        val:        [{name: semantickitti, root: /data/kitti, sequences: ["08"], label: SemanticKITTI}, ...]
        unseen:     [{name: pcurban, root: /data/pc-urban, label: PC-Urban}]
        new_domain: [{name: semanticusl, root: /data/usl, label: SemanticUSL}]
        rotation:   [...]   # optional; default: the first val entry

    Each entry takes the keys of a training config's ``data.train`` entry (name, root, split, sequences,
    label_map, label), checked the same way; relative roots are relative to the file's folder; ``label``
    (default: NAME or NAME/SEQUENCES) names the dataset in the tables and is unique within a group.

    Raises:
        InputFileError: the file is missing or not YAML, a root that does not exist.
        ConfigError: a missing group, an unknown key, a value of the wrong type, an unknown adapter, two
            datasets of a group with one label.
    """
    file = Path(path)
    try:
        content = yaml.safe_load(file.read_text(encoding="utf-8"))
    except OSError as err:
        raise InputFileError(file, f"cannot read the study data file ({err.strerror or err})") from None
    except yaml.YAMLError as err:
        raise InputFileError(file, f"not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(content, Mapping):
        raise ConfigError(f"{file}: expected a mapping with keys {', '.join(_DATA_GROUPS)}")
    unknown = [k for k in content if k not in _DATA_GROUPS]
    if unknown:
        raise ConfigError(
            f"{file}: unknown key {unknown[0]!r}; expected keys among {', '.join(_DATA_GROUPS)}"
        )
    groups = {g: _entries(file, g, content.get(g)) for g in _DATA_GROUPS if g != "rotation" or g in content}
    groups.setdefault("rotation", groups["val"][:1])
    return StudyData(**groups)


def _simulated_data(folder: Path, preset: Preset, progress: bool) -> StudyData:
    """Simulate (once) the scans of the studies under ``folder``: urban train / val scans of the five
    training sensors, urban scans of the unseen sensor and off-road scans of it (the new domain)."""
    from sphnet.data.simulate import write_dataset

    sensors = list(TRAIN_SENSORS)
    parts = {
        "train": (sensors, "urban", preset.train_scans, 0),
        "val": (sensors, "urban", preset.eval_scans, 100_000),
        "unseen": ([UNSEEN_SENSOR], "urban", preset.eval_scans, 200_000),
        "new_domain": ([UNSEEN_SENSOR], "offroad", preset.eval_scans, 300_000),
    }
    for part, (names, scene, scans, seed) in parts.items():
        target = folder / part
        if target.is_dir():
            continue
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{part}-", dir=folder))
        try:
            write_dataset(tmp, names, scene=scene, scans=scans, seed=seed, progress=progress)
            try:
                tmp.rename(target)  # whole or not at all; a second process may have been first
            except OSError:
                if not target.is_dir():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def entries(part: str, names: Sequence[str]) -> tuple[dict[str, Any], ...]:
        root = str(folder / part)
        return tuple(
            {
                "name": "simulated",
                "root": root,
                "split": None,
                "sequences": [f"{i:02d}"],
                "label_map": None,
                "label": name,
            }
            for i, name in enumerate(names)
        )

    val = entries("val", sensors)
    return StudyData(
        train=entries("train", sensors),
        val=val,
        unseen=entries("unseen", [UNSEEN_SENSOR]),
        new_domain=entries("new_domain", [f"{UNSEEN_SENSOR} offroad"]),
        rotation=tuple(e for e in val if e["label"] == "hdl64e"),
        simulated=True,
    )


# ------------------------------------------------------------------------------------------------- training


def _recipe(preset: Preset) -> dict[str, Any]:
    """Optimiser, augmentation and loss sections of the preset's recipe (a fresh copy each call)."""
    if preset.recipe == "paper":
        return {}
    if preset.recipe != "bundled":
        raise ConfigError(
            f"preset {preset.name}: recipe expected 'bundled' or 'paper', got {preset.recipe!r}"
        )
    return copy.deepcopy(_bundled_recipe())


@functools.cache
def _bundled_recipe() -> dict[str, Any]:
    """The bundled model's optimiser, augmentation and loss config, read from its checkpoint once."""
    from sphnet.checkpoint import load_checkpoint
    from sphnet.weights import DEFAULT_WEIGHTS, bundled_weights_path

    config = load_checkpoint(bundled_weights_path(DEFAULT_WEIGHTS)).get("config") or {}
    return {k: config[k] for k in ("optimizer", "augmentation", "loss") if k in config}


def training_config(
    key: str, preset: Preset, data: StudyData, out_dir: PathLike, *, device: str = "auto", threads: int | None
) -> TrainConfig:
    """The resolved :class:`~sphnet.training.config.TrainConfig` of model ``key`` in a preset."""
    from sphnet.training.config import config_from_dict

    choice = preset.models[key]
    recipe = _recipe(preset)
    config = {
        "model": {"name": choice.name, "kwargs": dict(choice.kwargs)},
        "projection": {"kind": "auto", "height": preset.range_height, "width": preset.range_width},
        "data": {
            "train": [dict(e) for e in data.train],
            "val": [],  # the studies evaluate the final weights; no checkpoint is picked on validation
            "scans_per_epoch": preset.scans_per_epoch,
            "workers": preset.workers,
        },
        **recipe,
        "epochs": preset.epochs,
        "batch_size": preset.batch_size,
        "amp": False,
        "seed": 0,
        "out_dir": str(out_dir),
        "device": device,
        "threads": threads,
        "progress": False,
        "log_every": 10,
    }
    return config_from_dict(config)


def _train(
    key: str,
    preset: Preset,
    data: StudyData,
    state: Path,
    *,
    device: str,
    threads: int | None,
    print_fn: Callable[[str], None],
) -> None:
    """Train model ``key`` into ``state/models/KEY`` (resuming a run left behind; nothing when it is done)."""
    from sphnet.training.config import save_config
    from sphnet.training.trainer import Trainer

    run_dir = state / "models" / key
    config = training_config(key, preset, data, run_dir, device=device, threads=threads)
    save_config(config, state.parent / "configs" / f"{key}.yaml")  # also of a finished run: for the reports
    done = run_dir / "done.json"
    if done.is_file():
        return
    if run_dir.is_dir():
        recover_folder(run_dir)  # an epoch end cut short by a kill is finished first, its last.pt included
    resume = (run_dir / "last.pt").is_file()
    print_fn(f"{'resume' if resume else 'train'} {MODELS[key]} ({preset.models[key].name}) in {run_dir}")
    start = time.perf_counter()
    trainer = Trainer(config, resume=resume, print_fn=print_fn)
    try:
        summary = trainer.fit()
    finally:
        trainer.close()
    record = {
        "epochs": summary.epochs,
        "steps": summary.steps,
        "seconds": time.perf_counter() - start,  # of the call that finished it (see "resumed")
        "resumed": resume,
        "machine": _machine(),
    }
    with atomic_open(done, "w") as fh:
        json.dump(record, fh, indent=1)


def recalibrate_bn(segmenter: Any, samples: Iterable[Any]) -> int:
    """Estimate the BatchNorm statistics of ``segmenter.model`` again as the plain mean over ``samples``
    (each segmented in training mode, without gradients; "precise BN", Wu & Johnson, "Rethinking 'Batch' in
    BatchNorm", 2021); returns the number of BatchNorm layers re-estimated.

    Short runs need it: a running average with momentum 0.01 (the lidar-bonnetal setting of SqueezeSegV2
    and RangeNet++, ``models/baselines``) keeps 0.99^n of its initial value after n optimiser steps, 13 %
    after the cpu preset's 200, so the statistics used at evaluation are not those the network was trained
    with. Layers of other normalisations are left as trained.
    """
    import torch

    layers = [m for m in segmenter.model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    if not layers:
        return 0
    momenta = [m.momentum for m in layers]
    for m in layers:
        m.reset_running_stats()
        m.momentum = None  # cumulative mean of the batch statistics
    segmenter.model.train()
    try:
        with torch.no_grad():
            for sample in samples:
                segmenter.segment_scan(sample.scan)
    finally:
        segmenter.model.eval()
        for m, momentum in zip(layers, momenta, strict=True):
            m.momentum = momentum
    return len(layers)


def _final(key: str, preset: Preset, data: StudyData, state: Path, device: str) -> Path:
    """The checkpoint the studies evaluate: ``last.pt``, or (``preset.bn_scans`` > 0) ``final.pt``, its
    copy with BatchNorm statistics estimated again over the first training scans of each sensor."""
    from sphnet.checkpoint import save_checkpoint

    run_dir = state / "models" / key
    last, final = run_dir / "last.pt", run_dir / "final.pt"
    if preset.bn_scans == 0:
        return last
    if final.is_file():
        return final
    segmenter = _segmenter(last, device)
    per_set = -(-preset.bn_scans // len(data.train))  # ceil: the same share of every training dataset
    opened = [_open_entry(e, segmenter.taxonomy) for e in data.train]
    samples = (ds[i] for ds in opened for i in range(min(per_set, len(ds))))
    recalibrate_bn(segmenter, samples)
    ckpt = segmenter.checkpoint  # the loaded last.pt
    parts = {k: ckpt[k] for k in ("model", "projection", "taxonomy", "sensors", "config", "metrics")}
    save_checkpoint(final, state_dict=segmenter.model.state_dict(), training=None, **parts)
    return final


# ----------------------------------------------------------------------------------------------- evaluation


def _segmenter(checkpoint: Path, device: str) -> Any:
    from sphnet.inference import Segmenter

    return Segmenter.from_checkpoint(checkpoint, device=device)


def _options(entry: Mapping[str, Any]) -> dict[str, Any]:
    """``open_dataset`` options of a study data entry, as the trainer opens the same entry."""
    from sphnet.training.config import DatasetConfig, dataset_options

    return dataset_options(DatasetConfig(**entry))


def _open_entry(entry: Mapping[str, Any], taxonomy: Any) -> Any:
    """The dataset of a study data entry, its labels in ``taxonomy``."""
    from sphnet.data.datasets import open_dataset

    return open_dataset(
        entry["name"], entry["root"], split=entry.get("split"), taxonomy=taxonomy, **_options(entry)
    )


def _scores(
    segmenter: Any, entries: Sequence[Mapping[str, Any]], scans: int, progress: bool
) -> dict[str, Any]:
    """label -> point mIoU / accuracy / per-class IoU, cell mIoU and the paper's cell accuracy (fractions)."""
    from sphnet.evaluation import evaluate

    out = {}
    for entry in entries:
        result = evaluate(
            segmenter,
            [entry["root"]],
            dataset=entry["name"],
            split=entry.get("split"),
            max_scans=scans,
            progress=progress,
            **_options(entry),
        )
        summary = result.datasets[0].metrics.report()["overall"]
        out[entry["label"]] = {
            "scans": summary["scans"],
            "point_miou": summary["point"]["miou"],
            "point_accuracy": summary["point"]["accuracy"],
            "point_iou": summary["point"]["iou"],
            "cell_miou": summary["cell"]["miou"],
            "paper_cell_accuracy": summary["paper_cell_accuracy"],
        }
    return out


def _mean(values: Sequence[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return sum(kept) / len(kept) if kept else None


def _cross_sensor(
    segmenter: Any, preset: Preset, data: StudyData, progress: bool, _device: str
) -> dict[str, Any]:
    seen = _scores(segmenter, data.val, preset.eval_scans, progress)
    unseen = _scores(segmenter, data.unseen, preset.eval_scans, progress)
    return {
        "seen": seen,
        "unseen": unseen,
        "mean_point_miou": _mean([s["point_miou"] for s in seen.values()]),
        "mean_point_accuracy": _mean([s["point_accuracy"] for s in seen.values()]),
        "mean_cell_miou": _mean([s["cell_miou"] for s in seen.values()]),
        "mean_paper_cell_accuracy": _mean([s["paper_cell_accuracy"] for s in seen.values()]),
    }


def _new_domain(
    segmenter: Any, preset: Preset, data: StudyData, progress: bool, _device: str
) -> dict[str, Any]:
    return {"domains": _scores(segmenter, data.new_domain, preset.eval_scans, progress)}


def rotation_levels(step_deg: float) -> tuple[float, ...]:
    """The rotation study's angles: 0, step, 2 step, ... up to 180 deg (180 always included)."""
    if not 0 < step_deg <= 180:
        raise ConfigError(f"rotation_step_deg: expected a number in (0, 180], got {step_deg!r}")
    count = math.floor(180.0 / step_deg + 1e-9)
    levels = [round(i * step_deg, 6) for i in range(count + 1)]
    if levels[-1] < 180.0:
        levels.append(180.0)
    return tuple(levels)


def _rotations(
    segmenter: Any, preset: Preset, data: StudyData, progress: bool, _device: str
) -> dict[str, Any]:
    from sphnet.experiments.robustness import SWEEPS, run_robustness

    sweep = dataclasses.replace(SWEEPS["rotation"], levels=rotation_levels(preset.rotation_step_deg))
    out: dict[str, Any] = {"levels": list(sweep.levels), "lines": {}}
    for entry in data.rotation:
        report = run_robustness(
            segmenter,
            [entry["root"]],
            dataset=entry["name"],
            split=entry.get("split"),
            max_scans=preset.rotation_scans,
            sweeps=[sweep],
            progress=progress,
            **_options(entry),
        )
        out["lines"][entry["label"]] = report.sweeps[0].lines
    return out


def _runtime(segmenter: Any, preset: Preset, data: StudyData, _progress: bool, device: str) -> dict[str, Any]:
    """Median seconds per component over ``runtime_scans`` scans after one warm-up, per device."""
    import torch

    from sphnet.inference import Segmenter

    ds = _open_entry(data.rotation[0], segmenter.taxonomy)
    count = min(len(ds), preset.runtime_scans)
    devices = ["cpu"]
    if device != "cpu" and torch.cuda.is_available():
        devices.append("cuda" if device == "auto" else device)
    out: dict[str, Any] = {"scans": count, "devices": {}}
    for name in devices:
        timed = Segmenter(
            segmenter.model,
            segmenter.projection,
            device=name,
            decoder=segmenter.decoder,
            checkpoint=segmenter.checkpoint,
            source=segmenter.source,
        )
        rows: list[dict[str, float]] = []
        for i in range(count + 1):
            t0 = time.perf_counter()
            sample = ds[i % len(ds)]
            reading = time.perf_counter() - t0
            timings = timed.segment_scan(sample.scan, reading=reading).prediction.timings
            if i:  # the first scan warms up caches and kernels
                rows.append({**timings.to_dict(), "points": float(len(sample.points))})
        card = torch.cuda.get_device_name(timed.device) if timed.device.type == "cuda" else cpu_model()
        out["devices"][name] = {
            "name": card,
            "threads": torch.get_num_threads() if name == "cpu" else None,
            **{k: statistics.median(r[k] for r in rows) for k in rows[0]},
        }
    segmenter.model.to(segmenter.device)
    out["parameters"] = sum(p.numel() for p in segmenter.model.parameters())
    return out


# ------------------------------------------------------------------------------------------------- reports


def _paper(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}"


def _cross_sensor_md(results: Mapping[str, Any]) -> list[str]:
    if not results:
        return []
    first = next(iter(results.values()))
    seen, unseen = list(first["seen"]), list(first["unseen"])
    header = [
        "model",
        *seen,
        "mean",
        *(f"{u} (unseen)" for u in unseen),
        "paper mean (real)",
        "paper unseen (real)",
    ]
    point = []
    for key, r in results.items():
        paper_unseen = PAPER["unseen"]["sphnet"] if key in SPHNETS else None
        point.append(
            [
                MODELS[key],
                *(percent(r["seen"][s]["point_miou"]) for s in seen),
                percent(r["mean_point_miou"]),
                *(percent(r["unseen"][u]["point_miou"]) for u in unseen),
                _paper(PAPER["cross_sensor_mean"].get("sphnet" if key in SPHNETS else key)),
                _paper(paper_unseen),
            ]
        )
    acc = [
        [
            MODELS[k],
            *(percent(r["seen"][s]["point_accuracy"]) for s in seen),
            percent(r["mean_point_accuracy"]),
            *(percent(r["unseen"][u]["point_accuracy"]) for u in unseen),
        ]
        for k, r in results.items()
    ]
    cell = [
        [
            MODELS[k],
            *(percent(r["seen"][s]["cell_miou"]) for s in seen),
            percent(r["mean_cell_miou"]),
            *(percent(r["unseen"][u]["cell_miou"]) for u in unseen),
            percent(r["mean_paper_cell_accuracy"]),
        ]
        for k, r in results.items()
    ]
    return [
        "## Cross-sensor (Table I)",
        "",
        "Per-point mIoU (%) per training sensor, their mean, and the unseen sensor. The paper's columns are "
        f"its figures on the real datasets (best baseline on PC-Urban: {PAPER['unseen']['best baseline']}); "
        "ours are on the scans named above. The paper's per-dataset figures (its Table I) are not repeated "
        "here: the simulated sensors stand for its datasets, not for their scenes.",
        "",
        *table(header, point),
        "",
        "Per-point accuracy (%):",
        "",
        *table(["model", *seen, "mean", *(f"{u} (unseen)" for u in unseen)], acc),
        "",
        "Cell mIoU (%) on the grid cells, and the original code's cell accuracy with empty cells counted as "
        "correct (the paper's accuracy column, inflated; for comparison only):",
        "",
        *table(
            ["model", *seen, "mean", *(f"{u} (unseen)" for u in unseen), "paper-style cell accuracy"], cell
        ),
        "",
    ]


def _new_domain_md(results: Mapping[str, Any]) -> list[str]:
    if not results:
        return []
    out = ["## New domain (Table II)", ""]
    first = next(iter(results.values()))
    for domain in first["domains"]:
        classes = list(first["domains"][domain]["point_iou"])
        rows = []
        for key, r in results.items():
            d = r["domains"][domain]
            paper = PAPER["new_domain"]["sphnet"] if key in SPHNETS else None
            rows.append(
                [
                    MODELS[key],
                    *(percent(d["point_iou"][c]) for c in classes),
                    percent(d["point_miou"]),
                    percent(d["point_accuracy"]),
                    percent(d["cell_miou"]),
                    _paper(paper),
                ]
            )
        out += [
            f"Per-point IoU (%) per class on {domain}; the paper's column is its SemanticUSL mIoU (best "
            f"baseline {PAPER['new_domain']['best baseline']}; vegetation IoU "
            f"{PAPER['new_domain_vegetation']['sphnet']} for SphNet vs "
            f"{PAPER['new_domain_vegetation']['every baseline']} for every baseline).",
            "",
            *table(["model", *classes, "mIoU", "accuracy", "cell mIoU", "paper mIoU (real)"], rows),
            "",
        ]
    return out


PAPER_ROTATION = "Rz(a) Ry(a) Rx(a), the paper's own rotation"


def _rotations_md(results: Mapping[str, Any]) -> list[str]:
    if not results:
        return []
    out = ["## Rotations (Fig. 5)", ""]
    first = next(iter(results.values()))
    levels = first["levels"]
    for data_label in first["lines"]:
        for axis in first["lines"][data_label]:
            rows = []
            for key, r in results.items():
                line = r["lines"][data_label][axis]
                values = [row["point_miou"] for row in line]
                rows.append([MODELS[key], *(percent(v) for v in values), percent(_drop(line))])
            out += [
                f"Per-point mIoU (%) of the {data_label} scans rotated about {axis} "
                f"({PAPER_ROTATION if axis == 'xyz' else 'about the sensor origin'}); "
                "the last column is the largest drop below angle 0.",
                "",
                *table(["model", *(f"{a:g}" for a in levels), "largest drop"], rows),
                "",
            ]
    return out


def _runtime_md(results: Mapping[str, Any]) -> list[str]:
    if not results:
        return []
    rows = []
    for key, r in results.items():
        for dev in r["devices"].values():
            where = dev["name"] + (f", {dev['threads']} thread(s)" if dev.get("threads") else "")
            rows.append(
                [
                    MODELS[key],
                    where,
                    f"{r['parameters']:,}",
                    *(
                        f"{1000 * dev[k]:.1f}"
                        for k in ("reading", "sampling", "network", "back_projection", "total")
                    ),
                ]
            )
    return [
        "## Runtime (Sec. IV-D)",
        "",
        f"Median milliseconds per scan over the timed scans, after one warm-up scan. The paper: about "
        f"{1000 * PAPER['runtime_gpu_seconds']['sphnet']:.0f} ms per scan for SphNet on a GPU.",
        "",
        *table(
            ["model", "device", "parameters", "reading", "sampling", "network", "back-projection", "total"],
            rows,
        ),
        "",
    ]


_MARKDOWN = {
    "cross-sensor": _cross_sensor_md,
    "new-domain": _new_domain_md,
    "rotations": _rotations_md,
    "runtime": _runtime_md,
}


def _plot_rotations(folder: Path, results: Mapping[str, Any]) -> list[Path]:
    """One PNG per axis (and data): point mIoU against angle, one line per model."""
    from sphnet.experiments.robustness import SWEEPS, SweepResult

    if not results:
        return []
    first = next(iter(results.values()))
    sweep = dataclasses.replace(
        SWEEPS["rotation"], levels=tuple(first["levels"]), lines=tuple(MODELS[k] for k in results)
    )
    paths = []
    for data_label in first["lines"]:
        for axis in first["lines"][data_label]:
            lines = {MODELS[k]: r["lines"][data_label][axis] for k, r in results.items()}
            suffix = "" if len(first["lines"]) == 1 else "-" + re.sub(r"[^A-Za-z0-9_.-]+", "_", data_label)
            path = folder / f"rotations-{axis}{suffix}.png"
            SweepResult(sweep, lines).plot(path, f"rotation about {axis}: {data_label} scans")
            paths.append(path)
    return paths


# ------------------------------------------------------------------------------------------------ the driver


#: study -> (segmenter, preset, data, progress, device) -> the study's result for one model
_STUDY_RUNS: dict[str, Callable[[Any, Preset, StudyData, bool, str], dict[str, Any]]] = {
    "cross-sensor": _cross_sensor,
    "new-domain": _new_domain,
    "rotations": _rotations,
    "runtime": _runtime,
}


def _resolve_preset(preset: str | Preset) -> Preset:
    if isinstance(preset, Preset):
        return preset
    if preset not in PRESETS:
        raise ConfigError(f"preset: expected one of {', '.join(PRESETS)}, got {preset!r}")
    return PRESETS[preset]


def reproduce(
    study: str | Sequence[str],
    out: PathLike,
    *,
    preset: str | Preset = "cpu",
    data: str | PathLike = "sim",
    models: Sequence[str] | None = None,
    device: str = "auto",
    threads: int | None = None,
    progress: bool = False,
    print_fn: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run ``study`` (one of :data:`STUDIES`, several, or ``"all"``) for ``models`` (None: all of
    :data:`MODELS`) into ``out``; returns ``{study: {model: result}}`` of every model with a result there.

    Training runs before the first study needs a model and is shared by all studies; every result is kept
    under ``out/state`` and reused, so calling again (after a kill, or with other ``models`` in another
    process) continues. The reports at the top of ``out`` hold every model with a result so far.

    Raises:
        ConfigError: an unknown study, preset or model, a bad data file.
    """
    studies = list(STUDIES) if study == "all" else [study] if isinstance(study, str) else list(study)
    unknown = [s for s in studies if s not in STUDIES]
    if unknown or not studies:
        raise ConfigError(
            f"study: expected one of {', '.join(STUDIES)} or all, got {', '.join(unknown) or 'none'}"
        )
    chosen = _resolve_preset(preset)
    keys = list(chosen.models) if models is None else list(dict.fromkeys(models))
    bad = [k for k in keys if k not in chosen.models]
    if bad or not keys:
        raise ConfigError(
            f"models: expected names among {', '.join(chosen.models)}, got {', '.join(bad) or 'none'}"
        )
    folder = Path(out)
    state = folder / "state"
    study_data = load_study_data(data) if str(data) != "sim" else None
    _claim(state, chosen, study_data)
    if study_data is None:
        study_data = _simulated_data(state / "data", chosen, progress)
    for key in keys:
        _train(key, chosen, study_data, state, device=device, threads=threads, print_fn=print_fn)
        segmenter = None
        for name in studies:
            path = state / "results" / name / f"{key}.json"
            if path.is_file():
                continue
            if segmenter is None:
                segmenter = _segmenter(_final(key, chosen, study_data, state, device), device)
            print_fn(f"{name}: {MODELS[key]}")
            start = time.perf_counter()
            result = _STUDY_RUNS[name](segmenter, chosen, study_data, progress, device)
            result["seconds"] = time.perf_counter() - start
            result["machine"] = _machine()
            result["model"] = {"key": key, "name": chosen.models[key].name, "describe": segmenter.describe()}
            with atomic_open(path, "w") as fh:
                json.dump(result, fh, indent=1, allow_nan=False)
    return write_reports(folder, chosen, study_data)


def _claim(state: Path, preset: Preset, data: StudyData | None) -> None:
    """Record what a study folder holds (the preset, its recipe, the datasets) on its first run and refuse
    another protocol later, so results of two protocols never mix in one table. Two first runs racing for
    the folder agree on one record (it is created once, by a hard link that fails if it exists)."""
    datasets = "sim" if data is None else dataclasses.asdict(data)
    identity = json.loads(
        json.dumps({"preset": dataclasses.asdict(preset), "recipe": _recipe(preset), "data": datasets})
    )
    record = state / "study.json"
    if not record.is_file():
        state.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            "w", dir=state, prefix=".study-", suffix=".json", delete=False
        ) as fh:
            json.dump(identity, fh, indent=1)
        try:
            os.link(fh.name, record)
        except FileExistsError:
            pass  # another run made it first: compare with that one
        finally:
            os.unlink(fh.name)
    try:
        held = json.loads(record.read_text())
        name = held["preset"]["name"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputFileError(
            record, f"not a study record of sphnet reproduce ({err}); choose another --out"
        ) from None
    if held != identity:
        what = [k for k in identity if held.get(k) != identity[k]]
        raise ConfigError(
            f"{state.parent}: holds the study of preset {name}, whose {' and '.join(what)} differ from this "
            f"run's (preset {preset.name}); choose another --out"
        )


def _results(folder: Path, name: str) -> dict[str, Any]:
    base = folder / "state" / "results" / name
    return {k: json.loads((base / f"{k}.json").read_text()) for k in MODELS if (base / f"{k}.json").is_file()}


_RECIPES = {
    "bundled": "Recipe: the bundled model's for every model (AdamW, cosine schedule, class weights "
    "1/sqrt(f), cross-entropy + Lovasz-softmax) with its augmentations, which the paper did not use: "
    "yaw rotations, azimuth crops, occlusions, beam subsampling, point dropout, range noise and "
    "weather-like corruptions. Yaw augmentation makes every model more robust to yaw rotations than the "
    "paper's, so the rotation study's yaw lines say less here than roll and pitch.",
    "paper": "Recipe: the paper's for every model (SGD with Nesterov momentum, cosine schedule, class "
    "weights 1/f, cross-entropy + Lovasz-softmax, no augmentation).",
}


def write_reports(folder: Path, preset: Preset, data: StudyData) -> dict[str, Any]:
    """Write ``<study>.md`` / ``<study>.json`` / PNGs and ``README.md`` from every result under
    ``folder/state/results``; returns the results by study."""
    everything = {name: _results(folder, name) for name in STUDIES}
    everything = {k: v for k, v in everything.items() if v}
    where = (
        "simulated scans (sphnet's simulator; the paper's figures are on the real datasets)"
        if data.simulated
        else "the datasets of the study data file"
    )
    head = [
        f"{preset.describe()}.",
        "",
        f"Data: {where}. Per-point metrics after back-projection (SemanticKITTI convention: every labelled "
        "point, mIoU over the classes present); each model labels points with its default decoder (SphNet "
        "its point head where it has one, the range-image models RangeNet++'s kNN vote). Percent.",
        "",
        _RECIPES[preset.recipe],
        "",
        *(
            [
                f"BatchNorm statistics of every model estimated again over {preset.bn_scans} training scans "
                "after training (precise BN, `recalibrate_bn`): the lidar-bonnetal momentum 0.01 of "
                "SqueezeSegV2 and RangeNet++ leaves their running averages far from the trained statistics "
                "after this preset's few hundred steps.",
                "",
            ]
            if preset.bn_scans
            else []
        ),
    ]
    readme = ["# The SphNet paper's studies", "", *head, *_findings_md(everything)]
    for name, results in everything.items():
        body = _MARKDOWN[name](results)
        with atomic_open(folder / f"{name}.md", "w") as fh:
            fh.write("\n".join([f"# {name}", "", *head, *body]))
        with atomic_open(folder / f"{name}.json", "w") as fh:
            json.dump(
                {"preset": dataclasses.asdict(preset), "results": results}, fh, indent=1, allow_nan=False
            )
        if name == "rotations":
            pngs = _plot_rotations(folder, results)
            body += [f"![{p.stem}]({p.name})" for p in pngs] + [""]
        readme += body
    readme += _budget_md(folder, everything)
    with atomic_open(folder / "README.md", "w") as fh:
        fh.write("\n".join(readme))
    return everything


#: The rotation study calls a model flat when no angle of any axis costs more than this (mIoU points).
FLAT_POINTS = 5.0
#: A GPU time counts as the paper's "about 60 ms" within this factor: the paper does not name its card.
RUNTIME_TOLERANCE = 1.5


def _versus(what: str, values: Mapping[str, float | None], ours: str) -> tuple[str, bool] | None:
    """'<what>: SphNet a vs the best baseline B b' and whether SphNet ``ours`` is at least as good (None:
    not both measured)."""
    mine = values.get(ours)
    baselines = [(k, v) for k, v in values.items() if k not in SPHNETS and v is not None]
    if mine is None or not baselines:
        return None
    best, value = max(baselines, key=lambda kv: kv[1])
    return f"{what}: {percent(mine)} vs the best baseline {MODELS[best]} {percent(value)}", mine >= value


def _drop(rows: Sequence[Mapping[str, Any]]) -> float | None:
    """Largest fall of point mIoU below the first angle (0) along one line of angles (fraction)."""
    start = rows[0]["point_miou"]
    drops = [start - r["point_miou"] for r in rows if start is not None and r["point_miou"] is not None]
    return max(drops) if drops else None


def _largest_drop(result: Mapping[str, Any]) -> float | None:
    """:func:`_drop` over every axis (and data) of a model's rotation result."""
    drops = [_drop(rows) for lines in result["lines"].values() for rows in lines.values()]
    kept = [d for d in drops if d is not None]
    return max(kept) if kept else None


def _verdict(items: Sequence[tuple[str, bool] | None]) -> str | None:
    measured = [i for i in items if i is not None]
    if not measured:
        return None
    held = [ok for _, ok in measured]
    word = "supported" if all(held) else "partly supported" if any(held) else "not supported"
    return f"**{word}** ({'; '.join(text for text, _ in measured)})"


def _rotation_verdict(drops: Mapping[str, float | None], ours: str) -> str | None:
    """Flat (every angle within FLAT_POINTS of angle 0) while the baselines are not."""
    mine = drops.get(ours)
    if mine is None:
        return None
    others = {k: v for k, v in drops.items() if k not in SPHNETS and v is not None}
    flat = 100 * mine <= FLAT_POINTS
    collapsed = [k for k, v in others.items() if 100 * v > FLAT_POINTS]
    text = f"largest drop below angle 0: {percent(mine)} points (flat: at most {FLAT_POINTS:g})"
    if others:
        text += "; the baselines' " + ", ".join(f"{MODELS[k]} {percent(v)}" for k, v in others.items())
    if not flat:
        word = "not supported"
    elif len(collapsed) == len(others):
        word = "supported"
    else:
        word = "partly supported"
        text += f"; {len(others) - len(collapsed)} of {len(others)} baselines stay flat too"
    return f"**{word}** ({text})"


def _runtime_verdict(result: Mapping[str, Any]) -> str:
    devices = result.get("devices", {})
    gpu = [d for name, d in devices.items() if name != "cpu"]
    model = result.get("model", {}).get("name")
    if gpu and model == "sphnet_paper":
        limit = PAPER["runtime_gpu_seconds"]["sphnet"]
        ok = gpu[0]["total"] <= RUNTIME_TOLERANCE * limit
        return (
            f"**{'supported' if ok else 'not supported'}** ({1000 * gpu[0]['total']:.0f} ms per scan on "
            f"{gpu[0]['name']}; the paper about {1000 * limit:.0f} ms on its GPU, within "
            f"x{RUNTIME_TOLERANCE:g} counts)"
        )
    if gpu:
        return (
            f"not comparable: {model} is not the paper's sphnet_paper (bandwidth 50); "
            f"{1000 * gpu[0]['total']:.0f} ms per scan on {gpu[0]['name']}"
        )
    cpu = devices["cpu"]
    return (
        f"not testable without a CUDA device ({1000 * cpu['total']:.0f} ms per scan on {cpu['name']}, "
        f"{cpu['threads']} thread(s))"
    )


def _findings_md(everything: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The paper's four findings, each with the figures of this run that test it and the verdict, for every
    SphNet of the run (:data:`SPHNETS`) against the best range-image baseline."""
    cross = everything.get("cross-sensor", {})
    seen = {k: r["mean_point_miou"] for k, r in cross.items()}
    unseen = {k: _mean([u["point_miou"] for u in r["unseen"].values()]) for k, r in cross.items()}
    domain = everything.get("new-domain", {})
    domain_miou = {k: _mean([d["point_miou"] for d in r["domains"].values()]) for k, r in domain.items()}
    vegetation = {
        k: _mean([d["point_iou"].get("vegetation") for d in r["domains"].values()]) for k, r in domain.items()
    }
    drops = {k: _largest_drop(r) for k, r in everything.get("rotations", {}).items()}
    runtime = everything.get("runtime", {})
    verdicts: dict[int, list[str]] = {1: [], 2: [], 3: [], 4: []}
    present = set(cross) | set(domain) | set(drops) | set(runtime)
    for ours in (k for k in SPHNETS if k in present):
        found = {
            1: _verdict(
                [
                    _versus("mean per-point mIoU over the training sensors", seen, ours),
                    _versus("the unseen sensor", unseen, ours),
                ]
            ),
            2: _verdict(
                [
                    _versus("new-domain mIoU", domain_miou, ours),
                    _versus("new-domain vegetation IoU", vegetation, ours),
                ]
            ),
            3: _rotation_verdict(drops, ours),
            4: _runtime_verdict(runtime[ours]) if ours in runtime else None,
        }
        for i, text in found.items():
            if text is not None:
                verdicts[i].append(f"{MODELS[ours]} {text}")
    claims = {
        1: "SphNet is the most accurate across sensors, including an unseen one",
        2: "SphNet generalises best to a new environment with a new sensor",
        3: "SphNet is unaffected by rotated scans where range-image methods collapse",
        4: "SphNet segments a scan in about 60 ms on a GPU",
    }
    out = ["## The paper's findings against these runs", ""]
    for i, claim in claims.items():
        out.append(f"{i}. {claim}: {'; '.join(verdicts[i]) or 'not measured in this run'}.")
    return [*out, ""]


def _machine() -> dict[str, Any]:
    """What a study record keeps of :func:`sphnet._device.machine_info`: CPU, cores, torch and its threads,
    the CUDA card (None without one) and the 1-minute load average, numbers as numbers."""
    info = machine_info()
    return {
        "cpu": info["cpu"],
        "logical_cpus": info["logical_cpus"],
        "torch": info["torch"],
        "torch_threads": info["torch_threads"],
        "cuda": None if info["cuda"] == "none" else info["cuda"],
        "load_1min": float(info["load_average_1min"]),
    }


def _machine_line(machine: Mapping[str, Any]) -> str:
    cuda = f", {machine['cuda']}" if machine.get("cuda") else ""
    return f"{machine['cpu']}, {machine['logical_cpus']} logical CPUs, torch {machine['torch']}{cuda}"


def _budget_md(folder: Path, everything: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Where and how long: training and every study per model, and the machines they ran on."""
    rows, machines, loads = [], set(), []
    for key in MODELS:
        done = folder / "state" / "models" / key / "done.json"
        if not done.is_file():
            continue
        trained = json.loads(done.read_text())
        cells = [
            MODELS[key],
            str(trained["epochs"]),
            f"{trained['seconds'] / 60:.1f}" + (" (resumed)" if trained["resumed"] else ""),
        ]
        for record in (trained, *(everything.get(name, {}).get(key, {}) for name in STUDIES)):
            machine = record.get("machine")
            if machine:
                machines.add(_machine_line(machine))
                loads.append(machine["load_1min"])
        cells += [
            "–" if key not in everything.get(name, {}) else f"{everything[name][key]['seconds'] / 60:.1f}"
            for name in STUDIES
        ]
        rows.append(cells)
    if not rows:
        return []
    load = f"; load average (1 min) {min(loads):g}-{max(loads):g} when each step ended" if loads else ""
    return [
        "## Machine and budget",
        "",
        f"Ran on: {'; '.join(sorted(machines)) or 'not recorded'}{load}. Minutes of wall time per step "
        "(training: of the call that finished it; a resumed one counts only its last part).",
        "",
        *table(["model", "epochs", "training", *STUDIES], rows),
        "",
    ]
