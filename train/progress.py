"""Low-rate progress lines for a training stage, for log files where a progress bar is noise.

`sce-train --quiet` (what DVC runs) prints one line when a stage starts, one every `every_s`
seconds, and one when it ends: the step, the loss, the rate and the time left.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch


def format_duration(seconds: float) -> str:
    """`1h02m`, `4m05s` or `12s`."""
    whole = max(0, round(seconds))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}h{minutes:02d}m"
    if minutes:
        return f"{minutes}m{secs:02d}s"
    return f"{secs}s"


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass
class StageLog:
    """One stage's progress lines. `step(done, loss)` after every update; `finish()` at the end.

    The loss is read (a device sync) only when a line is due, so the log costs nothing between
    lines.
    """

    label: str
    total: int
    start: int = 0
    every_s: float = 30.0
    write: Callable[[str], None] = _stderr
    clock: Callable[[], float] = time.monotonic
    _began: float = field(init=False)
    _last: float = field(init=False)
    _loss: float | None = field(init=False, default=None)
    _done: int = field(init=False)

    def __post_init__(self) -> None:
        self._began = self._last = self.clock()
        self._done = self.start
        resumed = f" (resumed at step {self.start})" if self.start else ""
        self.write(f"{self.label}: {self.total} steps{resumed}")

    def step(self, done: int, loss: torch.Tensor | float) -> None:
        """Note that `done` steps are complete; a line (reading `loss`) is written at
        most every `every_s` seconds."""
        self._done = done
        now = self.clock()
        if now - self._last >= self.every_s and done < self.total:
            self._loss = loss.item() if isinstance(loss, torch.Tensor) else float(loss)
            self._last = now
            self.write(self._line(now))

    def finish(self) -> None:
        """Write the stage's last line: the steps done and the time taken."""
        now = self.clock()
        elapsed = format_duration(now - self._began)
        self.write(f"{self.label}: done, {self._done}/{self.total} steps in {elapsed}")

    def _line(self, now: float) -> str:
        steps = self._done - self.start
        rate = steps / max(now - self._began, 1e-9)
        left = (self.total - self._done) / rate if rate > 0 else float("inf")
        eta = format_duration(left) if left != float("inf") else "?"
        percent = 100 * self._done / self.total
        return (
            f"{self.label}: step {self._done}/{self.total} ({percent:.0f} %), "
            f"loss {self._loss:.4f}, {rate:.1f} steps/s, ETA {eta}"
        )
