"""Low-rate training progress lines (what `sce-train --quiet` writes into a DVC log)."""

from __future__ import annotations

import torch

from train.progress import StageLog, format_duration


def test_lines_come_at_the_set_rate_with_step_loss_rate_and_eta() -> None:
    now = [0.0]
    lines: list[str] = []
    log = StageLog("stage 2/3 can", 100, every_s=30.0, write=lines.append, clock=lambda: now[0])
    for step in range(1, 101):
        now[0] = step * 1.0  # one step per second
        log.step(step, torch.tensor(0.5, requires_grad=True))
    log.finish()
    assert lines[0] == "stage 2/3 can: 100 steps"
    assert lines[1] == "stage 2/3 can: step 30/100 (30 %), loss 0.5000, 1.0 steps/s, ETA 1m10s"
    assert len(lines) == 5  # start, steps 30, 60, 90, done
    assert lines[-1] == "stage 2/3 can: done, 100/100 steps in 1m40s"


def test_a_resumed_stage_says_so_and_rates_only_its_own_steps() -> None:
    now = [0.0]
    lines: list[str] = []
    log = StageLog("s", 100, start=50, every_s=10.0, write=lines.append, clock=lambda: now[0])
    now[0] = 10.0
    log.step(60, 1.0)
    assert lines == ["s: 100 steps (resumed at step 50)",
                     "s: step 60/100 (60 %), loss 1.0000, 1.0 steps/s, ETA 40s"]


def test_durations_read_as_hours_minutes_seconds() -> None:
    assert format_duration(12.4) == "12s"
    assert format_duration(245) == "4m05s"
    assert format_duration(3720) == "1h02m"
