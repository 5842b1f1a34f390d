"""Training configs: YAML values, typed --set overrides, unknown keys with a suggestion, bad values."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sphnet.errors import ConfigError, InputFileError
from sphnet.training.config import TrainConfig, config_to_dict, load_config, save_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def test_yaml_values_and_defaults(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "model: {name: sphnet_tiny}\nepochs: 3\ndata:\n  train:\n    - {name: simulated, root: /x}\n",
    )
    cfg = load_config(path)
    assert cfg.model.name == "sphnet_tiny" and cfg.epochs == 3
    assert cfg.data.train[0].root == "/x" and cfg.data.train[0].split is None
    assert cfg.optimizer.lr == 5e-3 and cfg.optimizer.momentum == 0.9 and cfg.optimizer.nesterov
    assert cfg.optimizer.weight_decay == 1e-4 and cfg.optimizer.schedule == "cosine"


def test_overrides_are_typed_by_the_field(tmp_path: Path) -> None:
    cfg = load_config(
        None,
        [
            "data.train.0.root=/d",
            "optimizer.lr=1e-3",
            "epochs=7",
            "amp=false",
            "data.scans_per_epoch=null",
            "data.train.0.sequences=00,01",
            "model.kwargs.dropout=0.1",
            "optimizer.betas=[0.8, 0.9]",
            "augmentation.rotation=so3",
        ],
    )
    assert cfg.optimizer.lr == pytest.approx(1e-3) and isinstance(cfg.optimizer.lr, float)
    assert cfg.epochs == 7 and cfg.amp is False and cfg.data.scans_per_epoch is None
    assert cfg.data.train[0].sequences == ["00", "01"]  # strings, leading zeros kept
    assert cfg.model.kwargs == {"dropout": 0.1}
    assert cfg.optimizer.betas == [0.8, 0.9] and cfg.augmentation.rotation == "so3"


def test_unknown_key_names_the_closest_valid_one() -> None:
    with pytest.raises(ConfigError, match=r"unknown config key 'optimizer.lrr'; did you mean 'optimizer.lr'"):
        load_config(None, ["data.train.0.root=/d", "optimizer.lrr=0.1"])
    with pytest.raises(ConfigError, match=r"'epoch'; did you mean 'epochs'"):
        load_config(None, ["data.train.0.root=/d", "epoch=3"])


def test_unknown_yaml_key_names_the_closest_valid_one(tmp_path: Path) -> None:
    path = _write(tmp_path, "data:\n  train: [{name: simulated, root: /x}]\n  scans_per_epok: 5\n")
    with pytest.raises(ConfigError, match=r"'data.scans_per_epok'; did you mean 'data.scans_per_epoch'"):
        load_config(path)


@pytest.mark.parametrize(
    "override, expected",
    [
        ("epochs=three", "expected int"),
        ("optimizer.lr=fast", "expected float"),
        ("amp=maybe", "expected bool"),
        ("optimizer.name=adam", "did you mean 'adamw'"),
        ("epochs=0", "expected an integer >= 1"),
        ("loss.focal_gamma=-1", "'loss.focal_gamma': expected a number >= 0"),
        ("loss.lovasz_weight=-0.5", "'loss.lovasz_weight': expected a number >= 0"),
        ("loss.own_weight_classes=[trunk, trunk]", "'loss.own_weight_classes': expected distinct raw class"),
        ("loss.own_weight_classes=[' ']", "'loss.own_weight_classes': expected distinct raw class"),
        ("optimizer.lr", "expected KEY=VALUE"),
    ],
)
def test_bad_values_raise_config_error_naming_the_key(override: str, expected: str) -> None:
    with pytest.raises(ConfigError, match=expected):
        load_config(None, ["data.train.0.root=/d", override])


def test_raw_classes_weighed_apart_need_class_weights() -> None:
    config = load_config(None, ["data.train.0.root=/d", "loss.own_weight_classes=[trunk, pole]"])
    assert config.loss.own_weight_classes == ["trunk", "pole"]
    with pytest.raises(ConfigError, match=r"own_weight_classes.*needs loss\.class_weights other than none"):
        load_config(
            None, ["data.train.0.root=/d", "loss.own_weight_classes=[trunk]", "loss.class_weights=none"]
        )


def test_bad_yaml_type_names_the_key(tmp_path: Path) -> None:
    path = _write(tmp_path, "batch_size: [1, 2]\ndata: {train: [{name: s, root: /x}]}\n")
    with pytest.raises(ConfigError, match="config key 'batch_size': expected int"):
        load_config(path)


def test_missing_and_malformed_files_raise_input_file_error(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="config file not found"):
        load_config(tmp_path / "absent.yaml")
    with pytest.raises(InputFileError, match="expected a YAML mapping"):
        load_config(_write(tmp_path, "- a\n- b\n"))
    with pytest.raises(InputFileError, match="not valid YAML"):
        load_config(_write(tmp_path, "a: [1, 2\n"))


def test_no_training_data_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"data\.train"):
        load_config(None, [])


def test_saved_config_round_trips(tmp_path: Path) -> None:
    cfg = load_config(None, ["data.train.0.root=/d", "data.val.0.root=/v", "model.kwargs.dropout=0.2"])
    save_config(cfg, tmp_path / "saved.yaml")
    again = load_config(tmp_path / "saved.yaml")
    assert config_to_dict(again) == config_to_dict(cfg)
    assert isinstance(again, TrainConfig)
    assert yaml.safe_load((tmp_path / "saved.yaml").read_text())["model"]["kwargs"] == {"dropout": 0.2}


@pytest.mark.parametrize("name", ["paper.yaml", "small-sim.yaml"])
def test_bundled_presets_load(name: str) -> None:
    cfg = load_config(CONFIGS / name)
    assert cfg.data.train and cfg.epochs >= 1


def test_paper_preset_is_the_papers_recipe() -> None:
    cfg = load_config(CONFIGS / "paper.yaml")
    o = cfg.optimizer
    assert (o.name, o.lr, o.momentum, o.nesterov, o.weight_decay, o.schedule) == (
        "sgd",
        5e-3,
        0.9,
        True,
        1e-4,
        "cosine",
    )
    assert cfg.epochs == 50 and cfg.data.scans_per_epoch == 4000 and cfg.model.name == "sphnet_paper"


def test_unknown_key_inside_a_list_entry_names_the_closest_valid_one() -> None:
    with pytest.raises(ConfigError, match=r"'data.train.0.rooot'; did you mean 'data.train.0.root'"):
        load_config(None, ["data.train.0.rooot=/d"])
    with pytest.raises(ConfigError, match="index 3 out of range"):
        load_config(None, ["data.train.0.root=/d", "data.train.3.root=/e"])
