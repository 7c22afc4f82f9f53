"""Facts from the code: the trainer loads neither the evaluator nor the simulator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# What evaluation after a stage needs; `evaluate.train_eval` wires it to the trainer instead.
FORBIDDEN = {"evaluate", "sim", "annotate", "robosuite", "mujoco"}


def test_importing_every_train_module_loads_no_evaluator_and_no_simulator() -> None:
    modules = sorted(
        ".".join(path.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
        for path in (REPO / "train").rglob("*.py")
    )
    assert "train.cli" in modules and "train.model.policy" in modules
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}: importlib.import_module(name)\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    loaded = set(subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True,
                                capture_output=True, text=True).stdout.split())
    assert "train" in loaded and "torch" in loaded  # the probe did import the trainer
    assert not loaded & FORBIDDEN, loaded & FORBIDDEN
