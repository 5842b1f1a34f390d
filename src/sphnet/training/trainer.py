"""The trainer: ``train(config) -> RunSummary`` (or ``Trainer(config).fit()``).

Read it as a short training script: :func:`build_run` makes everything a run is made of from the config
(datasets, model, projection, start-up statistics, loss, optimiser, schedule, loader), :func:`restore` puts
a checkpoint's state back into it, and :meth:`Trainer.fit` is the loop. The config is never changed; what
the run observes (the sensors of its training data) is part of the run and of its checkpoints.

The classes are those of the config's ``taxonomy`` (``sphnet5`` by default, ``semantickitti19``,
``nuscenes16`` or a YAML's): every training and validation dataset's labels are mapped into it (its shipped
map into that taxonomy or its ``label_map``, which must cover every raw id the dataset uses), the model has
one output channel per class, and checkpoints store it.

One epoch = N random scans of every training dataset (``data.scans_per_epoch``), shuffled together;
inputs are projected on the fly (optionally rotated first, optionally cached on disk); the loss is the
class-weighted cross-entropy plus Lovasz-softmax on the grid cells / pixels
(:class:`sphnet.training.losses.SegmentationLoss`), with class weights from the labelled-cell counts of the
first epoch's scans. After every epoch each validation dataset is scored per point and per cell by the
shared loop :func:`sphnet.evaluation.score`, and the run folder receives::

    OUT_DIR/config.yaml   resolved config        OUT_DIR/last.pt  checkpoint after the latest epoch
    OUT_DIR/log.csv       one row per log step    OUT_DIR/best.pt  best overall validation point mIoU
    OUT_DIR/metrics.json  latest validation       OUT_DIR/tensorboard/  (tensorboard: true)

The end of an epoch (``last.pt``, ``best.pt`` when improved, ``metrics.json``, the epoch's log row) is
committed as a unit (:func:`sphnet._io.atomic_files`): a run killed during it is finished by ``resume``,
which also deletes the temporaries a killed run left. The run folder is locked while a run writes it.

Guards: a non-finite loss or gradient stops the run with a :class:`~sphnet.errors.TrainingDivergedError`
naming the epoch and optimiser step (``skip_nonfinite_steps`` such steps are skipped first, not applied),
and a checkpoint with non-finite weights is never written. A training or validation scan that cannot be
read stops the run with one line naming the file, with or without worker processes.

Determinism: model initialisation, dropout, epoch subsets and augmentation follow ``seed``; ``resume``
restores the RNG states of torch, numpy and python, the optimiser, scheduler and grad scaler, so on the CPU
a resumed run continues bit-identically. Under torchrun every process trains on its share of the epoch
(DistributedDataParallel, gloo on CPU, nccl on CUDA) and only rank 0 writes files.

The learning-rate schedule steps once per epoch
(cosine: lr_e = min_lr + (lr - min_lr)(1 + cos(pi e / E)) / 2).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from torch.utils.data import DataLoader

from sphnet._device import select_device
from sphnet._io import (
    AtomicFiles,
    FolderLock,
    atomic_files,
    atomic_open,
    check_output_folder,
    folder_lock,
    recover_folder,
)
from sphnet.checkpoint import load_checkpoint, load_weights, save_checkpoint, taxonomy_from_checkpoint
from sphnet.data.datasets import DATASETS, LidarDataset, open_dataset
from sphnet.data.taxonomy import Taxonomy, load_taxonomy, unmapped_raw_ids
from sphnet.errors import (
    CheckpointError,
    ConfigError,
    LabelMapError,
    OptionalDependencyError,
    TrainingDivergedError,
)
from sphnet.evaluation import SegmentationMetrics, score
from sphnet.evaluation.score import SCAN_ERRORS, ScanFailure, ScoreLoop
from sphnet.projection import Projection, RangeNormalization, projection_from_dict, projection_type
from sphnet.training._data import (
    EpochSubsetSampler,
    ScanStatistics,
    TrainingBatch,
    TrainingScans,
    WeightClasses,
    collate_scans,
    epoch_subset,
)
from sphnet.training._distributed import DistributedContext, init_distributed
from sphnet.training.augment import describe_augmentation, is_random
from sphnet.training.config import (
    DatasetConfig,
    TrainConfig,
    config_to_dict,
    dataset_label,
    dataset_options,
    save_config,
)
from sphnet.training.losses import SegmentationLoss, class_weights

__all__ = [
    "Run",
    "RunState",
    "RunSummary",
    "Trainer",
    "build_run",
    "dataset_label",
    "restore",
    "select_device",
    "train",
]

PrintFn = Callable[[str], None]
_LOSS_PARTS = ("loss", "cross_entropy", "lovasz", "point_loss")


@dataclass
class RunSummary:
    """What a training run did.

    Attributes:
        out_dir: the run folder.
        epochs: epochs completed in total (including those before a resume).
        steps: optimiser steps in total.
        last_checkpoint: path of ``last.pt``; best_checkpoint: ``best.pt`` or None without validation.
        best_miou: best overall validation point mIoU (fraction), or None.
        history: one dict per epoch of this call: epoch, step, loss, lr, seconds, val (label -> point mIoU).
        metrics: the latest validation report (SegmentationMetrics.report()), or None.
    """

    out_dir: Path
    epochs: int
    steps: int
    last_checkpoint: Path
    best_checkpoint: Path | None
    best_miou: float | None
    history: list[dict[str, Any]] = field(default_factory=list)
    metrics: dict[str, Any] | None = None


def _taxonomy(config: TrainConfig) -> Taxonomy:
    try:
        return load_taxonomy(config.taxonomy)
    except LabelMapError as err:
        raise ConfigError(f"config key 'taxonomy': {err}") from None


def _open(ds: DatasetConfig, taxonomy: Taxonomy, key: str) -> LidarDataset:
    """Open a dataset with its labels in ``taxonomy``; ConfigError naming ``key`` (``data.train.N``) when no
    map into it is shipped or given, or when the map leaves raw ids of the dataset unmapped."""
    try:
        dataset = open_dataset(ds.name, ds.root, ds.split, taxonomy=taxonomy, **dataset_options(ds))
    except LabelMapError as err:
        raise ConfigError(f"config key '{key}.label_map': {err}") from None
    missing = unmapped_raw_ids(dataset.label_map, DATASETS[dataset.name].default_label_map)
    if missing:
        shown = ", ".join(f"{r} ({n})" if n else str(r) for r, n in list(missing.items())[:30])
        more = f" and {len(missing) - 30} more" if len(missing) > 30 else ""
        raise ConfigError(
            f"config key '{key}.label_map': label map '{dataset.label_map.name}' into taxonomy "
            f"'{taxonomy.name}' leaves raw ids of {dataset.name} unmapped: {shown}{more}; list them in the "
            "map (under a class, or under the ignore class) or set its 'default'"
        )
    if len(dataset) == 0:
        raise ConfigError(f"dataset '{dataset_label(ds)}' at {ds.root}: no scans found")
    return dataset


def _unlabelled_error(label: str, key: str, root: str, what: str) -> ConfigError:
    return ConfigError(
        f"config key '{key}': validation dataset '{label}' at {root}: {what}; validation scores predictions "
        "against labels: give a labelled dataset, or leave it out of data.val"
    )


def _check_labelled(dataset: LidarDataset, label: str, key: str) -> None:
    """ConfigError naming ``key`` when the first scan of a validation dataset has no labels (found at the
    start, not after the first epoch); a dataset read fails as the scan's own error."""
    sample = dataset[0]
    if sample.labels is None:
        where = sample.scan.metadata.get("path", sample.scan_id)
        raise _unlabelled_error(label, key, str(dataset.root), f"its scan {where} has no labels")


def _rng_state() -> dict[str, Any]:
    np_state = np.random.get_state()  # noqa: NPY002 - the global state is what gets restored
    py_state = random.getstate()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "name": np_state[0],
            "keys": torch.from_numpy(np_state[1].astype(np.int64)),
            "pos": int(np_state[2]),
            "has_gauss": int(np_state[3]),
            "cached_gaussian": float(np_state[4]),
        },
        "python": {"version": py_state[0], "state": list(py_state[1]), "gauss_next": py_state[2]},
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(  # noqa: NPY002
        (n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
    )
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"]), p["gauss_next"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _seed_all(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - seeds third-party code using the global RNG
    torch.manual_seed(seed)


@dataclass
class Statistics:
    """What the trainer measures on the first epoch's scans before training (or reads from a checkpoint).

    Attributes:
        class_counts: labelled cells per class `[C]` of the taxonomy (index 0: ignore or empty), `[C + J]`
            with J raw classes weighed apart (``loss.own_weight_classes``, :class:`WeightClasses`).
        class_weights: loss weight per class (and weight class), or None (``loss.class_weights: none``).
        normalization: the measured range normalisation, or None when the config fixes it.
        scans, seconds: how many scans were read and how long it took (0 when read from a checkpoint).
    """

    class_counts: list[int]
    class_weights: list[float] | None
    normalization: RangeNormalization | None = None
    scans: int = 0
    seconds: float = 0.0


@dataclass
class Run:
    """Everything a training run is made of (:func:`build_run`); its progress is a :class:`RunState`."""

    config: TrainConfig
    device: torch.device
    dist: DistributedContext
    taxonomy: Taxonomy
    train_sets: list[LidarDataset]
    val_sets: list[tuple[str, LidarDataset]]
    sensors: tuple[str, ...]
    model_name: str
    model_kwargs: dict[str, Any]
    model: torch.nn.Module
    projection: Projection
    statistics: Statistics
    loss_fn: SegmentationLoss
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    scaler: torch.amp.GradScaler
    sampler: EpochSubsetSampler
    loader: DataLoader
    amp: bool
    amp_note: str
    init_note: str | None = None  # where model.init's weights came from and which tensors were new
    weight_classes: WeightClasses | None = None  # raw classes weighed apart (loss.own_weight_classes)


@dataclass
class RunState:
    """Progress of a run: epochs and optimiser steps done, best overall validation point mIoU, last report,
    optimiser steps skipped for a non-finite loss or gradient."""

    epoch: int = 0
    step: int = 0
    best_miou: float | None = None
    metrics: dict[str, Any] | None = None
    skipped_steps: int = 0


def build_run(config: TrainConfig, checkpoint: dict[str, Any] | None = None) -> Run:
    """Make the run ``config`` describes; with the ``checkpoint`` of a run to resume, its projection and
    statistics are taken from there (its weights and optimiser state are :func:`restore`'s job)."""
    config.validate()
    requested = select_device(config.device)
    dist = init_distributed(requested.type)
    device = select_device(config.device, dist.local_rank) if dist.enabled else requested
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    _seed_all(config.seed)
    taxonomy = _taxonomy(config)
    train_sets = [_open(d, taxonomy, f"data.train.{i}") for i, d in enumerate(config.data.train)]
    val_sets = [
        (dataset_label(d), _open(d, taxonomy, f"data.val.{i}")) for i, d in enumerate(config.data.val)
    ]
    for i, (label, dataset) in enumerate(val_sets):
        _check_labelled(dataset, label, f"data.val.{i}")
    sensors = tuple(dict.fromkeys(name for dataset in train_sets for name in dataset.sensors()))
    weight_classes = WeightClasses.resolve(config.loss.own_weight_classes, train_sets)

    model_name, model_kwargs, model, projection = _model_and_projection(config, taxonomy, sensors, checkpoint)
    init_note = None
    if checkpoint is not None:
        _check_resumable(checkpoint, model_name, config, taxonomy)
        training = checkpoint["training"] or {}
        statistics = Statistics(training["class_counts"], training.get("class_weights"))
        expected = taxonomy.num_classes if weight_classes is None else weight_classes.total
        if len(statistics.class_counts) != expected:  # a checkpoint older than loss.own_weight_classes
            raise ConfigError(
                f"{checkpoint.get('path', 'checkpoint')}: its run weighed "
                f"{len(statistics.class_counts) - taxonomy.num_classes} raw classes apart, the config asks "
                f"for loss.own_weight_classes {config.loss.own_weight_classes}; a resumed run keeps the "
                "class weights measured when it started"
            )
    else:
        start = None
        if config.model.init is not None:
            start, init_note = _initial_weights(config.model.init, model_name, model, projection, taxonomy)
        statistics = _statistics(config, train_sets, projection, dist.is_main, start, weight_classes)
        if statistics.normalization is not None:
            projection = projection.with_range_normalization(statistics.normalization)

    # SphNet's FFTs run at non-power-of-two sizes (2b = 100, 80, ...), which cuFFT cannot do in float16,
    # so mixed precision is applied to the range-image models only
    amp_wanted = bool(config.amp and device.type == "cuda")
    amp = amp_wanted and projection.kind != "sphere"
    amp_note = (
        " (requested, but SphNet trains in float32: its FFT sizes are not powers of two)"
        if amp_wanted and not amp
        else ""
    )

    model.to(device)
    weights = statistics.class_weights
    loss_fn = SegmentationLoss(
        None if weights is None else torch.tensor(weights, dtype=torch.float32),
        lovasz_weight=config.loss.lovasz_weight,
        focal_gamma=config.loss.focal_gamma,
        weight_classes=None if weight_classes is None else weight_classes.classes,
    ).to(device)
    optimizer = _optimizer(config, model)
    sampler = EpochSubsetSampler(
        [len(d) for d in train_sets], config.data.scans_per_epoch, config.seed, dist.rank, dist.world_size
    )
    scans = TrainingScans(
        train_sets,
        projection,
        seed=config.seed,
        point_samples=config.data.point_samples if model.input_spec.point_head else 0,
        cache_dir=config.data.cache_dir,
        augmentation=config.augmentation,
        weight_classes=weight_classes,
    )
    loader = DataLoader(
        _Guarded(scans, "training scan"),
        batch_size=config.batch_size,
        sampler=sampler,
        num_workers=config.data.workers,
        collate_fn=_collate_guarded,
        pin_memory=device.type == "cuda",
        persistent_workers=False,
    )
    return Run(
        config=config,
        device=device,
        dist=dist,
        taxonomy=taxonomy,
        train_sets=train_sets,
        val_sets=val_sets,
        sensors=sensors,
        model_name=model_name,
        model_kwargs=model_kwargs,
        model=model,
        projection=projection,
        statistics=statistics,
        loss_fn=loss_fn,
        optimizer=optimizer,
        scheduler=_scheduler(config, optimizer),
        scaler=torch.amp.GradScaler("cuda", enabled=amp),
        sampler=sampler,
        loader=loader,
        amp=amp,
        amp_note=amp_note,
        init_note=init_note,
        weight_classes=weight_classes,
    )


def _model_and_projection(
    config: TrainConfig, taxonomy: Taxonomy, sensors: tuple[str, ...], checkpoint: dict[str, Any] | None
) -> tuple[str, dict[str, Any], torch.nn.Module, Projection]:
    """The network (registry name, kwargs, module; one output channel per class of ``taxonomy``) and the
    projection that feeds it."""
    from sphnet.data.sensors import list_sensors, load_sensor
    from sphnet.models import create_model, model_entry

    entry = model_entry(config.model.name)
    options = dataclasses.asdict(config.projection)
    if options.pop("kind") not in ("auto", entry.input_kind):
        raise ConfigError(
            f"config key 'projection.kind': model '{entry.name}' takes a {entry.input_kind} input, "
            f"got {config.projection.kind!r}"
        )
    kind = projection_type(entry.input_kind)
    kwargs = dict(config.model.kwargs)
    classes = taxonomy.num_classes
    if kwargs.get("num_classes", classes) != classes:
        raise ConfigError(
            f"config key 'model.kwargs.num_classes': the taxonomy '{taxonomy.name}' has {classes} classes "
            f"(incl. ignore), got {kwargs['num_classes']}; leave it out (it is set from 'taxonomy')"
        )
    kwargs["num_classes"] = classes
    kwargs.setdefault("in_channels", kind.channels_for(options))
    model = create_model(entry.name, **kwargs)
    if checkpoint is not None:
        projection = projection_from_dict(checkpoint["projection"])
    else:
        known = set(list_sensors())
        profiles = [load_sensor(name) for name in sensors if name in known]
        projection = kind.from_options(options, model.input_spec, profiles)
    projection.check_input_spec(model.input_spec)
    return entry.name, kwargs, model, projection


def _initial_weights(
    init: str, model_name: str, model: torch.nn.Module, projection: Projection, taxonomy: Taxonomy
) -> tuple[RangeNormalization | None, str]:
    """Load the weights of ``init`` (a checkpoint path or bundled model name) into ``model`` for a fine-tune.

    Tensors the checkpoint lacks keep their initialisation (layers the config's kwargs add, such as
    ``context`` layers); another model, taxonomy (class names) or projection (kind, bandwidth, channels), a
    tensor only the checkpoint has or one of another shape is a ConfigError naming ``model.init``. Returns
    the checkpoint's range normalisation and the start-up line.
    """
    from sphnet.weights import resolve_weights

    path = resolve_weights(init)
    ckpt = load_checkpoint(path)
    key = f"config key 'model.init' ({path})"
    theirs = ckpt["model"]["name"]
    if theirs != model_name:
        raise ConfigError(f"{key}: holds a {theirs} model, the config trains {model_name}")
    classes = list(taxonomy_from_checkpoint(ckpt).class_names)
    if classes != list(taxonomy.class_names):
        raise ConfigError(
            f"{key}: its model predicts the classes {classes}, the config's taxonomy '{taxonomy.name}' has "
            f"{list(taxonomy.class_names)}"
        )
    ours, given = projection.to_dict(), projection_from_dict(ckpt["projection"]).to_dict()
    for field_name in sorted(set(ours) | set(given)):
        if field_name in ("normalization", "max_range", "max_label_range"):
            continue  # how inputs are scaled and labelled: a fine-tune may change these
        if ours.get(field_name) != given.get(field_name):
            raise ConfigError(
                f"{key}: its weights read projection.{field_name} = {given.get(field_name)!r}, the config "
                f"gives {ours.get(field_name)!r}; set the config's to the checkpoint's"
            )
    own, state = model.state_dict(), ckpt["state_dict"]
    unexpected = [k for k in state if k not in own]
    shapes = [k for k in state if k in own and tuple(state[k].shape) != tuple(own[k].shape)]
    if unexpected or shapes:
        k = (unexpected or shapes)[0]
        what = "has no place in" if unexpected else f"is {list(state[k].shape)}, not {list(own[k].shape)}, in"
        raise ConfigError(
            f"{key}: {len(unexpected) + len(shapes)} tensor(s) do not fit, e.g. {k} {what} the model "
            f"{model_name} {ckpt['model'].get('kwargs', {})!r} (another preset or kwargs?)"
        )
    model.load_state_dict(state, strict=False)
    new = [k for k in own if k not in state]
    prefixes = sorted({k.split(".")[0] for k in new})
    added = f"{len(new)} new tensors ({', '.join(prefixes)}) initialised fresh" if new else "every tensor"
    norm = ckpt["projection"].get("normalization")
    start = RangeNormalization.from_dict(norm) if norm else None
    return start, f"weights of {path}; {added}"


def _check_resumable(
    checkpoint: dict[str, Any], model_name: str, config: TrainConfig, taxonomy: Taxonomy
) -> None:
    from sphnet.models import model_entry

    where = checkpoint.get("path", "checkpoint")
    spec = checkpoint["model"]
    stored = dict(spec.get("kwargs") or {})
    differs = {k: v for k, v in config.model.kwargs.items() if stored.get(k) != v}
    if model_entry(spec["name"]).name != model_name or differs:
        raise CheckpointError(
            f"{where}: holds model '{spec['name']}' with {stored}, the config asks for '{model_name}' "
            f"with {dict(config.model.kwargs)}"
        )
    stored = list((checkpoint.get("taxonomy") or {}).get("class_names", []))
    if stored != list(taxonomy.class_names):
        raise CheckpointError(
            f"{where}: trained for another taxonomy ({stored}), the config asks for '{taxonomy.name}'"
        )
    if checkpoint.get("training") is None:
        raise CheckpointError(f"{where}: holds no training state (weights only); cannot resume")
    _check_fixed_on_resume(checkpoint, config)


# what a resumed run takes from its checkpoint, not from the config: the projection (and its measured
# normalisation), the class weights measured at the start, the optimiser's kind and its schedule's kind
_FIXED_ON_RESUME = {
    "projection": "projection (the network was trained on its inputs)",
    "loss.class_weights": "class weights (measured when the run started)",
    "loss.own_weight_classes": "raw classes weighed apart (their weights were measured when the run started)",
    "optimizer.name": "optimiser and its state",
    "optimizer.schedule": "learning-rate schedule and its state",
}
_MISSING = object()


def _lookup(values: Any, dotted: str) -> Any:
    """``values[a][b]`` for ``"a.b"``; ``_MISSING`` where a part is absent."""
    for part in dotted.split("."):
        if not isinstance(values, dict) or part not in values:
            return _MISSING
        values = values[part]
    return values


def _yaml_value(value: Any) -> str:
    """``value`` as it would be written in a config (``null``, ``adamw``, ``[0.9, 0.999]``)."""
    text = yaml.safe_dump(value, default_flow_style=True).strip()
    return text.removesuffix("...").strip()


def _check_fixed_on_resume(checkpoint: dict[str, Any], config: TrainConfig) -> None:
    """ConfigError naming the first key of :data:`_FIXED_ON_RESUME` that the config sets otherwise than the
    run in the checkpoint did: a resumed run would silently keep the checkpoint's value."""
    stored = checkpoint.get("config")
    if not isinstance(stored, dict):
        return  # a checkpoint without its config (not written by the trainer): nothing to compare
    new = config_to_dict(config)
    for prefix, what in _FIXED_ON_RESUME.items():
        before, now = _lookup(stored, prefix), _lookup(new, prefix)
        pairs = (
            [(f"{prefix}.{k}", before.get(k, _MISSING), v) for k, v in now.items()]
            if isinstance(now, dict) and isinstance(before, dict)
            else [(prefix, before, now)]
        )
        for key, old, value in pairs:
            if old is not _MISSING and old != value:
                was, given = (_yaml_value(v) for v in (old, value))
                raise ConfigError(
                    f"config key '{key}': the run in {config.out_dir} was trained with {was}, the config "
                    f"gives {given}; a resumed run keeps its {what}: set it back to {was}, or start a new "
                    "run (another out_dir / --out)"
                )


def _statistics(
    config: TrainConfig,
    datasets: list[LidarDataset],
    projection: Projection,
    show: bool,
    start: RangeNormalization | None = None,
    weight_classes: WeightClasses | None = None,
) -> Statistics:
    """Labelled-cell counts and class weights (of the classes and ``weight_classes``), and the range
    normalisation unless the config fixes both ``projection.range_mean`` and ``range_std``, from the scans of
    epoch 0; a fine-tune keeps the normalisation ``start`` of the weights it starts from where the config
    leaves it open."""
    from sphnet._progress import Progress

    indices = epoch_subset([len(d) for d in datasets], config.data.scans_per_epoch, config.seed, 0)
    stats = ScanStatistics(datasets, projection, indices, weight_classes)
    loader = DataLoader(_Guarded(stats, "training scan"), batch_size=None, num_workers=config.data.workers)
    total = total_sq = 0.0
    cells = 0
    counts = torch.zeros(stats.num_classes, dtype=torch.int64)
    t0 = time.perf_counter()
    bar = Progress(loader, total=len(stats), desc="statistics", enabled=config.progress and show)
    for item in bar:
        if isinstance(item, ScanFailure):
            raise item.error()
        s, s2, n, c = item
        total += float(s)
        total_sq += float(s2)
        cells += int(n)
        counts += c
    normalization = None
    p = config.projection
    if p.range_mean is None or p.range_std is None:
        try:
            measured = start or RangeNormalization.from_moments(total, total_sq, cells)
        except ValueError as err:
            raise ConfigError(f"training data: {err}; set projection.range_mean and range_std") from None
        normalization = RangeNormalization(
            measured.mean if p.range_mean is None else p.range_mean,
            measured.std if p.range_std is None else p.range_std,
        )
    weights = None
    if weight_classes is not None:
        weights = weight_classes.weights(counts, config.loss.class_weights)
    elif config.loss.class_weights != "none":
        weights = [float(w) for w in class_weights(counts, config.loss.class_weights)]
    return Statistics(
        class_counts=[int(v) for v in counts],
        class_weights=weights,
        normalization=normalization,
        scans=len(stats),
        seconds=time.perf_counter() - t0,
    )


def _optimizer(config: TrainConfig, model: torch.nn.Module) -> torch.optim.Optimizer:
    o = config.optimizer
    if o.name == "sgd":
        return torch.optim.SGD(
            model.parameters(), lr=o.lr, momentum=o.momentum, nesterov=o.nesterov, weight_decay=o.weight_decay
        )
    return torch.optim.AdamW(
        model.parameters(), lr=o.lr, betas=(o.betas[0], o.betas[1]), weight_decay=o.weight_decay
    )


def _scheduler(config: TrainConfig, optimizer: torch.optim.Optimizer) -> torch.optim.lr_scheduler.LRScheduler:
    o = config.optimizer
    if o.schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=config.epochs, eta_min=o.min_lr)
    return torch.optim.lr_scheduler.ConstantLR(optimizer, factor=1.0, total_iters=0)


def _relay_cosine(scheduler: torch.optim.lr_scheduler.LRScheduler, epochs: int, force: bool = False) -> None:
    """A cosine schedule restored from a run of another length follows the new one from the epoch reached
    (lr_e = min_lr + (lr - min_lr)(1 + cos(pi e / E)) / 2 with the new E), instead of the old E: it would
    end at min_lr before the new last epoch and then rise again. A run of the same length is untouched,
    unless ``force`` (its lr or min_lr changed)."""
    if not isinstance(scheduler, torch.optim.lr_scheduler.CosineAnnealingLR):
        return
    if scheduler.T_max == epochs and not force:
        return
    scheduler.T_max = epochs
    e, low = scheduler.last_epoch, scheduler.eta_min
    for group, base in zip(scheduler.optimizer.param_groups, scheduler.base_lrs, strict=True):
        group["lr"] = low + (base - low) * (1 + math.cos(math.pi * e / epochs)) / 2


def optimizer_changes(config: TrainConfig, checkpoint: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """``key -> (stored, new)`` of the optimiser hyper-parameters (``optimizer.lr``, ``min_lr``,
    ``weight_decay``, ``momentum``, ``nesterov``, ``betas``; those the configured optimiser and schedule
    use) that ``config`` sets otherwise than the run saved in ``checkpoint``."""
    stored = _lookup(checkpoint.get("config"), "optimizer")
    if not isinstance(stored, dict):
        return {}
    o = config.optimizer
    names = ["lr", "weight_decay", *(["momentum", "nesterov"] if o.name == "sgd" else ["betas"])]
    if o.schedule == "cosine":
        names.append("min_lr")
    return {
        f"optimizer.{n}": (stored[n], getattr(o, n))
        for n in names
        if n in stored and stored[n] != getattr(o, n)
    }


def _apply_optimizer_config(run: Run, changes: dict[str, tuple[Any, Any]]) -> None:
    """Put the config's optimiser hyper-parameters into a restored optimiser and schedule (its moments and
    momentum buffers stay): a resumed run follows ``optimizer.lr`` etc. of its config from the epoch reached,
    with the schedule re-laid as if the run had had them from the start. Nothing is touched without
    ``changes``, so that a resumed run with the same config continues bit-identically."""
    if not changes:
        return
    o = run.config.optimizer
    for group in run.optimizer.param_groups:
        group["initial_lr"] = o.lr
        group["weight_decay"] = o.weight_decay
        if o.name == "sgd":
            group["momentum"], group["nesterov"] = o.momentum, o.nesterov
        else:
            group["betas"] = (o.betas[0], o.betas[1])
    scheduler = run.scheduler
    scheduler.base_lrs = [o.lr for _ in run.optimizer.param_groups]
    if isinstance(scheduler, torch.optim.lr_scheduler.CosineAnnealingLR):
        scheduler.eta_min = o.min_lr
        _relay_cosine(scheduler, run.config.epochs, force=True)
    else:
        for group in run.optimizer.param_groups:
            group["lr"] = o.lr


def restore(run: Run, checkpoint: dict[str, Any]) -> RunState:
    """Put a checkpoint's weights, optimiser, scheduler, scaler and RNG states into ``run``; its progress.

    A cosine schedule is re-laid over ``run.config.epochs`` when the run is resumed with another length,
    and optimiser hyper-parameters the config changes (:func:`optimizer_changes`) take effect.
    """
    training = checkpoint["training"]
    load_weights(run.model, checkpoint["state_dict"], where=str(checkpoint.get("path", "checkpoint")))
    run.optimizer.load_state_dict(training["optimizer"])
    run.scheduler.load_state_dict(training["scheduler"])
    _apply_optimizer_config(run, optimizer_changes(run.config, checkpoint))
    _relay_cosine(run.scheduler, run.config.epochs)
    if training.get("scaler"):
        run.scaler.load_state_dict(training["scaler"])
    _set_rng_state(training["rng"])
    return RunState(
        epoch=int(training["epoch"]),
        step=int(training["step"]),
        best_miou=training.get("best_miou"),
        metrics=checkpoint.get("metrics"),
        skipped_steps=int(training.get("skipped_steps", 0)),
    )


def _started_here(out_dir: Path) -> bool:
    """``out_dir`` holds the start of a training run (its config.yaml and log.csv) but no checkpoint."""
    return all((out_dir / name).is_file() for name in ("config.yaml", "log.csv"))


class _CsvLog:
    """Append-only CSV with a fixed header; on resume rows of epochs not yet checkpointed are dropped, and
    the columns of the earlier log that this run does not fill (validation sets no longer configured) stay,
    with their values."""

    def __init__(self, path: Path, columns: list[str], keep_before_epoch: int | None) -> None:
        self.path = path
        rows: list[dict[str, str]] = []
        if keep_before_epoch is not None and path.is_file():
            with path.open(newline="") as fh:
                reader = csv.DictReader(fh)
                rows = [
                    r for r in reader if r.get("epoch", "").isdigit() and int(r["epoch"]) < keep_before_epoch
                ]
                if rows:
                    columns = [*columns, *(c for c in reader.fieldnames or () if c not in columns)]
        self.columns = columns
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        with atomic_open(path, "w") as fh:
            fh.write(text.getvalue())

    def _line(self, row: dict[str, Any]) -> str:
        text = io.StringIO()
        csv.DictWriter(text, fieldnames=self.columns, extrasaction="ignore").writerow(
            {k: ("" if v is None else v) for k, v in row.items()}
        )
        return text.getvalue()

    def write(self, row: dict[str, Any], files: AtomicFiles | None = None) -> None:
        """Append ``row``; with ``files``, the whole log with the row goes into that commit instead."""
        if files is None:
            with self.path.open("a", newline="") as fh:
                fh.write(self._line(row))
            return
        with files.open(self.path, "wb") as fh:
            fh.write(self.path.read_bytes() + self._line(row).encode())


class Trainer:
    """A run (:func:`build_run`), restored from ``OUT_DIR/last.pt`` when resuming, and its loop (:meth:`fit`).

    Args:
        config: the resolved training config.
        resume: continue from ``OUT_DIR/last.pt`` (model, optimiser, scheduler, scaler, RNG, epoch).
        print_fn: where start-up and epoch lines go (rank 0 only); None silences them.
    """

    def __init__(self, config: TrainConfig, resume: bool = False, print_fn: PrintFn | None = print) -> None:
        self.out_dir = Path(config.out_dir)
        self.resume = resume
        self.started = time.perf_counter()
        self.tensorboard = None
        self._held = contextlib.ExitStack()  # the run folder's lock, released by close()
        self._lock: FolderLock | None = None
        try:
            self._start(config, print_fn)
        except BaseException:
            self._held.close()
            raise

    def _start(self, config: TrainConfig, print_fn: PrintFn | None) -> None:
        resume = self.resume
        if os.environ.get("RANK", "0") == "0":  # the process that writes (torchrun's rank 0, or the only one)
            check_output_folder(self.out_dir)
            self._lock = self._held.enter_context(folder_lock(self.out_dir, "sphnet train"))
            recover_folder(self.out_dir)  # finish a half-committed epoch end, delete dead temporaries
        last = self.out_dir / "last.pt"
        checkpoint = None
        self._notes: list[str] = []  # what a resume changes, shown at start-up
        if resume and not last.is_file() and _started_here(self.out_dir):
            # stopped in its first epoch, before any checkpoint: resuming is starting again
            self._notes.append("no checkpoint yet (the run stopped in its first epoch): starting at epoch 0")
        elif resume:
            if not last.is_file():
                raise CheckpointError(f"{last}: nothing to resume (no last.pt in the run folder)")
            checkpoint = load_checkpoint(last)
            self._notes += [
                f"{key} {old!r} -> {new!r} from epoch {int(checkpoint['training']['epoch']) + 1}"
                if isinstance(checkpoint.get("training"), dict)
                else f"{key} {old!r} -> {new!r}"
                for key, (old, new) in optimizer_changes(config, checkpoint).items()
            ]
        elif last.exists():
            raise ConfigError(
                f"run folder {self.out_dir} holds a checkpoint already (last.pt); pass --resume to "
                "continue it or choose another out_dir / --out"
            )
        self.run = build_run(config, checkpoint)
        self.state = restore(self.run, checkpoint) if checkpoint is not None else RunState()
        run = self.run
        self.print: PrintFn = print_fn if (print_fn is not None and run.dist.is_main) else (lambda _s: None)
        self.tensorboard = self._tensorboard()  # fails early when the package is missing
        if run.dist.enabled:
            ids = [run.device.index] if run.device.type == "cuda" else None
            self.model: torch.nn.Module = torch.nn.parallel.DistributedDataParallel(run.model, device_ids=ids)
        else:
            self.model = run.model
        if run.dist.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            save_config(config, self.out_dir / "config.yaml")
            if self._lock is not None:
                self._lock.keep()
            self.log = _CsvLog(
                self.out_dir / "log.csv",
                self._log_columns(),
                keep_before_epoch=self.state.epoch if resume else None,
            )
        self._print_startup()

    @property
    def config(self) -> TrainConfig:
        return self.run.config

    # --- set-up -------------------------------------------------------------------------------------------

    def _tensorboard(self) -> Any:
        if not (self.config.tensorboard and self.run.dist.is_main):
            return None
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise OptionalDependencyError(
                "tensorboard", "tensorboard", "TensorBoard logging (config key 'tensorboard: true')"
            ) from None
        return SummaryWriter(log_dir=str(self.out_dir / "tensorboard"))

    def _log_columns(self) -> list[str]:
        cols = ["phase", "epoch", "step", *_LOSS_PARTS, "lr", "seconds"]
        for label, _ in self.run.val_sets:
            cols += [f"{label}/point_miou", f"{label}/point_accuracy", f"{label}/cell_miou"]
        if self.run.val_sets:
            cols += ["overall/point_miou", "overall/cell_miou"]
        return cols

    def _print_startup(self) -> None:
        run, cfg = self.run, self.config
        n_params = sum(p.numel() for p in run.model.parameters())
        per_epoch = len(epoch_subset([len(d) for d in run.train_sets], cfg.data.scans_per_epoch, cfg.seed, 0))
        micro = math.ceil(per_epoch / run.dist.world_size / cfg.batch_size)
        steps = math.ceil(micro / cfg.grad_accumulation)
        self.print(
            f"sphnet train: {self.out_dir}  (resume from epoch {self.state.epoch})"
            if self.resume
            else f"sphnet train: {self.out_dir}"
        )
        for note in self._notes:
            self.print(f"  resume: {note}")
        if run.init_note is not None:
            self.print(f"  init: {run.init_note}")
        self.print(
            f"  device {run.device}, processes {run.dist.world_size}, "
            f"AMP {'on' if run.amp else 'off'}{run.amp_note}, "
            f"workers {cfg.data.workers}, seed {cfg.seed}"
        )
        self.print(f"  model {run.model_name} {run.model_kwargs}: {n_params:,} parameters")
        self.print(f"  taxonomy {run.taxonomy.name}: {', '.join(run.taxonomy.class_names[1:])}")
        self.print(f"  projection {run.projection.to_dict()}")
        for d, ds in zip(cfg.data.train, run.train_sets, strict=True):
            take = len(ds) if cfg.data.scans_per_epoch is None else min(cfg.data.scans_per_epoch, len(ds))
            self.print(f"  train {dataset_label(d)}: {take} of {len(ds)} scans per epoch")
        if run.sensors:
            self.print(f"  training sensors: {', '.join(run.sensors)}")
        for label, ds in run.val_sets:
            n = len(ds) if cfg.data.val_scans is None else min(cfg.data.val_scans, len(ds))
            self.print(f"  val {label}: {n} scans")
        self.print(
            f"  {per_epoch} scans per epoch -> {steps} optimiser steps of {cfg.batch_size} x "
            f"{cfg.grad_accumulation} x {run.dist.world_size} = "
            f"{cfg.batch_size * cfg.grad_accumulation * run.dist.world_size} scans, {cfg.epochs} epochs"
        )
        o = cfg.optimizer
        self.print(
            f"  optimiser {o.name} lr {o.lr:g} ({o.schedule} per epoch), weight decay {o.weight_decay:g}"
            + (f", momentum {o.momentum:g}{' nesterov' if o.nesterov else ''}" if o.name == "sgd" else "")
        )
        stats = run.statistics
        if stats.scans:
            self.print(f"  statistics over {stats.scans} scans in {stats.seconds:.1f} s")
        names = run.taxonomy.class_names[1:]
        if run.weight_classes is not None:
            w = run.weight_classes
            names += tuple(
                f"{n} ({run.taxonomy.class_names[c]})" for n, c in zip(w.names, w.classes, strict=True)
            )
        counts = ", ".join(f"{n} {c}" for n, c in zip(names, stats.class_counts[1:], strict=True))
        self.print(f"  labelled cells: {counts} (ignore/empty: {stats.class_counts[0]})")
        weights = (
            "none"
            if stats.class_weights is None
            else ", ".join(f"{n} {w:.3g}" for n, w in zip(names, stats.class_weights[1:], strict=True))
        )
        focal = f", focal gamma {cfg.loss.focal_gamma:g}" if cfg.loss.focal_gamma else ""
        self.print(
            f"  class weights ({cfg.loss.class_weights}): {weights}; lovasz weight "
            f"{cfg.loss.lovasz_weight:g}{focal}"
        )
        cache = cfg.data.cache_dir
        self.print(
            f"  augmentation: {describe_augmentation(cfg.augmentation)}; cache "
            f"{cache if cache and not is_random(cfg.augmentation) else 'off'}"
        )

    # --- training -----------------------------------------------------------------------------------------

    def _autocast(self) -> contextlib.AbstractContextManager:
        if self.run.amp:
            return torch.autocast(device_type="cuda", dtype=torch.float16)
        return contextlib.nullcontext()

    def train_epoch(self) -> dict[str, float]:
        """One epoch over this process's share of the epoch's subset; returns mean loss parts and seconds.

        An optimiser step whose loss or gradient is not finite is not applied: it is skipped while the run
        has skipped fewer than ``skip_nonfinite_steps``, else TrainingDivergedError names where it happened.
        """
        from sphnet._progress import Progress

        run, cfg, state = self.run, self.config, self.state
        self.model.train()
        run.sampler.set_epoch(state.epoch)
        accum = cfg.grad_accumulation
        n_micro = len(run.loader)
        sums = dict.fromkeys(_LOSS_PARTS, 0.0)
        window = dict.fromkeys(sums, 0.0)
        window_n = applied = 0
        pending: list[dict[str, float]] = []  # loss parts of the micro-batches of the step being built
        stats: list[tuple[torch.Tensor, torch.Tensor]] | None = None  # normalisation statistics before it
        t0 = time.perf_counter()
        bar = Progress(
            run.loader,
            total=n_micro,
            desc=f"epoch {state.epoch + 1}/{cfg.epochs}",
            unit="batch",
            enabled=cfg.progress and run.dist.is_main,
        )
        run.optimizer.zero_grad(set_to_none=True)
        try:
            for i, batch in enumerate(bar):
                if isinstance(batch, ScanFailure):
                    raise batch.error()
                boundary = (i + 1) % accum == 0 or i + 1 == n_micro
                if not pending and cfg.skip_nonfinite_steps:
                    stats = _running_statistics(run.model)
                sync = contextlib.nullcontext() if boundary or not run.dist.enabled else self.model.no_sync()
                with sync:
                    with self._autocast():
                        loss, values = self._loss(batch.to(run.device))
                    run.scaler.scale(loss / accum).backward()
                pending.append(values)
                if not boundary:
                    continue
                if not self._step_is_finite(pending, i, n_micro):
                    # the forward passes of a skipped step updated the running statistics: undo that too
                    for live, before in stats or ():
                        live.copy_(before)
                    run.optimizer.zero_grad(set_to_none=True)
                    pending = []
                    continue
                for part in pending:  # summed micro-batch by micro-batch, as the logged means always were
                    for k, v in part.items():
                        sums[k] += v
                        window[k] += v
                    window_n += 1
                applied += len(pending)
                pending = []
                run.scaler.step(run.optimizer)
                run.scaler.update()
                run.optimizer.zero_grad(set_to_none=True)
                state.step += 1
                bar.set_postfix(loss=f"{values['loss']:.4f}")
                if state.step % cfg.log_every == 0 and run.dist.is_main:
                    self._log_row("train", {k: v / window_n for k, v in window.items()})
                    window = dict.fromkeys(window, 0.0)
                    window_n = 0
        finally:
            bar.close()
        n = max(applied, 1)
        return {**{k: v / n for k, v in sums.items()}, "seconds": time.perf_counter() - t0}

    def _step_is_finite(self, pending: list[dict[str, float]], batch: int, n_micro: int) -> bool:
        """Whether the optimiser step built from ``pending`` may be applied (finite loss and gradients; with
        mixed precision the grad scaler skips infinite gradients itself). Every process decides alike.

        Raises:
            TrainingDivergedError: a non-finite step when ``skip_nonfinite_steps`` are used up.
        """
        run, cfg, state = self.run, self.config, self.state
        loss_ok = all(math.isfinite(v["loss"]) for v in pending)
        grads_ok = True
        if loss_ok and not run.amp:
            grads = [p.grad for p in run.model.parameters() if p.grad is not None]
            grads_ok = not grads or bool(torch.stack([torch.isfinite(g).all() for g in grads]).all())
        ok = loss_ok and grads_ok
        if run.dist.enabled:
            flag = torch.tensor([0.0 if ok else 1.0], device=run.device)
            torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
            ok = bool(flag.item() == 0.0)
        if ok:
            return True
        state.skipped_steps += 1
        what = "loss" if not loss_ok else "gradient"
        where = (
            f"epoch {state.epoch + 1} of {cfg.epochs}, optimiser step {state.step + 1} (batch {batch + 1} of "
            f"{n_micro} of the epoch)"
        )
        if state.skipped_steps > cfg.skip_nonfinite_steps:
            kept = f"last.pt holds epoch {state.epoch}" if state.epoch else "no checkpoint was written"
            raise TrainingDivergedError(
                f"{self.out_dir}: training diverged: non-finite {what} in {where}; {kept}. Lower "
                f"optimizer.lr (now {run.optimizer.param_groups[0]['lr']:g}), check the training data, or "
                f"let skip_nonfinite_steps (now {cfg.skip_nonfinite_steps}) skip a few such steps"
            )
        self.print(
            f"  skipped {where}: non-finite {what} ({state.skipped_steps} of {cfg.skip_nonfinite_steps} "
            "such steps allowed)"
        )
        return False

    def _loss(self, batch: TrainingBatch) -> tuple[torch.Tensor, dict[str, float]]:
        """Loss of one batch: the cells' CE + Lovasz, plus ``loss.point_weight`` times a point head's."""
        loss_fn = self.run.loss_fn
        if batch.points is None:
            loss, parts = loss_fn(self.model(batch.input), batch.target)
            point_loss = torch.zeros(())
        else:
            logits, point_logits = self.model(batch.input, batch.points)
            loss, parts = loss_fn(logits, batch.target)
            # the same loss on the points: logits [M, K] as a [1, K, M, 1] image
            point_loss, _ = loss_fn(point_logits.T[None, :, :, None], batch.point_target[None, :, None])
            loss = loss + self.config.loss.point_weight * point_loss
        values = {
            "loss": float(loss.detach()),
            "cross_entropy": float(parts["cross_entropy"]),
            "lovasz": float(parts["lovasz"]),
            "point_loss": float(point_loss.detach()),
        }
        return loss, values

    def _log_row(
        self,
        phase: str,
        values: dict[str, Any],
        epoch: int | None = None,
        lr: float | None = None,
        files: AtomicFiles | None = None,
    ) -> None:
        """One CSV (and TensorBoard) row; ``epoch`` is 0-based (default: the running epoch); with
        ``files`` the CSV row is part of that commit."""
        lr = self.run.optimizer.param_groups[0]["lr"] if lr is None else lr
        row = {
            "phase": phase,
            "epoch": self.state.epoch if epoch is None else epoch,
            "step": self.state.step,
            "lr": lr,
            "seconds": round(time.perf_counter() - self.started, 3),
            **values,
        }
        self.log.write(row, files)
        if self.tensorboard is not None:
            for k, v in values.items():
                if isinstance(v, int | float) and not (isinstance(v, float) and math.isnan(v)):
                    self.tensorboard.add_scalar(f"{phase}/{k}", v, self.state.step)
            self.tensorboard.add_scalar("train/lr", lr, self.state.step)

    @torch.no_grad()
    def validate(self) -> dict[str, Any] | None:
        """Point and cell metrics of every validation dataset (run on rank 0 only); None without val data."""
        from sphnet.inference import Segmenter

        run, cfg = self.run, self.config
        if not run.val_sets:
            return None
        was_training = run.model.training
        decoder = cfg.validation.decoder or ("head" if run.model.input_spec.point_head else "cell")
        segmenter = Segmenter(
            run.model, run.projection, device=run.device, decoder=decoder, taxonomy=run.taxonomy
        )
        metrics = SegmentationMetrics.of(run.taxonomy)
        for index, (label, dataset) in enumerate(run.val_sets):
            count = len(dataset) if cfg.data.val_scans is None else min(cfg.data.val_scans, len(dataset))
            samples = DataLoader(
                _Guarded(torch.utils.data.Subset(dataset, range(count)), f"validation scan of {label}"),
                batch_size=None,
                num_workers=cfg.data.workers,
                collate_fn=_as_is,
            )
            progress = f"val {label}" if cfg.progress else None
            loop = ScoreLoop()
            for _ in score(
                segmenter,
                samples,
                metrics,
                lambda _s, label=label: label,
                loop=loop,
                progress=progress,
                total=count,
            ):
                pass
            if loop.scans == 0:
                raise _unlabelled_error(
                    label, f"data.val.{index}", str(dataset.root), f"none of its {count} scans has labels"
                )
        run.model.train(was_training)
        return metrics.report()

    def _checkpoint_parts(self) -> dict[str, Any]:
        run, state = self.run, self.state
        return {
            "model": {"name": run.model_name, "kwargs": run.model_kwargs},
            "state_dict": run.model.state_dict(),
            "projection": run.projection.to_dict(),
            "taxonomy": run.taxonomy,
            "sensors": list(run.sensors),
            "config": config_to_dict(self.config),
            "metrics": state.metrics,
            "training": {
                "epoch": state.epoch,
                "step": state.step,
                "optimizer": run.optimizer.state_dict(),
                "scheduler": run.scheduler.state_dict(),
                "scaler": run.scaler.state_dict(),
                "rng": _rng_state(),
                "class_counts": run.statistics.class_counts,
                "class_weights": run.statistics.class_weights,
                "best_miou": state.best_miou,
                "world_size": run.dist.world_size,
                "skipped_steps": state.skipped_steps,
            },
        }

    def fit(self, stop_after: int | None = None) -> RunSummary:
        """Train until ``config.epochs`` (at most ``stop_after`` epochs in this call); returns a summary."""
        run, cfg, state = self.run, self.config, self.state
        history: list[dict[str, Any]] = []
        done_here = 0
        try:
            while state.epoch < cfg.epochs and (stop_after is None or done_here < stop_after):
                parts = self.train_epoch()
                lr = run.optimizer.param_groups[0]["lr"]
                run.scheduler.step()
                state.epoch += 1
                done_here += 1
                self._check_weights(lr)  # on every process (they hold the same weights): all stop alike
                validate_now = state.epoch % cfg.validation.every == 0 or state.epoch == cfg.epochs
                report = self.validate() if run.dist.is_main and validate_now else None
                run.dist.barrier()
                improved = False
                val_summary: dict[str, Any] = {}
                if report is not None:
                    state.metrics = report
                    overall = report["overall"]["point"]["miou"]
                    improved = overall is not None and (state.best_miou is None or overall > state.best_miou)
                    if improved:
                        state.best_miou = overall
                    val_summary = {
                        label: report["groups"][label]["point"]["miou"] for label, _ in run.val_sets
                    }
                if run.dist.is_main:
                    self._end_epoch(parts, report, lr, improved)
                    shown = ", ".join(f"{k} {_pct(v)}" for k, v in val_summary.items())
                    self.print(
                        f"epoch {state.epoch}/{cfg.epochs}: loss {parts['loss']:.4f} lr {lr:.3g} "
                        f"({parts['seconds']:.1f} s)" + (f"; val point mIoU {shown}" if shown else "")
                    )
                history.append(
                    {"epoch": state.epoch, "step": state.step, "lr": lr, **parts, "val": val_summary}
                )
                run.dist.barrier()
        finally:
            if self.tensorboard is not None:
                self.tensorboard.flush()
        best = self.out_dir / "best.pt"
        return RunSummary(
            out_dir=self.out_dir,
            epochs=state.epoch,
            steps=state.step,
            last_checkpoint=self.out_dir / "last.pt",
            best_checkpoint=best if best.is_file() else None,
            best_miou=state.best_miou,
            history=history,
            metrics=state.metrics,
        )

    def _end_epoch(
        self, parts: dict[str, float], report: dict[str, Any] | None, lr: float, improved: bool
    ) -> None:
        """Commit ``last.pt``, ``best.pt`` (when improved), ``metrics.json`` and the epoch's log row as one
        unit: all of them, or (interrupted before the commit) none, and ``resume`` repeats the epoch."""
        state = self.state
        parts_ckpt = self._checkpoint_parts()
        with atomic_files() as files:
            save_checkpoint(files.temporary(self.out_dir / "last.pt"), **parts_ckpt)
            if improved:
                save_checkpoint(files.temporary(self.out_dir / "best.pt"), **parts_ckpt)
            if report is not None:
                with files.open(self.out_dir / "metrics.json", "w") as fh:
                    json.dump({"epoch": state.epoch, **report}, fh, indent=1)
            self._log_epoch(parts, report, lr, files)

    def _check_weights(self, lr: float) -> None:
        """TrainingDivergedError when a weight or running statistic is not finite at the end of an epoch
        (an update can overflow with finite gradients); nothing of that epoch is written then."""
        state = self.state
        weights = [(n, w) for n, w in self.run.model.state_dict().items() if w.is_floating_point()]
        bad = next((name for name, w in weights if not bool(torch.isfinite(w).all())), None)
        if bad is not None:
            raise TrainingDivergedError(
                f"{self.out_dir}: training diverged: the weights ({bad}) are not finite after epoch "
                f"{state.epoch} of {self.config.epochs}, step {state.step}; nothing of that epoch was "
                f"written. Lower optimizer.lr (now {lr:g})"
            )

    def _log_epoch(
        self, parts: dict[str, float], report: dict[str, Any] | None, lr: float, files: AtomicFiles
    ) -> None:
        values: dict[str, Any] = {k: parts[k] for k in _LOSS_PARTS}
        if report is not None:
            for label, _ in self.run.val_sets:
                g = report["groups"][label]
                values[f"{label}/point_miou"] = g["point"]["miou"]
                values[f"{label}/point_accuracy"] = g["point"]["accuracy"]
                values[f"{label}/cell_miou"] = g["cell"]["miou"]
            values["overall/point_miou"] = report["overall"]["point"]["miou"]
            values["overall/cell_miou"] = report["overall"]["cell"]["miou"]
        self._log_row("epoch", values, epoch=self.state.epoch - 1, lr=lr, files=files)

    def close(self) -> None:
        """Release the TensorBoard writer, a process group this trainer created and the run folder."""
        if self.tensorboard is not None:
            self.tensorboard.close()
            self.tensorboard = None
        self.run.dist.close()
        self._held.close()


@torch.no_grad()
def _running_statistics(model: torch.nn.Module) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(buffer, copy) of every running statistic of the normalisation layers (BatchNorm's mean, variance
    and count): what a forward pass in training mode changes besides the gradients."""
    saved = []
    for module in model.modules():
        if getattr(module, "track_running_stats", False):
            for name in ("running_mean", "running_var", "num_batches_tracked"):
                buffer = getattr(module, name, None)
                if isinstance(buffer, torch.Tensor):
                    saved.append((buffer, buffer.clone()))
    return saved


def _as_is(sample: Any) -> Any:
    return sample


class _Guarded(torch.utils.data.Dataset):
    """``dataset[i]``, or the :class:`ScanFailure` of a scan that cannot be read: a DataLoader worker hands
    it over as a value (re-raised in the main process as one line), where the error itself would come
    back as a RuntimeError holding the worker's traceback."""

    def __init__(self, dataset: Any, what: str) -> None:
        self.dataset = dataset
        self.what = what

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: Any) -> Any:
        try:
            return self.dataset[index]
        except SCAN_ERRORS as err:
            return ScanFailure.from_error(err, f"{self.what} {index}")


def _collate_guarded(items: list[Any]) -> TrainingBatch | ScanFailure:
    """:func:`collate_scans`, or the first failure among the items."""
    failure = next((item for item in items if isinstance(item, ScanFailure)), None)
    return failure if failure is not None else collate_scans(items)


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}%"


def train(config: TrainConfig, resume: bool = False, print_fn: PrintFn | None = print) -> RunSummary:
    """Train ``config`` (see :class:`Trainer`); ``resume`` continues ``OUT_DIR/last.pt``."""
    trainer = Trainer(config, resume=resume, print_fn=print_fn)
    try:
        return trainer.fit()
    finally:
        trainer.close()
