"""Checkpoint format (sphnet.checkpoint): weights-only round trip, projections by kind, version 1 files,
the model's input against the projection, and the errors for foreign files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from sphnet.checkpoint import TAXONOMY, load_checkpoint, model_from_checkpoint, save_checkpoint
from sphnet.errors import CheckpointError, ConfigError
from sphnet.models import create_model
from sphnet.projection import RangeNormalization, RangeProjection, SphericalProjection, projection_from_dict


class _Custom:
    """A class; a checkpoint holding an instance must not be unpickled."""


def _save_tiny(path: Path, **extra) -> torch.nn.Module:
    torch.manual_seed(0)
    model = create_model("sphnet_tiny")
    parts = {
        "model": {"name": "sphnet_tiny", "kwargs": {"num_classes": 6}},
        "state_dict": model.state_dict(),
        "projection": SphericalProjection(8, RangeNormalization(10.0, 5.0)),
        "config": {"epochs": 2, "betas": (0.9, 0.99)},
        "training": {"epoch": 1, "step": np.int64(3), "rng": {"torch": torch.get_rng_state()}},
        "metrics": {"miou": np.float64(0.5)},
    }
    parts.update(extra)
    save_checkpoint(path, **parts)
    return model


def test_round_trip_with_weights_only(tmp_path: Path) -> None:
    model = _save_tiny(tmp_path / "c.pt")
    raw = torch.load(tmp_path / "c.pt", weights_only=True)  # plain types only inside
    assert raw["format"] == "sphnet-checkpoint" and raw["version"] == 2 and raw["sensors"] == []
    assert raw["taxonomy"] == TAXONOMY and raw["config"]["betas"] == [0.9, 0.99]
    assert raw["training"]["step"] == 3 and type(raw["training"]["step"]) is int
    ckpt = load_checkpoint(tmp_path / "c.pt")
    rebuilt, projection = model_from_checkpoint(ckpt)
    assert isinstance(projection, SphericalProjection) and projection.bandwidth == 8
    assert projection.normalization == RangeNormalization(10.0, 5.0)
    for key, value in model.state_dict().items():
        assert torch.equal(rebuilt.state_dict()[key], value), key
    assert not rebuilt.training
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write left no temporary file


def test_ddp_prefixes_are_removed(tmp_path: Path) -> None:
    model = create_model("sphnet_tiny")
    prefixed = {f"module.{k}": v for k, v in model.state_dict().items()}
    _save_tiny(tmp_path / "c.pt", state_dict=prefixed)
    assert not any(k.startswith("module.") for k in load_checkpoint(tmp_path / "c.pt")["state_dict"])


def test_projection_dicts_dispatch_on_kind() -> None:
    sphere = SphericalProjection(16, RangeNormalization(1.0, 2.0), None)
    again = projection_from_dict(sphere.to_dict())
    assert isinstance(again, SphericalProjection) and again.to_dict() == sphere.to_dict()
    image = RangeProjection(height=16, width=64, fov_up_deg=2.0, fov_down_deg=-20.0, channels=("range", "z"))
    d = image.to_dict()
    assert d["kind"] == "range_image"
    assert projection_from_dict(d).to_dict() == image.to_dict()
    with pytest.raises(ConfigError, match="projection kind"):
        projection_from_dict({"kind": "cylinder"})


def test_version_1_checkpoints_load_with_their_sensors_from_the_config(tmp_path: Path) -> None:
    _save_tiny(tmp_path / "c.pt")
    raw = torch.load(tmp_path / "c.pt", weights_only=True)
    raw["version"] = 1
    del raw["sensors"]
    raw["config"] = {"data": {"train": [{"sensors": ["hdl64e", "vlp16"]}, {"sensors": ["vlp16", "os1_64"]}]}}
    torch.save(raw, tmp_path / "v1.pt")
    ckpt = load_checkpoint(tmp_path / "v1.pt")
    assert ckpt["sensors"] == ["hdl64e", "vlp16", "os1_64"]
    model, projection = model_from_checkpoint(ckpt)
    assert projection.bandwidth == model.input_spec.bandwidth == 8


def test_the_bundled_version_1_model_loads() -> None:
    from sphnet.weights import bundled_weights_path

    ckpt = load_checkpoint(bundled_weights_path("sphnet_small_sim"))
    assert ckpt["version"] == 1 and ckpt["sensors"] == ["hdl64e", "vlp16", "os1_64"]
    model, projection = model_from_checkpoint(ckpt)
    assert projection.kind == "sphere" and model.input_spec.bandwidth == 32


def test_a_projection_that_does_not_fit_the_model_is_refused(tmp_path: Path) -> None:
    _save_tiny(tmp_path / "c.pt", projection=SphericalProjection(16))
    with pytest.raises(CheckpointError, match="bandwidth 16"):
        model_from_checkpoint(load_checkpoint(tmp_path / "c.pt"))
    _save_tiny(tmp_path / "d.pt", projection=RangeProjection(height=16, width=64))
    with pytest.raises(CheckpointError, match="cannot rebuild the model"):
        model_from_checkpoint(load_checkpoint(tmp_path / "d.pt"))


def test_missing_file_raises_checkpoint_error(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=r"absent\.pt: checkpoint file not found"):
        load_checkpoint(tmp_path / "absent.pt")


def test_foreign_files_raise_checkpoint_error_naming_the_file(tmp_path: Path) -> None:
    (tmp_path / "text.pt").write_text("not a checkpoint")
    with pytest.raises(CheckpointError, match=r"text\.pt: not a readable sphnet checkpoint"):
        load_checkpoint(tmp_path / "text.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "plain.pt")
    with pytest.raises(CheckpointError, match=r"plain\.pt: not a sphnet checkpoint"):
        load_checkpoint(tmp_path / "plain.pt")
    torch.save({"format": "sphnet-checkpoint", "obj": _Custom()}, tmp_path / "code.pt")
    with pytest.raises(CheckpointError, match=r"code\.pt"):
        load_checkpoint(tmp_path / "code.pt")


def test_other_version_raises(tmp_path: Path) -> None:
    _save_tiny(tmp_path / "c.pt")
    raw = torch.load(tmp_path / "c.pt", weights_only=True)
    raw["version"] = 99
    torch.save(raw, tmp_path / "v99.pt")
    with pytest.raises(CheckpointError, match="version 99 is not supported"):
        load_checkpoint(tmp_path / "v99.pt")


def test_checkpoint_of_another_model_raises(tmp_path: Path) -> None:
    _save_tiny(tmp_path / "c.pt")
    ckpt = load_checkpoint(tmp_path / "c.pt")
    with pytest.raises(CheckpointError, match="holds a 'sphnet_tiny' model, expected 'sphnet_small'"):
        model_from_checkpoint(ckpt, model_name="sphnet_small")
    ckpt["model"] = {"name": "sphnet_small", "kwargs": {}}  # small reads bandwidth 32, the projection is at 8
    with pytest.raises(CheckpointError, match="bandwidth 32"):
        model_from_checkpoint(ckpt)
    ckpt["model"] = {"name": "sphnet_tiny", "kwargs": {"features": [2, 5, 6, 4, 6]}}  # wider first level
    with pytest.raises(CheckpointError, match="the weights do not fit the model"):
        model_from_checkpoint(ckpt)
    ckpt["model"] = {"name": "no_such_model", "kwargs": {}}
    with pytest.raises(CheckpointError, match="cannot rebuild the model"):
        model_from_checkpoint(ckpt)


def test_checkpoint_of_another_taxonomy_raises(tmp_path: Path) -> None:
    _save_tiny(tmp_path / "c.pt", taxonomy={"name": "semantickitti19", "class_names": ["a", "b"]})
    with pytest.raises(CheckpointError, match="taxonomy 'semantickitti19'"):
        model_from_checkpoint(load_checkpoint(tmp_path / "c.pt"))
    _save_tiny(tmp_path / "d.pt")
    with pytest.raises(CheckpointError, match="taxonomy"):
        model_from_checkpoint(load_checkpoint(tmp_path / "d.pt"), class_names=["ignore", "car"])


def test_unstorable_values_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot store a value of type object"):
        _save_tiny(tmp_path / "c.pt", metrics={"x": object()})
    with pytest.raises(ConfigError, match="unknown parts"):
        _save_tiny(tmp_path / "c.pt", optimiser={})
    assert not (tmp_path / "c.pt").exists()


def test_export_keeps_what_inference_needs_and_drops_the_training_state(tmp_path):
    from sphnet.checkpoint import load_checkpoint, model_from_checkpoint, save_checkpoint
    from sphnet.cli import main
    from sphnet.models import create_model
    from sphnet.projection import SphericalProjection

    model = create_model("sphnet_tiny")
    src, dst = tmp_path / "last.pt", tmp_path / "weights.pt"
    save_checkpoint(
        src,
        model={"name": "sphnet_tiny", "kwargs": {}},
        state_dict=model.state_dict(),
        projection=SphericalProjection(8),
        config={"epochs": 1},
        training={"epoch": 1, "optimizer": {"lr": 0.1}},
    )
    assert main(["export", str(src), str(dst)]) == 0
    ckpt = load_checkpoint(dst)
    assert ckpt["training"] is None and ckpt["config"] == {"epochs": 1}
    rebuilt, _ = model_from_checkpoint(ckpt)
    assert all(
        torch.equal(a, b)
        for a, b in zip(rebuilt.state_dict().values(), model.state_dict().values(), strict=True)
    )


def test_a_model_argument_names_a_file_or_a_bundled_model(tmp_path: Path, monkeypatch) -> None:
    from sphnet.weights import DEFAULT_WEIGHTS, bundled_weights_path, resolve_weights

    assert resolve_weights(None) == bundled_weights_path(DEFAULT_WEIGHTS)
    assert resolve_weights("sphnet_small_sim") == bundled_weights_path("sphnet_small_sim")
    assert resolve_weights(tmp_path / "run" / "best.pt") == tmp_path / "run" / "best.pt"  # not checked here
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sphnet_small_sim").write_bytes(b"")  # a file of that name here is the file
    assert resolve_weights("sphnet_small_sim") == Path("sphnet_small_sim")
