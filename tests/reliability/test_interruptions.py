"""Interruptions (issue 15): no temporary survives, the outputs of one scan and of one epoch end appear
together or not at all, a run killed between renames is finished by the next start or ``--resume``, one
run at a time writes a folder, and training stops on a non-finite loss instead of writing a NaN model."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from sphnet import _io
from sphnet._io import atomic_files, atomic_open, folder_lock, recover_folder
from sphnet.checkpoint import load_checkpoint
from sphnet.cli import main
from sphnet.errors import OutputError, TrainingDivergedError
from sphnet.training._data import TrainingBatch
from sphnet.training.config import load_config
from sphnet.training.trainer import Trainer

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class Killed(BaseException):
    """Stands for kill -9: nothing of the process runs after it (no cleanup of ours catches it)."""


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ---- atomic_open


@pytest.mark.parametrize("where", ["after the file is created", "while writing", "at fsync", "at the rename"])
def test_atomic_open_leaves_no_temporary_however_it_is_interrupted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    real_open, real_fsync, real_replace = os.open, os.fsync, os.replace

    def interrupt(*_args: object) -> None:
        raise KeyboardInterrupt

    if where == "after the file is created":  # the signal lands just after the system call returned

        def open_then_interrupt(*args: object, **kwargs: object) -> int:
            real_open(*args, **kwargs)
            raise KeyboardInterrupt

        monkeypatch.setattr(os, "open", open_then_interrupt)
    elif where == "at fsync":
        monkeypatch.setattr(os, "fsync", interrupt)
    elif where == "at the rename":
        monkeypatch.setattr(os, "replace", interrupt)
    with pytest.raises(KeyboardInterrupt), atomic_open(target) as fh:
        fh.write(b"new")
        if where == "while writing":
            raise KeyboardInterrupt
    monkeypatch.setattr(os, "open", real_open)
    monkeypatch.setattr(os, "fsync", real_fsync)
    monkeypatch.setattr(os, "replace", real_replace)
    assert _names(tmp_path) == ["out.bin"] and target.read_bytes() == b"old"


# ---- atomic_files


def test_atomic_files_commit_all_or_nothing_and_hold_sigint_until_the_end(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a shell starts background jobs with SIGINT ignored, and Python then keeps it ignored; the commit must
    # hold the signal and hand it to the handler that was there, so give this test Python's usual one
    previous_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _commit_all_or_nothing_and_hold_sigint(tmp_path, monkeypatch)
    finally:
        signal.signal(signal.SIGINT, previous_handler)


def _commit_all_or_nothing_and_hold_sigint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in "abc":
        (tmp_path / name).write_text("old")
    with pytest.raises(RuntimeError), atomic_files() as files:  # fails while writing: nothing changes
        for name in "ab":
            files.temporary(tmp_path / name).write_text("new")
        raise RuntimeError("the third output cannot be made")
    assert [(tmp_path / n).read_text() for n in "abc"] == ["old"] * 3 and _names(tmp_path) == ["a", "b", "c"]

    real_replace = os.replace
    seen: list[str] = []

    def replace_and_signal(src: str, dst: str) -> None:
        real_replace(src, dst)
        seen.append(Path(dst).name)
        if Path(dst).name == "a":
            os.kill(os.getpid(), signal.SIGINT)  # arrives during the renames: held until they are done

    monkeypatch.setattr(os, "replace", replace_and_signal)
    other = threading.Event()  # another thread, as torch and tqdm start: the kernel may hand it the signal
    waiter = threading.Thread(target=other.wait)
    waiter.start()
    try:
        with pytest.raises(KeyboardInterrupt), atomic_files() as files:
            for name in "abc":
                with files.open(tmp_path / name, "w") as fh:
                    fh.write("new")
    finally:
        other.set()
        waiter.join()
    monkeypatch.setattr(os, "replace", real_replace)
    assert [(tmp_path / n).read_text() for n in "abc"] == ["new"] * 3 and _names(tmp_path) == ["a", "b", "c"]


def test_a_commit_killed_between_renames_is_finished_by_recovery(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_replace = os.replace
    calls = []

    def replace_then_die(src: str, dst: str) -> None:
        calls.append(dst)
        if Path(dst).name == "b" and any(Path(c).name == "a" for c in calls[:-1]):
            raise Killed  # after "a" got its new content, before "b" did
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace_then_die)
    with pytest.raises(Killed), atomic_files() as files:
        for name in "ab":
            with files.open(tmp_path / name, "w") as fh:
                fh.write(f"new {name}")
    monkeypatch.setattr(os, "replace", real_replace)
    assert (tmp_path / "a").read_text() == "new a" and not (tmp_path / "b").exists()
    assert any(n.startswith(".sphnet-commit.") for n in _names(tmp_path))
    recover_folder(tmp_path)
    assert _names(tmp_path) == ["a", "b"] and (tmp_path / "b").read_text() == "new b"


def test_recovery_deletes_the_temporaries_of_dead_processes_only(tmp_path: Path) -> None:
    dead = _dead_pid()
    stale = [f".last.pt.{dead}-0badc0de.tmp", ".best.pt.k2j4_x9q.tmp", f".sphnet-commit.{dead}-00000000.json"]
    alive = f".x.{os.getppid()}-12345678.tmp"  # a live process's (our parent's) temporary stays
    for name in [*stale, alive, "keep.tmp", ".hidden"]:
        (tmp_path / name).write_text("{}")
    recover_folder(tmp_path)
    assert _names(tmp_path) == [".hidden", alive, "keep.tmp"]


# ---- segment: one scan's files are a unit; one run at a time


@pytest.fixture(scope="module")
def scans(simulated_dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("scans")
    for path in sorted(simulated_dataset(["vlp16"], scans=2, seed=5).rglob("velodyne/*.bin")):
        shutil.copy(path, folder / path.name)
    return folder


def _stop_at_second_png(monkeypatch: pytest.MonkeyPatch, stop: Callable[[], None]) -> Callable[..., None]:
    """Make ``sphnet segment`` call ``stop`` when it draws the second scan's .png (its .label and .ply are
    written then); returns the real drawing function, to put back."""
    import sphnet.inference._files as files_module

    real_png = files_module.save_prediction_png
    drawn = []

    def png_then_stop(path: Path, *args: object, **kwargs: object) -> None:
        drawn.append(path)
        if len(drawn) == 2:
            stop()
        real_png(path, *args, **kwargs)

    monkeypatch.setattr(files_module, "save_prediction_png", png_then_stop)
    return real_png


def _sigint() -> None:
    raise KeyboardInterrupt


def test_segment_interrupted_at_a_scan_leaves_it_without_outputs_and_cleans_up(
    scans: Path, tmp_path: Path, tiny_checkpoint, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    import sphnet.inference._files as files_module

    real_png = _stop_at_second_png(monkeypatch, _sigint)
    out = tmp_path / "out"
    argv = ["segment", str(scans), "--model", str(tiny_checkpoint()), "--out", str(out), "--quiet"]
    assert main(argv) == 130
    assert "interrupted" in capsys.readouterr().err
    assert _names(out) == [".sphnet", "000000.label", "000000.ply", "000000.png"]
    # a run killed in the same place leaves temporaries and maybe a journal: the next start finishes it
    (out / f".000001.label.{_dead_pid()}-abcdef01.tmp").write_bytes(b"half")
    monkeypatch.setattr(files_module, "save_prediction_png", real_png)
    assert main(argv) == 0
    assert _names(out) == [".sphnet", *(f"00000{i}.{e}" for i in (0, 1) for e in ("label", "ply", "png"))]


def test_segment_terminated_by_sigterm_says_so_in_one_line_and_keeps_finished_scans(
    scans: Path, tmp_path: Path, tiny_checkpoint, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    _stop_at_second_png(monkeypatch, lambda: os.kill(os.getpid(), signal.SIGTERM))  # as kill would, mid-scan
    before = signal.getsignal(signal.SIGTERM)
    out = tmp_path / "out"
    argv = ["segment", str(scans), "--model", str(tiny_checkpoint()), "--out", str(out), "--quiet"]
    assert main(argv) == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert err == "sphnet segment: terminated\n"
    assert _names(out) == [".sphnet", "000000.label", "000000.ply", "000000.png"]
    assert signal.getsignal(signal.SIGTERM) is before  # main() puts the caller's handler back


_KILL_BETWEEN_RENAMES = """
import os, signal, sys
from pathlib import Path

real = os.replace


def replace(src, dst):
    real(src, dst)
    if Path(dst).name == "000001.ply":  # the second scan's .label and .ply are in place, its .png is not
        os.kill(os.getpid(), signal.SIGKILL)


os.replace = replace
from sphnet.cli import main

main(sys.argv[1:])
"""


def test_segment_killed_between_the_renames_of_a_scan_is_finished_by_the_next_start(
    scans: Path, tmp_path: Path, tiny_checkpoint
) -> None:
    import sphnet

    out = tmp_path / "out"
    argv = ["segment", str(scans), "--model", str(tiny_checkpoint()), "--out", str(out), "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(sphnet.__file__).parents[1]), "OMP_NUM_THREADS": "1"}
    child = subprocess.run([sys.executable, "-c", _KILL_BETWEEN_RENAMES, *argv, "--threads", "1"], env=env)
    assert child.returncode == -signal.SIGKILL
    left = _names(out)
    assert "000001.ply" in left and "000001.png" not in left
    assert any(n.startswith(".sphnet-commit.") for n in left) and any(n.endswith(".tmp") for n in left)
    assert main(argv) == 0  # the lock died with the process; the start finishes and cleans up
    assert _names(out) == [".sphnet", *(f"00000{i}.{e}" for i in (0, 1) for e in ("label", "ply", "png"))]


def test_a_second_run_into_the_same_folder_is_refused(
    scans: Path, tmp_path: Path, tiny_checkpoint, capsys
) -> None:
    out = tmp_path / "out"
    with folder_lock(out, "sphnet segment") as lock:
        lock.keep()
        argv = ["segment", str(scans), "--model", str(tiny_checkpoint()), "--out", str(out), "--quiet"]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert f"sphnet segment (pid {os.getpid()}) is writing to this folder" in err
        assert _names(out) == [".sphnet"]
    assert main(argv) == 0  # free again once the first run has ended


# ---- training: the epoch end is a unit; guards against non-finite values


@pytest.fixture(scope="module")
def sim_root(simulated_dataset) -> str:
    return str(simulated_dataset(["vlp16"], scans=2, seed=5))


def _config(sim_root: str, out: Path, *sets: str):
    base = [
        f"data.train.0.root={sim_root}",
        f"data.val.0.root={sim_root}",
        "data.val_scans=1",
        "data.scans_per_epoch=2",
        "model.name=sphnet_tiny",
        "epochs=1",
        "batch_size=1",
        "optimizer.lr=0.02",
        "loss.class_weights=none",
        "projection.range_mean=10",
        "projection.range_std=5",
        f"out_dir={out}",
        "progress=false",
        "log_every=1",
    ]
    return load_config(None, [*base, *sets])


def _epoch_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return [r for r in csv.DictReader(fh) if r["phase"] == "epoch"]


def test_a_run_killed_in_its_epoch_end_is_finished_by_resume(
    sim_root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    real_replace = os.replace

    def die_after_last_pt(src: str, dst: str) -> None:
        real_replace(src, dst)
        if Path(dst).name == "last.pt":
            raise Killed  # best.pt, metrics.json and the log row still wait in their temporaries

    trainer = Trainer(_config(sim_root, out), print_fn=None)
    monkeypatch.setattr(os, "replace", die_after_last_pt)
    with pytest.raises(Killed):
        trainer.fit()
    monkeypatch.setattr(os, "replace", real_replace)
    trainer.close()  # what the end of the process does: the lock goes
    assert not (out / "best.pt").exists() and not (out / "metrics.json").exists()
    assert load_checkpoint(out / "last.pt")["training"]["epoch"] == 1
    stale = [f".last.pt.{_dead_pid()}-0badc0de.tmp", ".best.pt.k2j4_x9q.tmp"]  # kill -9 of older runs
    for name in stale:
        (out / name).write_bytes(b"half")

    resumed = Trainer(_config(sim_root, out), resume=True, print_fn=None)
    summary = resumed.fit()
    resumed.close()
    assert summary.epochs == 1 and summary.best_checkpoint == out / "best.pt"
    assert load_checkpoint(out / "best.pt")["training"]["epoch"] == 1
    assert json.loads((out / "metrics.json").read_text())["epoch"] == 1
    assert [r["epoch"] for r in _epoch_rows(out / "log.csv")] == ["0"]
    assert not [n for n in _names(out) if n.endswith((".tmp", ".json")) and n.startswith(".")]


def test_a_nonfinite_loss_stops_training_naming_the_epoch_and_step(
    sim_root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_loss = Trainer._loss
    calls = []

    def nan_on_the_second_batch(self: Trainer, batch: TrainingBatch) -> tuple[torch.Tensor, dict[str, float]]:
        calls.append(1)
        if len(calls) == 2:  # a NaN input: the loss, the gradients and BatchNorm's running statistics
            batch = dataclasses.replace(batch, input=batch.input * float("nan"))
        return real_loss(self, batch)

    monkeypatch.setattr(Trainer, "_loss", nan_on_the_second_batch)
    out = tmp_path / "stop"
    trainer = Trainer(_config(sim_root, out), print_fn=None)
    with pytest.raises(TrainingDivergedError, match=r"non-finite loss in epoch 1 of 1, optimiser step 2"):
        trainer.fit()
    trainer.close()
    assert not (out / "last.pt").exists() and not (out / "best.pt").exists()

    calls.clear()
    out = tmp_path / "skip"
    printed: list[str] = []
    trainer = Trainer(_config(sim_root, out, "skip_nonfinite_steps=1", "epochs=2"), print_fn=printed.append)
    summary = trainer.fit()
    trainer.close()
    assert summary.steps == 3  # 2 epochs of 2 steps, one skipped (and its statistics undone)
    assert any("skipped epoch 1 of 2, optimiser step 2" in line for line in printed)
    ckpt = load_checkpoint(out / "last.pt")  # loads: its weights are finite
    assert ckpt["training"]["skipped_steps"] == 1


@pytest.mark.filterwarnings("ignore:Seems like `optimizer.step\\(\\)` has been overridden:UserWarning")
def test_weights_that_overflow_in_an_update_are_never_checkpointed(
    sim_root: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trainer = Trainer(_config(sim_root, tmp_path / "run"), print_fn=None)
    optimizer = trainer.run.optimizer
    real_step = optimizer.step
    steps = []

    def step_that_overflows(*args: object, **kwargs: object) -> object:
        out = real_step(*args, **kwargs)
        steps.append(1)
        if len(steps) == 2:  # the epoch's last step: finite gradients, infinite weights
            with torch.no_grad():
                optimizer.param_groups[0]["params"][0].fill_(float("inf"))
        return out

    monkeypatch.setattr(optimizer, "step", step_that_overflows)
    with pytest.raises(TrainingDivergedError, match=r"the weights \(.*\) are not finite after epoch 1 of 1"):
        trainer.fit()
    trainer.close()
    assert not (tmp_path / "run" / "last.pt").exists()


def test_resuming_with_more_epochs_lays_the_cosine_over_the_new_length(sim_root: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = Trainer(_config(sim_root, out), print_fn=None)
    first.fit()
    first.close()
    longer = Trainer(_config(sim_root, out, "epochs=3"), resume=True, print_fn=None)
    summary = longer.fit()
    longer.close()
    lrs = [h["lr"] for h in summary.history]  # epochs 2 and 3 of 3: lr (1 + cos(pi e / 3)) / 2
    assert lrs == pytest.approx([0.02 * 0.75, 0.02 * 0.25])


def test_a_second_trainer_on_one_run_folder_is_refused(sim_root: str, tmp_path: Path) -> None:
    trainer = Trainer(_config(sim_root, tmp_path / "run"), print_fn=None)
    try:
        with pytest.raises(OutputError, match=r"sphnet train .* is writing to this folder"):
            Trainer(_config(sim_root, tmp_path / "run"), print_fn=None)
    finally:
        trainer.close()


def test_a_corrupt_training_scan_read_by_a_worker_gives_one_line(
    sim_root: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data"
    shutil.copytree(sim_root, data)
    bad = sorted(data.rglob("velodyne/*.bin"))[1]
    bad.write_bytes(b"\0" * 7)
    config = tmp_path / "c.yaml"
    config.write_text(
        f"model: {{name: sphnet_tiny}}\ndata: {{train: [{{name: simulated, root: {data}}}], workers: 1}}\n"
        "epochs: 1\nbatch_size: 1\n"
    )
    assert main(["train", str(config), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "multiple" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "run").exists()


def test_stale_temporaries_match_the_names_atomic_open_gives(tmp_path: Path) -> None:
    """The cleanup's patterns and the writers' names are one convention."""
    target = tmp_path / "x.pt"
    name = _io._temporary(target).name
    assert _io._TEMPORARY.match(name) and not _io._OLD_TEMPORARY.match(name)
