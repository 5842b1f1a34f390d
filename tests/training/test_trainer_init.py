"""Fine-tuning (``model.init``): a run starts from a checkpoint's weights, new layers keep their own start."""

from __future__ import annotations

import pytest
import torch

from sphnet.checkpoint import load_checkpoint
from sphnet.errors import ConfigError
from sphnet.training.config import load_config
from sphnet.training.trainer import Trainer

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def sim_root(simulated_dataset) -> str:
    return str(simulated_dataset(["vlp16"], scans=2, seed=5))


def _config(sim_root: str, out: str, **extra: str):
    sets = [
        f"data.train.0.root={sim_root}",
        f"data.val.0.root={sim_root}",
        "data.val_scans=1",
        "model.name=sphnet_hr_tiny",
        "epochs=1",
        "batch_size=1",
        "data.scans_per_epoch=1",
        "data.point_samples=256",
        f"out_dir={out}",
        "progress=false",
    ]
    return load_config(None, sets + [f"{k}={v}" for k, v in extra.items()])


@pytest.fixture(scope="module")
def parent(sim_root: str, tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("parent") / "run"
    trainer = Trainer(_config(sim_root, str(out)), print_fn=None)
    trainer.fit()
    trainer.close()
    return str(out / "last.pt")


def test_a_fine_tune_starts_from_the_weights_and_normalisation_of_its_checkpoint(
    sim_root: str, parent: str, tmp_path
) -> None:
    lines: list[str] = []
    config = _config(sim_root, str(tmp_path / "ft"), **{"model.init": parent, "model.kwargs.context": "[2]"})
    trainer = Trainer(config, print_fn=lines.append)
    ckpt = load_checkpoint(parent)
    own = trainer.run.model.state_dict()
    for key, value in ckpt["state_dict"].items():
        assert torch.equal(own[key], value), key
    new = [k for k in own if k not in ckpt["state_dict"]]  # the added layer keeps its own initialisation
    assert new and all(k.startswith("context.") for k in new)
    assert trainer.run.projection.to_dict()["normalization"] == ckpt["projection"]["normalization"]
    assert any(line.startswith("  init: weights of ") and "(context)" in line for line in lines)
    summary = trainer.fit()
    trainer.close()
    assert summary.epochs == 1
    changed = load_checkpoint(tmp_path / "ft" / "last.pt")["state_dict"]
    assert not torch.equal(changed["classifier.weight"], ckpt["state_dict"]["classifier.weight"])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            {"model.name": "sphnet_tiny"},
            r"model\.init.*holds a sphnet_hr_tiny model, the config trains sphnet_tiny$",
        ),
        ({"taxonomy": "semantickitti19"}, r"model\.init.*predicts the classes \['ignore', 'vehicle'.*19"),
        ({"model.kwargs.decoder": "[16, 16]"}, r"model\.init.*decoder\.0\.0\.conv\.weight is \[.* not \["),
        ({"projection.channels": "[range, spread]"}, r"model\.init.*projection\.channels"),
    ],
)
def test_weights_that_do_not_fit_are_refused_naming_model_init(
    sim_root: str, parent: str, tmp_path, extra: dict[str, str], message: str
) -> None:
    config = _config(sim_root, str(tmp_path / "ft"), **{"model.init": parent, **extra})
    with pytest.raises(ConfigError, match=message):
        Trainer(config, print_fn=None)
