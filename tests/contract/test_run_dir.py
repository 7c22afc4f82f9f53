"""stages.json through `Plan`: what the trainer writes is what evaluation reads."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from contract import ContractError
from contract.run_dir import Plan, RunDir, Stage


def test_a_plan_round_trips_and_a_minimal_one_loads(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    plan = Plan(method="sce", seed=0, shards="s", stages=[Stage(0, ("lift",), ("a",), ("b",))],
                heldout={"lift": ["c"]}, skillbase_versions={0: 2})
    plan.save(run.plan)
    assert Plan.load(run.plan) == plan
    run.plan.write_text(json.dumps({"stages": [{"tasks": ["lift"]}, {"tasks": ["stack"]}]}))
    minimal = Plan.load(run.plan)
    assert [s.index for s in minimal.stages] == [0, 1] and minimal.method is None
    assert run.eval_dir(1) == tmp_path / "eval" / "stage_01"
    assert run.stage_checkpoint(3) == tmp_path / "checkpoints" / "stage_03.pt"


@pytest.mark.parametrize(
    ("document", "words"),
    [(None, "not found"), ({"stages": []}, "non-empty list"), ({"stages": [{}]}, "needs 'tasks'"),
     ({"stages": [{"index": 1, "tasks": ["a"]}]}, "numbered")],
)
def test_a_bad_stages_file_is_an_error_naming_it(tmp_path: Path, document: object,
                                                 words: str) -> None:
    run = RunDir(tmp_path)
    if document is not None:
        run.plan.write_text(json.dumps(document))
    with pytest.raises(ContractError, match=words):
        Plan.load(run.plan)
