"""The evaluator runs LIBERO tasks in LIBERO's own environments: a two-stage LIBERO-Goal run,
evaluated with the scripted experts as the policy (through exactly the code a checkpoint
takes), gives R from LIBERO's success predicate over its fixed initial states.

Skipped without the LIBERO extra. ~40 s: two environments (~8 s each), six expert episodes of
~80 steps with one 32 px camera.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "libero", reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)"
)

from evaluate.seeds import eval_seed
from evaluate.stage_eval import EvalSettings, evaluate_run
from tests.evaluate.helpers import SMALL_EXPERT, make_run

STOVE = "libero-goal.turn-on-the-stove"
PLATE = "libero-goal.put-the-bowl-on-the-plate"


def test_a_libero_run_is_evaluated_in_libero(tmp_path: Path) -> None:
    run = make_run(tmp_path / "run", [[STOVE], [PLATE]], method="er", seed=0)
    document = evaluate_run(run, EvalSettings(episodes=2, loader=SMALL_EXPERT))
    assert document["tasks"] == [STOVE, PLATE]
    np.testing.assert_array_equal(
        np.array(document["R"], dtype=float), [[1.0, np.nan], [1.0, 1.0]]
    )
    assert document["seeds"][PLATE] == [eval_seed(PLATE, 0), eval_seed(PLATE, 1)]
    # Episodes end on LIBERO's check_success, long before the 600-step horizon.
    lines = (run / "eval" / "stage_01" / f"{PLATE}.jsonl").read_text().splitlines()
    episodes = [json.loads(line) for line in lines]
    assert len(episodes) == 2
    assert all(e["success"] and 0 < e["steps"] < 600 for e in episodes), episodes
