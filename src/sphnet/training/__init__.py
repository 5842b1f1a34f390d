"""sphnet.training: losses, metrics, the projection-independent input interface, checkpoints and the trainer.

``train(config)`` runs a training job described by a :class:`TrainConfig` (``load_config(yaml, overrides)``);
``encode`` / ``decode`` turn clouds into network inputs and logits back into point labels for both the
sphere and range images; ``save_checkpoint`` / ``load_checkpoint`` / ``model_from_checkpoint`` handle the
checkpoint format. The trainer is imported lazily (it pulls in the data adapters).
"""

from __future__ import annotations

from typing import Any

from sphnet.training.checkpoint import (
    load_checkpoint,
    model_from_checkpoint,
    projection_from_dict,
    projection_to_dict,
    save_checkpoint,
)
from sphnet.training.config import TrainConfig, apply_overrides, config_to_dict, load_config
from sphnet.training.inputs import Encoded, decode, encode

__all__ = [
    "Encoded",
    "RunSummary",
    "TrainConfig",
    "Trainer",
    "apply_overrides",
    "config_to_dict",
    "decode",
    "encode",
    "load_checkpoint",
    "load_config",
    "model_from_checkpoint",
    "projection_from_dict",
    "projection_to_dict",
    "save_checkpoint",
    "train",
]


def __getattr__(name: str) -> Any:
    if name in ("Trainer", "RunSummary", "train"):
        from sphnet.training import trainer

        return getattr(trainer, name)
    raise AttributeError(f"module 'sphnet.training' has no attribute {name!r}")
