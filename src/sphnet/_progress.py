"""Progress of a command's long loop that reads well on a terminal and in a log file.

On a terminal (stderr is a TTY) :class:`Progress` is a tqdm bar that disappears when the loop ends. Elsewhere
(stderr redirected to a file, a pipe, a CI log, a batch system) a bar's redraws would fill the file with
carriage returns, so it writes plain lines instead: one every ``interval`` seconds while the loop runs and
one when it ends,

    evaluate sim-val: 40/120 scans (33%), 1.6 scans/s, ETA 50s
    evaluate sim-val: 120 scans in 1m15s (1.6 scans/s)

The interval is 30 s by default, or ``SPHNET_PROGRESS_SECONDS`` from the environment (0: a line after every
step). A loop left by an exception writes no closing line (the error is what the user needs to read).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import Any, TextIO, TypeVar

__all__ = ["DEFAULT_INTERVAL_S", "Progress"]

T = TypeVar("T")

#: Seconds between two progress lines when stderr is not a terminal.
DEFAULT_INTERVAL_S = 30.0
_ENV = "SPHNET_PROGRESS_SECONDS"


def _interval() -> float:
    try:
        return max(0.0, float(os.environ.get(_ENV, DEFAULT_INTERVAL_S)))
    except ValueError:
        return DEFAULT_INTERVAL_S


def _duration(seconds: float) -> str:
    """``45s``, ``2m05s``, ``1h02m``."""
    s = round(seconds)
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


def _plural(unit: str, count: float) -> str:
    if count == 1:
        return unit
    return unit + ("es" if unit.endswith(("s", "ch", "sh", "x")) else "s")


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class Progress:
    """Count the steps of a loop and report them (module docstring); also iterates over ``iterable``.

    Args:
        iterable: what the loop runs over (``for item in Progress(loader, ...)`` counts one step per item), or
            None for a loop that calls :meth:`update` itself.
        total: the number of steps, or None when unknown (no percentage, no ETA).
        desc: what the loop does, first word of every line (``"segment"``, ``"epoch 3/20"``).
        unit: what a step is (``"scan"``, ``"batch"``).
        enabled: False reports nothing (``--quiet``, a process other than the first under torchrun).
        stream: where to write (default: stderr).
    """

    def __init__(
        self,
        iterable: Iterable[T] | None = None,
        *,
        total: int | None = None,
        desc: str,
        unit: str = "scan",
        enabled: bool = True,
        stream: TextIO | None = None,
    ) -> None:
        self.iterable = iterable
        self.total = total if total is not None or iterable is None else _length(iterable)
        self.desc, self.unit, self.enabled = desc, unit, enabled
        self.stream = sys.stderr if stream is None else stream
        self.count = 0
        self.postfix: dict[str, Any] = {}
        self._start = self._last = time.monotonic()
        self._interval = _interval()
        self._bar = None
        self._closed = False
        if enabled and _is_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, unit=unit, leave=False, file=self.stream)

    def __iter__(self) -> Iterator[T]:
        if self.iterable is None:
            raise TypeError("Progress: nothing to iterate over (give an iterable, or call update())")
        try:
            for item in self.iterable:
                yield item
                self.update()
        finally:  # as tqdm does: the report ends with the iteration (not finished when closed early)
            self.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, *rest: object) -> None:
        self.close(finished=kind is None)

    def update(self, n: int = 1) -> None:
        """``n`` more steps are done."""
        self.count += n
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
            return
        now = time.monotonic()
        if now - self._last >= self._interval:
            self._last = now
            self._write(self._running_line(now - self._start))

    def set_postfix(self, **values: Any) -> None:
        """Values shown after the counts (``loss=0.4321``), until replaced."""
        self.postfix = values
        if self._bar is not None:
            self._bar.set_postfix(**values)

    def close(self, finished: bool | None = None) -> None:
        """End the report: the bar goes; off a terminal a closing line unless the loop did not finish.

        ``finished`` None: finished unless an exception is being handled (a ``finally`` after an error,
        a generator closed early).
        """
        if finished is None:
            finished = sys.exc_info()[0] is None
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self.enabled and finished:
            self._write(self._closing_line(time.monotonic() - self._start))

    # ------------------------------------------------------------------------------------------------
    def _rate(self, elapsed: float) -> str:
        rate = self.count / elapsed if elapsed > 0 else 0.0
        return f"{rate:.3g} {_plural(self.unit, 2)}/s"

    def _extra(self) -> str:
        return "".join(f", {k} {v}" for k, v in self.postfix.items())

    def _running_line(self, elapsed: float) -> str:
        done = f"{self.count}"
        eta = ""
        if self.total:
            done += f"/{self.total} {_plural(self.unit, self.total)} ({100 * self.count / self.total:.0f}%)"
            if 0 < self.count < self.total:
                eta = f", ETA {_duration(elapsed / self.count * (self.total - self.count))}"
        else:
            done += f" {_plural(self.unit, self.count)}"
        return f"{self.desc}: {done}, {self._rate(elapsed)}{eta}{self._extra()}"

    def _closing_line(self, elapsed: float) -> str:
        counted = f"{self.count} {_plural(self.unit, self.count)}"
        return f"{self.desc}: {counted} in {_duration(elapsed)} ({self._rate(elapsed)}){self._extra()}"

    def _write(self, line: str) -> None:
        try:
            print(line, file=self.stream, flush=True)
        except (OSError, ValueError):  # a closed log must not end the run
            pass


def _length(iterable: Iterable[Any]) -> int | None:
    try:
        return len(iterable)  # type: ignore[arg-type]
    except TypeError:
        return None
