"""A tiny SphNet overfits two simulated scans through the trainer: the loss halves in a few dozen steps."""

from __future__ import annotations

import pytest

from sphnet.training.config import load_config
from sphnet.training.trainer import Trainer

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def two_scans(simulated_dataset) -> str:
    return str(simulated_dataset(["vlp16"], scans=2, seed=5))


def test_tiny_sphnet_overfits_two_scans(two_scans: str, tmp_path) -> None:
    max_steps = 36
    config = load_config(
        None,
        [
            f"data.train.0.root={two_scans}",
            "data.scans_per_epoch=null",
            "model.name=sphnet_tiny",
            "batch_size=2",
            f"epochs={max_steps}",
            "optimizer.name=adamw",
            "optimizer.lr=0.05",
            "optimizer.schedule=constant",
            f"out_dir={tmp_path / 'run'}",
            "progress=false",
            "seed=1",
        ],
    )
    trainer = Trainer(config, print_fn=None)
    losses: list[float] = []
    try:
        # one optimiser step per epoch (2 scans, batch 2); stop as soon as the loss has halved
        while len(losses) < max_steps:
            losses.append(trainer.fit(stop_after=1).history[-1]["loss"])
            if losses[-1] <= 0.5 * losses[0]:
                break
    finally:
        trainer.close()
    assert trainer.state.step == len(losses)
    print(f"{len(losses)} steps: {losses}")
    assert losses[-1] <= 0.5 * losses[0], f"loss did not halve in {max_steps} steps: {losses}"


@pytest.mark.parametrize("channels", ["[range]", "[range, spread]"])
def test_tiny_high_resolution_sphnet_trains_its_point_head_and_segments_with_it(
    two_scans: str, tmp_path, channels: str
) -> None:
    from sphnet.checkpoint import load_checkpoint
    from sphnet.data.datasets import open_dataset
    from sphnet.inference import Segmenter

    config = load_config(
        None,
        [
            f"data.train.0.root={two_scans}",
            f"data.val.0.root={two_scans}",
            "data.scans_per_epoch=null",
            "data.point_samples=512",
            "model.name=sphnet_hr_tiny",
            f"projection.channels={channels}",
            "batch_size=2",
            "epochs=12",
            "optimizer.name=adamw",
            "optimizer.lr=0.02",
            "optimizer.schedule=constant",
            "validation.every=12",
            f"out_dir={tmp_path / 'run'}",
            "progress=false",
            "seed=2",
        ],
    )
    trainer = Trainer(config, print_fn=None)
    try:
        summary = trainer.fit()
    finally:
        trainer.close()
    point_losses = [h["point_loss"] for h in summary.history]
    assert all(v > 0 for v in point_losses) and point_losses[-1] < point_losses[0]
    ckpt = load_checkpoint(summary.last_checkpoint)
    assert ckpt["model"]["name"] == "sphnet_hr_tiny"
    in_channels = 3 if "spread" in channels else 2  # range, occupancy and the depth spread
    assert ckpt["model"]["kwargs"]["in_channels"] == in_channels
    segmenter = Segmenter.from_checkpoint(summary.last_checkpoint)
    assert segmenter.projection.in_channels == in_channels
    assert segmenter.decoder == "head"  # the default of a model with a point head
    sample = open_dataset("simulated", two_scans)[0]
    head = segmenter.predict(sample.points, sample.labels)
    cell = Segmenter.from_checkpoint(summary.last_checkpoint, decoder="cell").predict(sample.points)
    assert head.labels.shape == cell.labels.shape == (len(sample.points),)
    assert set(head.labels.tolist()) <= {1, 2, 3, 4, 5} and (head.labels != cell.labels).any()
    assert summary.metrics is not None and summary.metrics["overall"]["point"]["miou"] is not None
