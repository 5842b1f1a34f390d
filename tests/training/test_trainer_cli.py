"""``sphnet train`` on a tiny config, and its one-line errors (exit status 2)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from sphnet.checkpoint import load_checkpoint
from sphnet.cli import main
from sphnet.data.simulate.writer import write_dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("cli")
    write_dataset(folder / "sim", ["vlp16"], scans=2, seed=9, progress=False)
    config = {
        "model": {"name": "sphnet_tiny"},
        "data": {
            "train": [{"name": "simulated", "root": str(folder / "sim")}],
            "val": [{"name": "simulated", "root": str(folder / "sim"), "label": "sim-val"}],
            "val_scans": 1,
        },
        "epochs": 1,
        "batch_size": 2,
        "out_dir": str(folder / "default-run"),
        "progress": False,
    }
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.filterwarnings("ignore:class weights:UserWarning")  # 2 tiny scans lack a class
def test_train_writes_a_run_folder_and_resume_continues(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["train", str(tiny_config), "--out", str(out), "--set", "optimizer.lr=0.01"]) == 0
    printed = capsys.readouterr().out
    assert "done: 1 epochs" in printed and "class weights" in printed and "val sim-val" in printed
    for name in ("config.yaml", "last.pt", "best.pt", "log.csv", "metrics.json"):
        assert (out / name).is_file(), name
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["optimizer"]["lr"] == 0.01 and saved["out_dir"] == str(out)
    assert "sim-val/point_miou" in (out / "log.csv").read_text().splitlines()[0]
    ckpt = load_checkpoint(out / "last.pt")
    assert ckpt["model"]["name"] == "sphnet_tiny" and ckpt["projection"]["kind"] == "sphere"
    assert ckpt["metrics"]["groups"]["sim-val"]["point"]["miou"] is not None

    assert (
        main(
            [
                "train",
                str(tiny_config),
                "--out",
                str(out),
                "--resume",
                "--set",
                "epochs=2",
                "--set",
                "optimizer.lr=0.01",
            ]
        )
        == 0
    )
    assert "done: 2 epochs" in capsys.readouterr().out
    assert load_checkpoint(out / "last.pt")["training"]["epoch"] == 2


@pytest.mark.filterwarnings("ignore:class weights:UserWarning")
def test_train_weighs_named_raw_classes_by_their_own_frequency(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    args = ["train", str(tiny_config), "--out", str(out), "--set", "loss.own_weight_classes=[trunk, pole]"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    weights_line = next(line for line in printed.splitlines() if "class weights" in line)
    assert "trunk (vegetation)" in weights_line and "pole (man-made)" in weights_line
    training = load_checkpoint(out / "last.pt")["training"]
    counts, weights = training["class_counts"], training["class_weights"]
    assert len(counts) == len(weights) == 6 + 2
    # trunk (index 6) and pole (7) weigh by their own, rarer cells: more than the classes they score as
    assert counts[6] > 0 and weights[6] > weights[5] and (counts[7] == 0 or weights[7] > weights[4])
    assert main([*args[:3], str(out), "--resume", "--set", "epochs=2"]) == 2  # the weights were measured
    assert "loss.own_weight_classes" in _error_line(capsys)
    assert main([*args, "--resume", "--set", "epochs=2"]) == 0
    assert load_checkpoint(out / "last.pt")["training"]["class_weights"] == weights
    assert (
        main(
            [
                "train",
                str(tiny_config),
                "--out",
                str(tmp_path / "typo"),
                "--set",
                "loss.own_weight_classes=[trnk]",
            ]
        )
        == 2
    )
    assert "no training label map names a raw class 'trnk'" in _error_line(capsys)


@pytest.mark.filterwarnings("ignore:class weights:UserWarning")
def test_resuming_a_run_from_before_raw_classes_weighed_apart_with_them_is_refused(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["train", str(tiny_config), "--out", str(out)]) == 0
    capsys.readouterr()
    checkpoint = torch.load(out / "last.pt", weights_only=False)
    del checkpoint["config"]["loss"]["own_weight_classes"]  # as a checkpoint written before the key existed
    torch.save(checkpoint, out / "last.pt")
    resume = ["--resume", "--set", "epochs=2", "--set", "loss.own_weight_classes=[trunk]"]
    assert main(["train", str(tiny_config), "--out", str(out), *resume]) == 2
    assert "weighed 0 raw classes apart" in _error_line(capsys)


def test_unknown_config_key_gives_one_line_and_exit_2(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["train", str(tiny_config), "--out", str(tmp_path / "r"), "--set", "optimizer.momentun=0.5"])
        == 2
    )
    line = _error_line(capsys)
    assert line.startswith("sphnet train: error:") and "did you mean 'optimizer.momentum'" in line
    assert not (tmp_path / "r").exists()


def test_bad_value_missing_config_and_existing_run_give_exit_2(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", str(tiny_config), "--set", "batch_size=many"]) == 2
    assert "config key 'batch_size': expected int" in _error_line(capsys)
    assert main(["train", str(tmp_path / "missing.yaml")]) == 2
    assert "config file not found" in _error_line(capsys)
    assert main(["train", str(tiny_config), "--out", str(tmp_path / "none"), "--resume"]) == 2
    assert "nothing to resume" in _error_line(capsys)
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "last.pt").write_bytes(b"")
    assert main(["train", str(tiny_config), "--out", str(tmp_path / "taken")]) == 2
    assert "pass --resume" in _error_line(capsys)
    assert main(["train", str(tiny_config), "--out", str(tmp_path / "taken"), "--resume"]) == 2
    assert "not a readable sphnet checkpoint" in _error_line(capsys)


def test_tensorboard_without_the_package_gives_a_clear_error(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("tensorboard is installed")
    assert main(["train", str(tiny_config), "--out", str(tmp_path / "tb"), "--set", "tensorboard=true"]) == 2
    assert "pip install 'sphnet[tensorboard]'" in _error_line(capsys)


def test_empty_scan_gives_one_line_naming_the_file(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    config = yaml.safe_load(tiny_config.read_text())
    broken = tmp_path / "broken"
    shutil.copytree(config["data"]["train"][0]["root"], broken)
    scan = broken / "sequences" / "00" / "velodyne" / "000000.bin"
    scan.write_bytes(b"")
    sets = ["--set", f"data.train.0.root={broken}", "--set", f"data.val.0.root={broken}"]
    assert main(["train", str(tiny_config), "--out", str(tmp_path / "r"), *sets]) == 2
    assert str(scan) in _error_line(capsys)


def test_duplicate_validation_names_are_refused(
    tiny_config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = yaml.safe_load(tiny_config.read_text())["data"]["val"][0]["root"]
    sets = ["--set", f"data.val.1.root={root}", "--set", "data.val.1.label=sim-val"]
    assert main(["train", str(tiny_config), "--out", str(tmp_path / "d"), *sets]) == 2
    assert "distinct 'label'" in _error_line(capsys)
