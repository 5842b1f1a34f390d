"""The trainer: ``train(config) -> RunSummary`` (or ``Trainer(config).fit()``).

One epoch = N random scans of every training dataset (``data.scans_per_epoch``), shuffled together;
inputs are projected on the fly (optionally rotated first, optionally cached on disk); the loss is the
class-weighted cross-entropy plus Lovasz-softmax on the grid cells / pixels
(:class:`sphnet.training.losses.SegmentationLoss`), with class weights from the labelled-cell counts of the
first epoch's scans. After every epoch each validation dataset is evaluated per point (after
back-projection, :func:`sphnet.training.inputs.decode`) and per cell, and the run folder receives::

    OUT_DIR/config.yaml   resolved config        OUT_DIR/last.pt  checkpoint after the latest epoch
    OUT_DIR/log.csv       one row per log step    OUT_DIR/best.pt  best overall validation point mIoU
    OUT_DIR/metrics.json  latest validation       OUT_DIR/tensorboard/  (tensorboard: true)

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
import io
import json
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader

from sphnet._io import atomic_open
from sphnet.data.datasets import LidarDataset, open_dataset
from sphnet.data.taxonomy import CLASS_NAMES, NUM_CLASSES
from sphnet.errors import CheckpointError, ConfigError, OptionalDependencyError
from sphnet.projection import RangeNormalization, RangeProjection, SphericalProjection
from sphnet.training._data import (
    EpochSubsetSampler,
    ScanStatistics,
    TrainingScans,
    ValidationScans,
    collate_list,
    collate_pairs,
    epoch_subset,
)
from sphnet.training._distributed import DistributedContext, init_distributed
from sphnet.training.checkpoint import (
    load_checkpoint,
    load_weights,
    plain,
    projection_from_dict,
    projection_to_dict,
    save_checkpoint,
)
from sphnet.training.config import DatasetConfig, TrainConfig, config_to_dict, dataset_label, save_config
from sphnet.training.inputs import Projection, decode

__all__ = ["RunSummary", "Trainer", "dataset_label", "select_device", "train"]

PrintFn = Callable[[str], None]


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


def select_device(name: str, local_rank: int = 0) -> torch.device:
    """``auto``: cuda (cuda:LOCAL_RANK under torchrun) if available, else cpu; else ``torch.device(name)``.

    Raises ConfigError for unknown names or CUDA requested without CUDA."""
    if name == "auto":
        return torch.device("cuda", local_rank) if torch.cuda.is_available() else torch.device("cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"config key 'device': expected auto, cpu, cuda or cuda:N, got {name!r}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(f"config key 'device': {name!r} requested but CUDA is not available")
        if device.index is None:
            device = torch.device("cuda", local_rank)
    elif device.type != "cpu":
        raise ConfigError(f"config key 'device': expected auto, cpu, cuda or cuda:N, got {name!r}")
    return device


def _open(ds: DatasetConfig) -> LidarDataset:
    kwargs: dict[str, Any] = {}
    if ds.sequences is not None:
        kwargs["sequences"] = "all" if ds.sequences == ["all"] else list(ds.sequences)
    if ds.label_map is not None:
        kwargs["label_map"] = ds.label_map
    dataset = open_dataset(ds.name, ds.root, ds.split, **kwargs)
    if len(dataset) == 0:
        raise ConfigError(f"dataset '{dataset_label(ds)}' at {ds.root}: no scans found")
    return dataset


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


def _unwrap(model: torch.nn.Module) -> torch.nn.Module:
    return model.module if isinstance(model, torch.nn.parallel.DistributedDataParallel) else model


class _CsvLog:
    """Append-only CSV with a fixed header; on resume rows of epochs not yet checkpointed are dropped."""

    def __init__(self, path: Path, columns: list[str], keep_before_epoch: int | None) -> None:
        self.path = path
        self.columns = columns
        rows: list[dict[str, str]] = []
        if keep_before_epoch is not None and path.is_file():
            with path.open(newline="") as fh:
                rows = [
                    r
                    for r in csv.DictReader(fh)
                    if r.get("epoch", "").isdigit() and int(r["epoch"]) < keep_before_epoch
                ]
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        with atomic_open(path, "w") as fh:
            fh.write(text.getvalue())

    def write(self, row: dict[str, Any]) -> None:
        with self.path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.columns, extrasaction="ignore").writerow(
                {k: ("" if v is None else v) for k, v in row.items()}
            )


class Trainer:
    """Sets up model, data, optimiser and run folder from a :class:`TrainConfig`; :meth:`fit` trains.

    Args:
        config: the resolved training config.
        resume: continue from ``OUT_DIR/last.pt`` (model, optimiser, scheduler, scaler, RNG, epoch).
        print_fn: where start-up and epoch lines go (rank 0 only); None silences them.
    """

    def __init__(self, config: TrainConfig, resume: bool = False, print_fn: PrintFn | None = print) -> None:
        config.validate()
        self.config = config
        self.resume = resume
        self.out_dir = Path(config.out_dir)
        requested = select_device(config.device)
        self.dist: DistributedContext = init_distributed(requested.type)
        self.device = select_device(config.device, self.dist.local_rank) if self.dist.enabled else requested
        self.print: PrintFn = (
            (print_fn if print_fn is not None else (lambda _s: None))
            if self.dist.is_main
            else (lambda _s: None)
        )
        self.started = time.perf_counter()

        last = self.out_dir / "last.pt"
        ckpt = None
        if resume:
            if not last.is_file():
                raise CheckpointError(f"{last}: nothing to resume (no last.pt in the run folder)")
            ckpt = load_checkpoint(last)
        elif last.exists():
            raise ConfigError(
                f"run folder {self.out_dir} holds a checkpoint already (last.pt); pass --resume to "
                "continue it or choose another out_dir / --out"
            )

        if config.threads is not None:
            torch.set_num_threads(config.threads)
        self.tensorboard = self._tensorboard()  # fails early when the package is missing
        _seed_all(config.seed)
        self.train_sets = [_open(d) for d in config.data.train]
        for entry, dataset in zip(config.data.train, self.train_sets, strict=True):
            entry.sensors = list(dataset.sensors())  # recorded in config.yaml and the checkpoints
        self.val_sets = [(dataset_label(d), _open(d)) for d in config.data.val]
        self.model_name, self.model_kwargs, model = self._build_model()
        self.projection = self._projection(model, ckpt)
        # SphNet's FFTs run at non-power-of-two sizes (2b = 100, 80, ...), which cuFFT cannot do in float16,
        # so mixed precision is applied to the range-image models only
        sphere = isinstance(self.projection, SphericalProjection)
        self.amp = bool(config.amp and self.device.type == "cuda" and not sphere)
        self.amp_note = (
            ""
            if not (config.amp and self.device.type == "cuda" and sphere)
            else " (requested, but SphNet trains in float32: its FFT sizes are not powers of two)"
        )
        self.class_counts: list[int] | None = None
        self.class_weights: list[float] | None = None
        if ckpt is not None:
            self._check_resumable(ckpt)
            training = ckpt["training"] or {}
            self.class_counts = training.get("class_counts")
            self.class_weights = training.get("class_weights")
        self._statistics()  # fills what the checkpoint did not give: normalisation, counts, weights

        from sphnet.training.losses import SegmentationLoss

        model.to(self.device)
        self.loss_fn = SegmentationLoss(
            None if self.class_weights is None else torch.tensor(self.class_weights, dtype=torch.float32),
            lovasz_weight=config.loss.lovasz_weight,
        ).to(self.device)
        self.optimizer = self._optimizer(model)
        self.scheduler = self._scheduler()
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp)
        self.epoch = 0
        self.step = 0
        self.best_miou: float | None = None
        self.metrics: dict[str, Any] | None = None
        if ckpt is not None:
            load_weights(model, ckpt["state_dict"], where=str(last))
            training = ckpt["training"]
            if training is None:
                raise CheckpointError(f"{last}: holds no training state (weights only); cannot resume")
            self.optimizer.load_state_dict(training["optimizer"])
            self.scheduler.load_state_dict(training["scheduler"])
            if training.get("scaler"):
                self.scaler.load_state_dict(training["scaler"])
            self.epoch = int(training["epoch"])
            self.step = int(training["step"])
            self.best_miou = training.get("best_miou")
            self.metrics = ckpt.get("metrics")
            _set_rng_state(training["rng"])
        self.raw_model = model
        if self.dist.enabled:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.model: torch.nn.Module = torch.nn.parallel.DistributedDataParallel(model, device_ids=ids)
        else:
            self.model = model

        self.sampler = EpochSubsetSampler(
            [len(d) for d in self.train_sets],
            config.data.scans_per_epoch,
            config.seed,
            self.dist.rank,
            self.dist.world_size,
        )
        cache = config.data.cache_dir
        self.train_scans = TrainingScans(
            self.train_sets,
            self.projection,
            rotation=config.augmentation.rotation,
            seed=config.seed,
            cache_dir=cache,
        )
        self.loader = DataLoader(
            self.train_scans,
            batch_size=config.batch_size,
            sampler=self.sampler,
            num_workers=config.data.workers,
            collate_fn=collate_pairs,
            pin_memory=self.device.type == "cuda",
            persistent_workers=False,
        )
        if self.dist.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            save_config(config, self.out_dir / "config.yaml")
            self.log = _CsvLog(
                self.out_dir / "log.csv",
                self._log_columns(),
                keep_before_epoch=self.epoch if resume else None,
            )
        self._print_startup(cache)

    # --- set-up -------------------------------------------------------------------------------------------

    def _build_model(self) -> tuple[str, dict[str, Any], torch.nn.Module]:
        from sphnet.models import create_model
        from sphnet.models.baselines import RangeImageModel

        cfg = self.config
        kwargs = dict(cfg.model.kwargs)
        if kwargs.get("num_classes", NUM_CLASSES) != NUM_CLASSES:
            raise ConfigError(
                f"config key 'model.kwargs.num_classes': the taxonomy has {NUM_CLASSES} classes "
                f"(incl. ignore), got {kwargs['num_classes']}"
            )
        kwargs["num_classes"] = NUM_CLASSES
        model = create_model(cfg.model.name, **kwargs)
        if isinstance(model, RangeImageModel) and "in_channels" not in kwargs:
            kwargs["in_channels"] = len(cfg.projection.channels)
            torch.manual_seed(cfg.seed)
            model = create_model(cfg.model.name, **kwargs)
        kind = "range_image" if isinstance(model, RangeImageModel) else "sphere"
        if cfg.projection.kind not in ("auto", kind):
            raise ConfigError(
                f"config key 'projection.kind': model '{cfg.model.name}' takes a {kind} input, "
                f"got {cfg.projection.kind!r}"
            )
        return cfg.model.name, kwargs, model

    def _projection(self, model: torch.nn.Module, ckpt: dict[str, Any] | None) -> Projection:
        if ckpt is not None:
            return projection_from_dict(ckpt["projection"])
        p = self.config.projection
        if hasattr(model, "config") and hasattr(model.config, "input_bandwidth"):
            b_model = int(model.config.input_bandwidth)
            b = b_model if p.bandwidth is None else p.bandwidth
            if b != b_model:
                raise ConfigError(
                    f"config key 'projection.bandwidth': model '{self.model_name}' takes bandwidth "
                    f"{b_model}, got {b}"
                )
            mean = 12.12 if p.range_mean is None else p.range_mean
            std = 12.32 if p.range_std is None else p.range_std
            return SphericalProjection(b, RangeNormalization(mean, std), p.max_label_range)
        mean = std = None
        if p.range_mean is not None or p.range_std is not None:
            from sphnet.projection.range_image import BONNETAL_MEAN, BONNETAL_STD

            mean = tuple(
                p.range_mean if c == "range" and p.range_mean is not None else BONNETAL_MEAN[c]
                for c in p.channels
            )
            std = tuple(
                p.range_std if c == "range" and p.range_std is not None else BONNETAL_STD[c]
                for c in p.channels
            )
        fov_up, fov_down = self._training_field_of_view()
        return RangeProjection(
            height=p.height,
            width=p.width,
            fov_up_deg=fov_up if p.fov_up_deg is None else p.fov_up_deg,
            fov_down_deg=fov_down if p.fov_down_deg is None else p.fov_down_deg,
            channels=tuple(p.channels),
            mean=mean,
            std=std,
        )

    def _training_field_of_view(self) -> tuple[float, float]:
        """(fov_up, fov_down) in degrees: the largest field of view among the training sensors' profiles."""
        from sphnet.data.sensors import list_sensors, load_sensor
        from sphnet.projection.range_image import largest_field_of_view

        known = set(list_sensors())
        names = {n for entry in self.config.data.train for n in entry.sensors or () if n in known}
        if not names:
            return 3.0, -25.0
        return largest_field_of_view([load_sensor(n) for n in sorted(names)])

    def _check_resumable(self, ckpt: dict[str, Any]) -> None:
        where = ckpt.get("path", "checkpoint")
        spec = ckpt["model"]
        if spec["name"] != self.model_name or plain(spec.get("kwargs") or {}) != plain(self.model_kwargs):
            raise CheckpointError(
                f"{where}: holds model '{spec['name']}' with {spec.get('kwargs')}, the config "
                f"asks for '{self.model_name}' with {self.model_kwargs}"
            )
        if list((ckpt.get("taxonomy") or {}).get("class_names", [])) != list(CLASS_NAMES):
            raise CheckpointError(
                f"{where}: trained for another taxonomy ({(ckpt.get('taxonomy') or {}).get('class_names')})"
            )

    def _statistics(self) -> None:
        """Range normalisation (sphere, when not configured) and class counts/weights from epoch 0's scans."""
        cfg = self.config
        sphere = isinstance(self.projection, SphericalProjection)
        need_norm = (
            sphere
            and not self.resume
            and (cfg.projection.range_mean is None or cfg.projection.range_std is None)
        )
        need_counts = self.class_counts is None
        if not (need_norm or need_counts):
            return
        indices = epoch_subset([len(d) for d in self.train_sets], cfg.data.scans_per_epoch, cfg.seed, 0)
        stats = ScanStatistics(self.train_sets, self.projection, indices)
        loader = DataLoader(stats, batch_size=None, num_workers=cfg.data.workers)
        total = total_sq = 0.0
        cells = 0
        counts = torch.zeros(NUM_CLASSES, dtype=torch.int64)
        t0 = time.perf_counter()
        show = cfg.progress and self.dist.is_main
        from tqdm import tqdm

        for s, s2, n, c in tqdm(loader, total=len(stats), desc="statistics", disable=not show, leave=False):
            total += float(s)
            total_sq += float(s2)
            cells += int(n)
            counts += c
        if need_norm:
            if cells == 0:
                raise ConfigError("training data: no occupied cell in the first epoch's scans")
            mean = total / cells
            std = math.sqrt(max(total_sq / cells - mean * mean, 0.0))
            mean = cfg.projection.range_mean if cfg.projection.range_mean is not None else mean
            std = cfg.projection.range_std if cfg.projection.range_std is not None else std
            if not std > 0:
                raise ConfigError(
                    "training data: all occupied cells have the same range; set projection.range_std"
                )
            self.projection = SphericalProjection(
                self.projection.bandwidth,  # type: ignore[union-attr]
                RangeNormalization(mean, std),
                self.projection.max_label_range,
            )  # type: ignore[union-attr]
        if need_counts:
            self.class_counts = [int(v) for v in counts]
            if cfg.loss.class_weights == "none":
                self.class_weights = None
            else:
                from sphnet.training.losses import class_weights

                self.class_weights = [float(w) for w in class_weights(counts, cfg.loss.class_weights)]
        self.statistics_seconds = time.perf_counter() - t0
        self.statistics_scans = len(stats)

    def _optimizer(self, model: torch.nn.Module) -> torch.optim.Optimizer:
        o = self.config.optimizer
        if o.name == "sgd":
            return torch.optim.SGD(
                model.parameters(),
                lr=o.lr,
                momentum=o.momentum,
                nesterov=o.nesterov,
                weight_decay=o.weight_decay,
            )
        return torch.optim.AdamW(
            model.parameters(), lr=o.lr, betas=(o.betas[0], o.betas[1]), weight_decay=o.weight_decay
        )

    def _scheduler(self) -> torch.optim.lr_scheduler.LRScheduler:
        o = self.config.optimizer
        if o.schedule == "cosine":
            return torch.optim.lr_scheduler.CosineAnnealingLR(
                self.optimizer, T_max=self.config.epochs, eta_min=o.min_lr
            )
        return torch.optim.lr_scheduler.ConstantLR(self.optimizer, factor=1.0, total_iters=0)

    def _tensorboard(self) -> Any:
        if not (self.config.tensorboard and self.dist.is_main):
            return None
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise OptionalDependencyError(
                "tensorboard", "tensorboard", "TensorBoard logging (config key 'tensorboard: true')"
            ) from None
        return SummaryWriter(log_dir=str(self.out_dir / "tensorboard"))

    def _log_columns(self) -> list[str]:
        cols = ["phase", "epoch", "step", "loss", "cross_entropy", "lovasz", "lr", "seconds"]
        for label, _ in self.val_sets:
            cols += [f"{label}/point_miou", f"{label}/point_accuracy", f"{label}/cell_miou"]
        if self.val_sets:
            cols += ["overall/point_miou", "overall/cell_miou"]
        return cols

    def _print_startup(self, cache: str | None) -> None:
        cfg = self.config
        n_params = sum(p.numel() for p in self.raw_model.parameters())
        per_epoch = len(
            epoch_subset([len(d) for d in self.train_sets], cfg.data.scans_per_epoch, cfg.seed, 0)
        )
        micro = math.ceil(per_epoch / self.dist.world_size / cfg.batch_size)
        steps = math.ceil(micro / cfg.grad_accumulation)
        p = projection_to_dict(self.projection)
        self.print(
            f"sphnet train: {self.out_dir}  (resume from epoch {self.epoch})"
            if self.resume
            else f"sphnet train: {self.out_dir}"
        )
        self.print(
            f"  device {self.device}, processes {self.dist.world_size}, "
            f"AMP {'on' if self.amp else 'off'}{self.amp_note}, "
            f"workers {cfg.data.workers}, seed {cfg.seed}"
        )
        self.print(f"  model {self.model_name} {self.model_kwargs}: {n_params:,} parameters")
        self.print(f"  projection {p}")
        for d, ds in zip(cfg.data.train, self.train_sets, strict=True):
            take = len(ds) if cfg.data.scans_per_epoch is None else min(cfg.data.scans_per_epoch, len(ds))
            self.print(f"  train {dataset_label(d)}: {take} of {len(ds)} scans per epoch")
        for label, ds in self.val_sets:
            n = len(ds) if cfg.data.val_scans is None else min(cfg.data.val_scans, len(ds))
            self.print(f"  val {label}: {n} scans")
        self.print(
            f"  {per_epoch} scans per epoch -> {steps} optimiser steps of {cfg.batch_size} x "
            f"{cfg.grad_accumulation} x {self.dist.world_size} = "
            f"{cfg.batch_size * cfg.grad_accumulation * self.dist.world_size} scans, {cfg.epochs} epochs"
        )
        o = cfg.optimizer
        self.print(
            f"  optimiser {o.name} lr {o.lr:g} ({o.schedule} per epoch), weight decay {o.weight_decay:g}"
            + (f", momentum {o.momentum:g}{' nesterov' if o.nesterov else ''}" if o.name == "sgd" else "")
        )
        if hasattr(self, "statistics_scans"):
            self.print(f"  statistics over {self.statistics_scans} scans in {self.statistics_seconds:.1f} s")
        if self.class_counts is not None:
            counts = ", ".join(
                f"{n} {c}" for n, c in zip(CLASS_NAMES[1:], self.class_counts[1:], strict=True)
            )
            self.print(f"  labelled cells: {counts} (ignore/empty: {self.class_counts[0]})")
        weights = (
            "none"
            if self.class_weights is None
            else ", ".join(
                f"{n} {w:.3g}" for n, w in zip(CLASS_NAMES[1:], self.class_weights[1:], strict=True)
            )
        )
        self.print(
            f"  class weights ({cfg.loss.class_weights}): {weights}; lovasz weight {cfg.loss.lovasz_weight:g}"
        )
        self.print(
            f"  augmentation: rotation {cfg.augmentation.rotation}; cache "
            f"{cache if cache and cfg.augmentation.rotation == 'none' else 'off'}"
        )

    # --- training -----------------------------------------------------------------------------------------

    def _autocast(self) -> contextlib.AbstractContextManager:
        if self.amp:
            return torch.autocast(device_type="cuda", dtype=torch.float16)
        return contextlib.nullcontext()

    def train_epoch(self) -> dict[str, float]:
        """One epoch over this process's share of the epoch's subset; returns mean loss parts and seconds."""
        from tqdm import tqdm

        cfg = self.config
        self.model.train()
        self.sampler.set_epoch(self.epoch)
        accum = cfg.grad_accumulation
        n_micro = len(self.loader)
        sums = {"loss": 0.0, "cross_entropy": 0.0, "lovasz": 0.0}
        window = {"loss": 0.0, "cross_entropy": 0.0, "lovasz": 0.0}
        window_n = 0
        t0 = time.perf_counter()
        bar = tqdm(
            self.loader,
            total=n_micro,
            desc=f"epoch {self.epoch + 1}/{cfg.epochs}",
            disable=not (cfg.progress and self.dist.is_main),
            leave=False,
        )
        self.optimizer.zero_grad(set_to_none=True)
        for i, (x, y) in enumerate(bar):
            x = x.to(self.device, non_blocking=True)
            y = y.to(self.device, non_blocking=True)
            boundary = (i + 1) % accum == 0 or i + 1 == n_micro
            sync = contextlib.nullcontext() if boundary or not self.dist.enabled else self.model.no_sync()
            with sync:
                with self._autocast():
                    logits = self.model(x)
                    loss, parts = self.loss_fn(logits, y)
                self.scaler.scale(loss / accum).backward()
            values = {
                "loss": float(loss.detach()),
                "cross_entropy": float(parts["cross_entropy"]),
                "lovasz": float(parts["lovasz"]),
            }
            for k, v in values.items():
                sums[k] += v
                window[k] += v
            window_n += 1
            if boundary:
                self.scaler.step(self.optimizer)
                self.scaler.update()
                self.optimizer.zero_grad(set_to_none=True)
                self.step += 1
                bar.set_postfix(loss=f"{values['loss']:.4f}")
                if self.step % cfg.log_every == 0 and self.dist.is_main:
                    row = {k: v / window_n for k, v in window.items()}
                    self._log_row("train", row)
                    window = dict.fromkeys(window, 0.0)
                    window_n = 0
        bar.close()
        n = max(n_micro, 1)
        return {**{k: v / n for k, v in sums.items()}, "seconds": time.perf_counter() - t0}

    def _log_row(
        self, phase: str, values: dict[str, Any], epoch: int | None = None, lr: float | None = None
    ) -> None:
        """One CSV (and TensorBoard) row; ``epoch`` is 0-based (default: the running epoch)."""
        lr = self.optimizer.param_groups[0]["lr"] if lr is None else lr
        epoch = self.epoch if epoch is None else epoch
        row = {
            "phase": phase,
            "epoch": epoch,
            "step": self.step,
            "lr": lr,
            "seconds": round(time.perf_counter() - self.started, 3),
            **values,
        }
        self.log.write(row)
        if self.tensorboard is not None:
            for k, v in values.items():
                if (
                    isinstance(v, int | float)
                    and v is not None
                    and not (isinstance(v, float) and math.isnan(v))
                ):
                    self.tensorboard.add_scalar(f"{phase}/{k}", v, self.step)
            self.tensorboard.add_scalar("train/lr", lr, self.step)

    @torch.no_grad()
    def validate(self) -> dict[str, Any] | None:
        """Point and cell metrics of every validation dataset (run on rank 0 only); None without val data."""
        if not self.val_sets:
            return None
        from tqdm import tqdm

        from sphnet.training.metrics import SegmentationMetrics

        cfg = self.config
        model = self.raw_model
        was_training = model.training
        model.eval()
        metrics = SegmentationMetrics(NUM_CLASSES, 0, CLASS_NAMES)
        for label, dataset in self.val_sets:
            scans = ValidationScans(dataset, self.projection, cfg.data.val_scans)
            loader = DataLoader(
                scans, batch_size=cfg.batch_size, num_workers=cfg.data.workers, collate_fn=collate_list
            )
            for batch in tqdm(loader, desc=f"val {label}", disable=not cfg.progress, leave=False):
                x = torch.stack([enc.input for enc, _ in batch]).to(self.device)
                with self._autocast():
                    logits = model(x)
                logits = logits.float().cpu()
                for (enc, point_target), scan_logits in zip(batch, logits, strict=True):
                    point_pred = decode(self.projection, enc, scan_logits, knn=cfg.validation.knn)
                    cell_scores = scan_logits.clone()
                    cell_scores[0] = -torch.inf
                    metrics.update(
                        label,
                        point_pred=point_pred,
                        point_target=point_target,
                        cell_pred=cell_scores.argmax(dim=0),
                        cell_target=enc.target,
                    )
        model.train(was_training)
        return metrics.report()

    def _checkpoint_parts(self) -> dict[str, Any]:
        return {
            "model": {"name": self.model_name, "kwargs": self.model_kwargs},
            "state_dict": self.raw_model.state_dict(),
            "projection": projection_to_dict(self.projection),
            "config": config_to_dict(self.config),
            "metrics": self.metrics,
            "training": {
                "epoch": self.epoch,
                "step": self.step,
                "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(),
                "scaler": self.scaler.state_dict(),
                "rng": _rng_state(),
                "class_counts": self.class_counts,
                "class_weights": self.class_weights,
                "best_miou": self.best_miou,
                "world_size": self.dist.world_size,
            },
        }

    def fit(self, stop_after: int | None = None) -> RunSummary:
        """Train until ``config.epochs`` (at most ``stop_after`` epochs in this call); returns a summary."""
        cfg = self.config
        history: list[dict[str, Any]] = []
        done_here = 0
        try:
            while self.epoch < cfg.epochs and (stop_after is None or done_here < stop_after):
                parts = self.train_epoch()
                lr = self.optimizer.param_groups[0]["lr"]
                self.scheduler.step()
                self.epoch += 1
                done_here += 1
                validate_now = self.epoch % cfg.validation.every == 0 or self.epoch == cfg.epochs
                report = None
                improved = False
                if self.dist.is_main and validate_now:
                    report = self.validate()
                self.dist.barrier()
                val_summary: dict[str, Any] = {}
                if report is not None:
                    self.metrics = report
                    overall = report["overall"]["point"]["miou"]
                    improved = overall is not None and (self.best_miou is None or overall > self.best_miou)
                    if improved:
                        self.best_miou = overall
                    val_summary = {
                        label: report["groups"][label]["point"]["miou"] for label, _ in self.val_sets
                    }
                if self.dist.is_main:
                    parts_ckpt = self._checkpoint_parts()
                    save_checkpoint(self.out_dir / "last.pt", **parts_ckpt)
                    if report is not None and improved:
                        save_checkpoint(self.out_dir / "best.pt", **parts_ckpt)
                    if report is not None:
                        with atomic_open(self.out_dir / "metrics.json", "w") as fh:
                            json.dump({"epoch": self.epoch, **report}, fh, indent=1)
                    self._log_epoch(parts, report, lr)
                    shown = ", ".join(f"{k} {_pct(v)}" for k, v in val_summary.items())
                    self.print(
                        f"epoch {self.epoch}/{cfg.epochs}: loss {parts['loss']:.4f} lr {lr:.3g} "
                        f"({parts['seconds']:.1f} s)" + (f"; val point mIoU {shown}" if shown else "")
                    )
                history.append(
                    {"epoch": self.epoch, "step": self.step, "lr": lr, **parts, "val": val_summary}
                )
                self.dist.barrier()
        finally:
            if self.tensorboard is not None:
                self.tensorboard.flush()
        best = self.out_dir / "best.pt"
        return RunSummary(
            out_dir=self.out_dir,
            epochs=self.epoch,
            steps=self.step,
            last_checkpoint=self.out_dir / "last.pt",
            best_checkpoint=best if best.is_file() else None,
            best_miou=self.best_miou,
            history=history,
            metrics=self.metrics,
        )

    def _log_epoch(self, parts: dict[str, float], report: dict[str, Any] | None, lr: float) -> None:
        values: dict[str, Any] = {k: parts[k] for k in ("loss", "cross_entropy", "lovasz")}
        if report is not None:
            for label, _ in self.val_sets:
                g = report["groups"][label]
                values[f"{label}/point_miou"] = g["point"]["miou"]
                values[f"{label}/point_accuracy"] = g["point"]["accuracy"]
                values[f"{label}/cell_miou"] = g["cell"]["miou"]
            values["overall/point_miou"] = report["overall"]["point"]["miou"]
            values["overall/cell_miou"] = report["overall"]["cell"]["miou"]
        self._log_row("epoch", values, epoch=self.epoch - 1, lr=lr)

    def close(self) -> None:
        """Release the TensorBoard writer and a process group this trainer created."""
        if self.tensorboard is not None:
            self.tensorboard.close()
            self.tensorboard = None
        self.dist.close()


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}%"


def train(config: TrainConfig, resume: bool = False, print_fn: PrintFn | None = print) -> RunSummary:
    """Train ``config`` (see :class:`Trainer`); ``resume`` continues ``OUT_DIR/last.pt``."""
    trainer = Trainer(config, resume=resume, print_fn=print_fn)
    try:
        return trainer.fit()
    finally:
        trainer.close()
