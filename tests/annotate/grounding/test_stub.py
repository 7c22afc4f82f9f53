"""The stub grounder, the records, the config and the registry."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

import annotate.grounding as grounding
from annotate.errors import AnnotateError
from annotate.grounding import (
    Candidate,
    GroundingConfig,
    GroundingError,
    KnownSkill,
    MotionSummary,
    SegmentView,
    StubGrounder,
    available_grounders,
    get_grounder,
    ground_all,
    register_grounder,
)
from tests.annotate.grounding import episode, motion, view

PACKAGE = Path(__file__).resolve().parents[3] / "annotate" / "grounding"


def names(views: Sequence[SegmentView], skills: Sequence[KnownSkill] = ()) -> list[str]:
    return [c.name for c in ground_all(StubGrounder(), views, skills)]


def test_pick_and_place_sequence() -> None:
    assert names(episode("put the can in its bin")) == [
        "reach the can", "grasp the can", "lift the can", "carry the can to the bin",
        "lower the can into the bin", "release the can", "retreat from the bin"]
    assert names(episode("stack the red cube on the green cube"))[3:5] == [
        "carry the red cube to the green cube", "lower the red cube onto the green cube"]


def test_action_names_drop_the_object_and_are_shared_by_any_object() -> None:
    action = get_grounder("stub", GroundingConfig(skill_names="action"))
    can = ground_all(action, episode("put the can in its bin"), [])
    assert [c.name for c in can] == [
        "reach", "grasp", "lift", "carry", "lower", "release", "retreat"]
    assert can[1].description == "Grasp, whatever the object (e.g. grasp the can)."
    skills = [KnownSkill(i, c.name, c.description) for i, c in enumerate(can)]
    milk = ground_all(action, episode("put the milk carton in its bin"), skills)
    assert [c.existing_id for c in milk] == list(range(7))
    door = ground_all(action, episode("open the door"), skills)
    assert [c.name for c in door[:3]] == ["reach", "grasp", "pull"]
    # The object level, the default, keeps them apart.
    assert names(episode("put the milk carton in its bin"))[1] == "grasp the milk carton"


def test_names_are_reused_across_tasks_and_match_known_skills() -> None:
    stub = StubGrounder()
    first = ground_all(stub, episode("put the can in its bin"), [])
    skills = [KnownSkill(i, c.name, c.description) for i, c in enumerate(first)]
    assert all(c.existing_id is None for c in first)
    second = ground_all(stub, episode("stack the can on the box"), skills)
    assert [c.name for c in second[:3]] == ["reach the can", "grasp the can", "lift the can"]
    assert [c.existing_id for c in second[:3]] == [0, 1, 2]
    assert second[3].existing_id is None  # "carry the can to the box" is new
    # Every pick task starts by reaching its object, named as the instruction names it.
    for text, obj in [("pick up the red cube", "red cube"),
                      ("put the black bowl on the plate", "black bowl"),
                      ("put the milk carton in its bin", "milk carton")]:
        assert names(episode(text))[:2] == [f"reach the {obj}", f"grasp the {obj}"]
    # Known names match whatever their case and final full stop.
    found = StubGrounder().ground(episode("pick up the can")[1], [KnownSkill(7, "Grasp the Can.")])
    assert found.existing_id == 7


def test_fixtures_are_pulled_by_their_handle() -> None:
    steps = [(None, (0.1, 0.0, 0.0)), ("close", (0.0, 0.0, 0.0)), (None, (-0.1, 0.05, 0.0)),
             ("open", (0.0, 0.0, 0.0)), (None, (-0.05, 0.0, 0.05))]
    assert names(episode("open the door", steps)) == [
        "reach the door", "grasp the door handle", "pull the door", "release the door handle",
        "retreat from the door"]
    assert names(episode("close the microwave", steps))[2] == "push the microwave"


def test_two_objects_follow_the_clauses() -> None:
    steps = [(None, (0.1, 0, 0)), ("close", (0, 0, 0)), (None, (-0.1, 0, 0)), ("open", (0, 0, 0)),
             (None, (0.1, 0.1, 0.1)), ("close", (0, 0, 0)), (None, (0, 0, 0.1)),
             (None, (0.2, 0, 0)), (None, (0, 0, -0.1)), ("open", (0, 0, 0)), (None, (0, 0, 0.1))]
    assert names(episode("open the top drawer and put the bowl inside", steps)) == [
        "reach the top drawer", "grasp the top drawer handle", "pull the top drawer",
        "release the top drawer handle", "reach the bowl", "grasp the bowl", "lift the bowl",
        "carry the bowl to the top drawer", "lower the bowl into the top drawer",
        "release the bowl", "retreat from the top drawer"]


def test_lift_and_stack_share_their_skills() -> None:
    """The same object named the same way ("red cube") gets the same skills in both tasks,
    so a stack episode reuses the ids a lift episode added."""
    stub = StubGrounder()
    lift = ground_all(stub, episode("pick up the red cube"), [])
    assert [c.name for c in lift[:3]] == ["reach the red cube", "grasp the red cube",
                                          "lift the red cube"]
    skills = [KnownSkill(i, c.name, c.description) for i, c in enumerate(lift)]
    stack = ground_all(stub, episode("stack the red cube on the green cube"), skills)
    assert [(c.name, c.existing_id) for c in stack[:2]] == [
        ("reach the red cube", 0), ("grasp the red cube", 1)]
    assert {"reach the red cube", "grasp the red cube"} <= \
        {c.name for c in lift} & {c.name for c in stack}
    assert stack[3].name == "carry the red cube to the green cube"
    assert stack[3].existing_id is None  # lift carries to no place: a skill of its own


def test_still_segment_and_missing_instruction() -> None:
    still = view("pick up the can", motion(None, (0.002, 0.0, 0.001)), grasps=1)
    assert StubGrounder().ground(still, []).name == "hold"
    assert names(episode(""))[:3] == ["reach the object", "grasp the object", "lift the object"]


def test_candidates_are_deterministic_one_sentence() -> None:
    views = episode("put the black bowl on the plate")
    first, again = ground_all(StubGrounder(), views, []), ground_all(StubGrounder(), views, [])
    assert first == again
    for candidate in first:
        assert candidate.source == "stub"
        assert candidate.description.endswith(".") and candidate.description.count(".") == 1


def test_motion_summary_from_arrays() -> None:
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.0, 0.1]])
    closing = MotionSummary.from_arrays(pos, np.array([1.0, 0.6, 0.1]), np.array([0.0, 0.5, 1.0]))
    assert closing.gripper_event == "close"
    assert closing.path_length == pytest.approx(0.1) and closing.mean_speed == pytest.approx(0.1)
    assert closing.displacement == pytest.approx((0.0, 0.0, 0.1))
    opening = MotionSummary.from_arrays(pos, np.array([0.1, 0.5, 0.9]), np.array([0, 1, 2.0]))
    assert opening.gripper_event == "open" and opening.duration_s == 2.0
    steady = MotionSummary.from_arrays(pos, np.array([0.5, 0.55, 0.6]), np.zeros(3))
    assert steady.gripper_event is None and steady.mean_speed == 0.0
    given = MotionSummary.from_arrays(pos, np.ones(3), np.arange(3.0), event="close")
    assert given.gripper_event == "close"
    with pytest.raises(GroundingError):
        MotionSummary.from_arrays(pos, np.ones(2), np.arange(3.0))


def test_records_validate_their_fields() -> None:
    good = motion()
    with pytest.raises(GroundingError, match="uint8"):
        view("x", good, frames=[np.zeros((4, 4, 3), dtype=np.float32)])
    with pytest.raises(GroundingError, match="boundary"):
        SegmentView("e", "t", "x", 0, 0, 5, "sideways", good)  # type: ignore[arg-type]
    with pytest.raises(GroundingError, match="start < end"):
        SegmentView("e", "t", "x", 0, 5, 5, "start", good)
    with pytest.raises(GroundingError, match="non-finite"):
        MotionSummary(1.0, 1.0, None, (float("nan"), 0.0, 0.0), 0.0, 0.0, 1.0)
    with pytest.raises(GroundingError):
        Candidate(" ", "d", None, "stub")
    assert issubclass(GroundingError, AnnotateError)


def test_config_validation_and_dict() -> None:
    config = GroundingConfig(grounder="openai", cache_dir="cache", model_path="m")  # type: ignore[arg-type]
    assert config.cache_dir == Path("cache")
    data = config.to_dict()
    json.dumps(data)
    assert data["api_key_env"] == "OPENAI_API_KEY" and data["cache_dir"] == "cache"
    for bad in ({"timeout_s": 0}, {"retries": -1}, {"concurrency": 0}, {"fallback": "maybe"},
                {"temperature": -1.0}, {"max_new_tokens": 0}, {"skill_names": "verb"}):
        with pytest.raises(GroundingError, match="grounding config"):
            GroundingConfig(**bad)  # type: ignore[arg-type]


def test_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(grounding, "_REGISTRY", dict(grounding._REGISTRY))
    assert isinstance(get_grounder(), StubGrounder)
    assert set(available_grounders()) >= {"stub", "openai", "transformers"}
    with pytest.raises(GroundingError, match="unknown grounder 'nope'; known: stub"):
        get_grounder("nope")
    with pytest.raises(GroundingError, match="model_path"):
        get_grounder("transformers", GroundingConfig())
    seen: list[GroundingConfig] = []

    def factory(config: GroundingConfig) -> StubGrounder:
        seen.append(config)
        return StubGrounder()

    register_grounder("test-only", factory)
    get_grounder("test-only", GroundingConfig(grounder="stub"))
    assert seen[0].grounder == "test-only"


def test_imports_stay_inside_the_contract() -> None:
    # annotate may import only skillbase of ours; torch / transformers load only on demand.
    for module in PACKAGE.glob("*.py"):
        for node in ast.walk(ast.parse(module.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom):
                roots = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""])
                assert not any(r.split(".")[0] in ("sim", "train") for r in roots), module
    code = ("import sys, annotate.grounding, annotate.grounding.openai; "
            "print(sorted(m for m in ('torch', 'transformers') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=PACKAGE.parents[1])
    assert out.stdout.strip() == "[]"
