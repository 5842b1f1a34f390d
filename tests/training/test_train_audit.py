"""``sphnet train`` as a user with their own data meets it: config mistakes that torch or Python would
have reported with a traceback, ``--resume`` with a changed config, after a stop in the first epoch and
with other validation sets, and datasets without labels. Each error is one line, exit status 2, and leaves
the run folder as it was."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
import torch

from sphnet.checkpoint import load_checkpoint
from sphnet.cli import main
from sphnet.errors import ConfigError, InputFileError
from sphnet.training.config import load_config
from sphnet.training.trainer import Trainer

pytestmark = [
    pytest.mark.usefixtures("one_torch_thread"),
    pytest.mark.filterwarnings("ignore:class weights:UserWarning"),  # tiny data lack a class
]


@pytest.fixture(scope="module")
def sim_root(simulated_dataset) -> Path:
    return simulated_dataset(["vlp16"], scans=3, seed=3)


@pytest.fixture(scope="module")
def unlabelled_root(sim_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The scans of ``sim_root`` without their labels folder (a user's own recordings)."""
    root = tmp_path_factory.mktemp("unlabelled") / "scans"
    shutil.copytree(sim_root, root)
    shutil.rmtree(root / "sequences" / "00" / "labels")
    return root


def _sets(sim_root: Path, out: Path, **extra: object) -> list[str]:
    sets = {
        "data.train.0.root": sim_root,
        "data.val.0.root": sim_root,
        "data.val.0.label": "v",
        "data.val_scans": 1,
        "data.scans_per_epoch": 2,
        "model.name": "sphnet_tiny",
        "epochs": 2,
        "batch_size": 1,
        "optimizer.name": "adamw",
        "optimizer.lr": 0.01,
        "augmentation.rotation": "z",
        "out_dir": out,
        "device": "cpu",
        "progress": "false",
        "log_every": 1,
        **extra,
    }
    return [f"{k}={v}" for k, v in sets.items()]


def _cli(tmp_path: Path, capsys: pytest.CaptureFixture[str], sets: list[str], *flags: str) -> tuple[int, str]:
    config = tmp_path / "empty.yaml"
    config.write_text("{}\n")
    args = ["train", str(config), *flags]
    for item in sets:
        args += ["--set", item]
    code = main(args)
    return code, capsys.readouterr().err.strip()


def _one_epoch_run(sim_root: Path, out: Path) -> None:
    trainer = Trainer(load_config(None, _sets(sim_root, out, epochs=1)), print_fn=None)
    try:
        trainer.fit()
    finally:
        trainer.close()


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _log_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(fh)]


# --- config mistakes ------------------------------------------------------------------------------------


def test_set_on_an_index_of_an_optional_list_sets_that_entry() -> None:
    cfg = load_config(
        None, ["data.train.0.root=/d", "data.train.0.sequences=00,01", "data.train.0.sequences.1=05"]
    )
    assert cfg.data.train[0].sequences == ["00", "05"]
    with pytest.raises(ConfigError, match=r"'data.train.0.sequences.0': index 0 out of range"):
        load_config(None, ["data.train.0.root=/d", "data.train.0.sequences.0=00"])  # sequences is null


def test_an_empty_out_dir_is_refused_instead_of_writing_into_the_current_folder() -> None:
    with pytest.raises(ConfigError, match=r"config key 'out_dir': expected the run folder"):
        load_config(None, ["data.train.0.root=/d", "out_dir="])


def test_a_yaml_syntax_error_names_the_line_and_column(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("epochs: 2\nmodel: {name: sphnet_tiny\nseed: 1\n")
    with pytest.raises(InputFileError, match=r"broken.yaml: not valid YAML \(line 3, column 5: expected ','"):
        load_config(path)


@pytest.mark.parametrize(
    "override, expected",
    [
        ("optimizer.momentum=0", "'optimizer.momentum': Nesterov momentum"),
        ("optimizer.momentum=-0.5", "'optimizer.momentum': expected a number >= 0"),
        ("optimizer.weight_decay=-1", "'optimizer.weight_decay': expected a number >= 0"),
        ("optimizer.betas=[2, 0.5]", r"'optimizer.betas': expected two numbers in \[0, 1\)"),
        ("optimizer.min_lr=1", r"'optimizer.min_lr': expected a number in \[0, optimizer.lr"),
    ],
)
def test_optimizer_values_torch_refuses_are_config_errors(override: str, expected: str) -> None:
    with pytest.raises(ConfigError, match=expected):
        load_config(None, ["data.train.0.root=/d", override])


# --- resume ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change, key",
    [
        ("optimizer.name=sgd", "optimizer.name"),  # was a KeyError traceback
        ("optimizer.schedule=constant", "optimizer.schedule"),
        ("loss.class_weights=none", "loss.class_weights"),  # was ignored: the stored weights were used
        ("projection.bandwidth=16", "projection.bandwidth"),  # was ignored: the stored projection was used
    ],
)
def test_resume_refuses_a_change_that_the_checkpoint_would_silently_override(
    sim_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], change: str, key: str
) -> None:
    out = tmp_path / "run"
    _one_epoch_run(sim_root, out)
    before = _files(out)
    key_, value = change.split("=")
    code, err = _cli(tmp_path, capsys, [*_sets(sim_root, out), f"{key_}={value}"], "--resume")
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"config key '{key}'" in err and "set it back to" in err
    assert _files(out) == before


def test_resume_with_another_learning_rate_follows_it_from_the_epoch_reached(
    sim_root: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    _one_epoch_run(sim_root, out)
    lines: list[str] = []
    trainer = Trainer(
        load_config(
            None, _sets(sim_root, out, epochs=3, **{"optimizer.lr": 0.001, "optimizer.weight_decay": 0.1})
        ),
        resume=True,
        print_fn=lines.append,
    )
    try:
        group = trainer.run.optimizer.param_groups[0]
        # the cosine over 3 epochs from 0.001, at epoch 1 (the stored run had 0.01 over 1 epoch)
        assert group["lr"] == pytest.approx(0.001 * 0.75) and group["weight_decay"] == 0.1
        assert any("optimizer.lr 0.01 -> 0.001 from epoch 2" in line for line in lines)
        summary = trainer.fit()
    finally:
        trainer.close()
    assert [h["lr"] for h in summary.history] == pytest.approx([0.001 * 0.75, 0.001 * 0.25])


def test_resume_after_a_stop_in_the_first_epoch_starts_again_and_equals_a_straight_run(
    sim_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    straight = tmp_path / "straight"
    code, _ = _cli(tmp_path, capsys, _sets(sim_root, straight))
    assert code == 0
    # what a kill in the first epoch leaves: config.yaml, log.csv with the epoch's first rows, no last.pt
    stopped = tmp_path / "stopped"
    trainer = Trainer(load_config(None, _sets(sim_root, stopped)), print_fn=None)
    try:
        trainer.train_epoch()
    finally:
        trainer.close()
    assert not (stopped / "last.pt").exists() and len(_log_rows(stopped / "log.csv")) == 2
    code, err = _cli(tmp_path, capsys, _sets(sim_root, stopped), "--resume")
    assert code == 0, err
    assert _log_rows(stopped / "log.csv") == _log_rows(straight / "log.csv")
    a = load_checkpoint(straight / "last.pt")["state_dict"]
    b = load_checkpoint(stopped / "last.pt")["state_dict"]
    assert all(torch.equal(v, b[k]) for k, v in a.items())
    # a folder that never held a run still has nothing to resume
    code, err = _cli(tmp_path, capsys, _sets(sim_root, tmp_path / "never"), "--resume")
    assert code == 2 and "nothing to resume" in err and not (tmp_path / "never").exists()


def test_resume_with_other_validation_sets_keeps_the_logged_metrics_of_the_earlier_ones(
    sim_root: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    _one_epoch_run(sim_root, out)
    first = next(r for r in _log_rows(out / "log.csv") if r["phase"] == "epoch")
    assert first["v/point_miou"]
    trainer = Trainer(
        load_config(None, _sets(sim_root, out, **{"data.val.0.label": "w"})), resume=True, print_fn=None
    )
    try:
        trainer.fit()
    finally:
        trainer.close()
    rows = [r for r in _log_rows(out / "log.csv") if r["phase"] == "epoch"]
    assert rows[0] == {**first, "w/point_miou": "", "w/point_accuracy": "", "w/cell_miou": ""}
    assert rows[1]["w/point_miou"] and not rows[1]["v/point_miou"]


# --- data without labels ---------------------------------------------------------------------------------


def test_a_validation_dataset_without_labels_is_one_line_before_training(
    sim_root: Path, unlabelled_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    code, err = _cli(tmp_path, capsys, _sets(sim_root, out, **{"data.val.0.root": unlabelled_root}))
    assert code == 2 and len(err.splitlines()) == 1, err  # was a KeyError traceback after the first epoch
    assert "config key 'data.val.0'" in err and "has no labels" in err
    assert not out.exists()


def test_a_training_dataset_without_labels_is_refused_before_anything_is_written(
    unlabelled_root: Path, sim_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    sets = _sets(sim_root, out, **{"data.train.0.root": unlabelled_root, "loss.class_weights": "none"})
    code, err = _cli(tmp_path, capsys, sets)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "training scan" in err and "has no labels" in err and str(unlabelled_root) in err
    assert not out.exists()  # was: config.yaml and log.csv of a run that could not train
