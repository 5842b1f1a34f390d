"""Progress reports: a bar on a terminal, plain lines (every N seconds and at the end) in a log."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from sphnet import _progress
from sphnet._progress import Progress
from sphnet.cli import main


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> _Clock:
    fake = _Clock()
    monkeypatch.setattr(_progress.time, "monotonic", fake)
    monkeypatch.delenv("SPHNET_PROGRESS_SECONDS", raising=False)
    return fake


def test_log_lines_every_interval_with_rate_and_eta_and_a_closing_line(clock: _Clock) -> None:
    log = io.StringIO()
    with Progress(total=100, desc="evaluate val", stream=log) as bar:
        for _ in range(100):
            clock.now += 0.5  # 2 scans/s
            bar.update()
    lines = log.getvalue().splitlines()
    # a line after 30 s (the 60th scan), the next would come at 60 s; then the closing one
    assert lines == [
        "evaluate val: 60/100 scans (60%), 2 scans/s, ETA 20s",
        "evaluate val: 100 scans in 50s (2 scans/s)",
    ]
    assert "\r" not in log.getvalue()


def test_iterating_counts_items_and_shows_the_postfix(clock: _Clock, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPHNET_PROGRESS_SECONDS", "0")  # a line after every step
    log = io.StringIO()
    bar = Progress(iter(["a", "b", "c"]), desc="epoch 1/2", unit="batch", stream=log)
    seen = []
    for item in bar:
        clock.now += 2.0
        bar.set_postfix(loss="0.5000")
        seen.append(item)
    assert seen == ["a", "b", "c"]
    assert log.getvalue().splitlines() == [
        "epoch 1/2: 1 batch, 0.5 batches/s, loss 0.5000",
        "epoch 1/2: 2 batches, 0.5 batches/s, loss 0.5000",
        "epoch 1/2: 3 batches, 0.5 batches/s, loss 0.5000",
        "epoch 1/2: 3 batches in 6s (0.5 batches/s), loss 0.5000",
    ]


def test_no_closing_line_after_an_error_and_nothing_when_disabled(clock: _Clock) -> None:
    log = io.StringIO()
    with pytest.raises(KeyError), Progress(total=3, desc="segment", stream=log) as bar:
        bar.update()
        raise KeyError
    quiet = io.StringIO()
    with Progress(total=3, desc="segment", stream=quiet, enabled=False) as bar:
        clock.now += 100
        bar.update(3)
    assert log.getvalue() == "" and quiet.getvalue() == ""


def test_a_terminal_gets_a_bar_that_goes_away(clock: _Clock) -> None:
    tty = _Terminal()
    with Progress(total=4, desc="simulate", stream=tty) as bar:
        for _ in range(4):
            clock.now += 100
            bar.update()
    assert "simulate" in tty.getvalue() and "\r" in tty.getvalue()
    assert "scans in" not in tty.getvalue()  # no log line


def test_durations_read_as_minutes_and_hours() -> None:
    assert [_progress._duration(s) for s in (0.4, 59.6, 125, 3725)] == ["0s", "1m00s", "2m05s", "1h02m"]


def test_segment_and_evaluate_report_progress_in_a_log(
    tmp_path: Path, simulated_dataset, tiny_checkpoint, capsys, one_torch_thread
) -> None:
    data = simulated_dataset(["vlp16"], scans=2, seed=5)
    ckpt = str(tiny_checkpoint())
    assert main(["segment", str(data), "--model", ckpt, "--out", str(tmp_path / "seg")]) == 0
    assert "segment: 2 scans in" in capsys.readouterr().err
    assert main(["evaluate", str(data), "--model", ckpt, "--out", str(tmp_path / "ev")]) == 0
    err = capsys.readouterr().err
    assert f"evaluate semantickitti:{data.name}: 2 scans in" in err and "\r" not in err
