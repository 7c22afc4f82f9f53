import pytest

from sim import TASKS, SimError, get_task
from sim.experts import PHASES
from sim.tasks import parse_task_list


def test_suite_has_at_least_eight_tasks_with_unique_ids_and_instructions() -> None:
    assert len(TASKS) >= 8
    instructions = [spec.instruction for spec in TASKS.values()]
    assert len(set(instructions)) == len(instructions)
    for task_id, spec in TASKS.items():
        assert spec.id == task_id
        assert task_id == task_id.lower() and " " not in task_id
        assert spec.horizon > 0
        assert spec.instruction and spec.instruction == spec.instruction.lower()


def test_parse_task_list_keeps_order_and_expands_all() -> None:
    assert [s.id for s in parse_task_list("stack, lift")] == ["stack", "lift"]
    assert [s.id for s in parse_task_list("all")] == list(TASKS)


@pytest.mark.parametrize("text", ["lift,nope", "", " , "])
def test_bad_task_lists_raise_one_line_errors(text: str) -> None:
    with pytest.raises(SimError) as info:
        parse_task_list(text)
    assert "\n" not in str(info.value)


def test_unknown_task_error_lists_known_ids() -> None:
    with pytest.raises(SimError, match="lift"):
        get_task("lfit")


def test_phase_vocabulary_covers_the_shared_skills() -> None:
    for skill in ("approach", "grasp", "lift", "carry", "release", "pull"):
        assert skill in PHASES
