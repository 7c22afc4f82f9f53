"""`sce-train` that SIGKILLs itself: SCE_TEST_KILL=<stage>:<step> kills the process right
after the optimiser update that completes <step> of <stage> (between checkpoints, so the
resumed run must redo the steps since the last one).

    SCE_TEST_KILL=1:5 python -m tests.train.kill_driver --shards S --out RUN ...
"""

from __future__ import annotations

import os
import signal

import torch

KILL_ENV = "SCE_TEST_KILL"


def _install() -> None:
    import train.trainer as trainer

    stage_s, step_s = os.environ[KILL_ENV].split(":")
    target_stage, target_step = int(stage_s), int(step_s)
    original = trainer._train_stage
    current = {"stage": -99, "steps": 0}

    def tracked(*args, **kwargs):  # type: ignore[no-untyped-def]
        current["stage"], current["steps"] = args[4], 0
        return original(*args, **kwargs)

    step = torch.optim.AdamW.step

    def counting(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        out = step(self, *args, **kwargs)
        current["steps"] += 1
        if current["stage"] == target_stage and current["steps"] == target_step:
            os.kill(os.getpid(), signal.SIGKILL)
        return out

    trainer._train_stage = tracked  # type: ignore[assignment]
    torch.optim.AdamW.step = counting  # type: ignore[method-assign]


if __name__ == "__main__":
    if os.environ.get(KILL_ENV):
        _install()
    from train.cli import app

    app(prog_name="sce-train")
