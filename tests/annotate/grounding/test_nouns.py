"""The instruction parser: which objects skill names are about."""

from __future__ import annotations

import pytest

from annotate.grounding.nouns import parse_instruction


@pytest.mark.parametrize(
    ("instruction", "target", "phrase", "destination"),
    [
        ("put the black bowl on the plate", "bowl", "black bowl", "plate"),
        ("pick up the red cube", "cube", "red cube", None),
        ("open the top drawer of the cabinet", "drawer", "top drawer", None),
        ("stack the red cube on the green cube", "red cube", "red cube", "green cube"),
        ("put the can in its bin", "can", "can", "bin"),
        ("put the milk carton in its bin", "milk carton", "milk carton", "bin"),
        ("put the round nut on the round peg", "nut", "round nut", "peg"),
        ("open the door", "door", "door", None),
        ("put the wine bottle on top of the cabinet", "wine bottle", "wine bottle", "cabinet"),
        ("push the plate to the front of the stove", "plate", "plate", "stove"),
        ("turn on the stove", "stove", "stove", None),
        ("Lift the cube.", "cube", "cube", None),
        ("place the cube next to the plate", "cube", "cube", "plate"),
        ("pick up the salt and pepper", "salt and pepper", "salt and pepper", None),
        ("put the yellow and white mug in the microwave", "mug", "yellow and white mug",
         "microwave"),
    ],
)
def test_target_and_destination(
    instruction: str, target: str, phrase: str, destination: str | None
) -> None:
    nouns = parse_instruction(instruction)
    assert (nouns.target, nouns.target_phrase, nouns.destination) == (target, phrase, destination)


def test_verb_classes_and_relations() -> None:
    assert parse_instruction("open the door").clauses[0].verb_class == "pull"
    assert parse_instruction("close the microwave").clauses[0].verb_class == "push"
    assert parse_instruction("turn on the stove").clauses[0].verb == "turn on"
    assert parse_instruction("pick up the red cube").clauses[0].verb_class == "transport"
    assert parse_instruction("put the can in its bin").clauses[0].relation == "into"
    assert parse_instruction("put the bowl on the plate").clauses[0].relation == "onto"
    assert parse_instruction("open the door").clauses[0].is_fixture
    assert not parse_instruction("pick up the can").clauses[0].is_fixture


def test_clauses_follow_the_objects_in_order() -> None:
    nouns = parse_instruction("open the top drawer and put the bowl inside")
    assert [(c.target, c.destination) for c in nouns.clauses] == [
        ("drawer", None), ("bowl", "drawer")]
    # "it" is the object already held: one clause, with the destination of the second part.
    soup = parse_instruction("pick up the alphabet soup and place it in the basket")
    assert [(c.target, c.destination) for c in soup.clauses] == [("alphabet soup", "basket")]
    # "close it" after putting something in a fixture: "it" is the fixture.
    mug = parse_instruction("put the mug in the microwave and close it")
    assert [(c.target, c.verb_class) for c in mug.clauses] == [
        ("mug", "transport"), ("microwave", "push")]
    pot = parse_instruction("turn on the stove and then put the moka pot on it")
    assert [(c.target, c.destination) for c in pot.clauses] == [
        ("stove", None), ("moka pot", "stove")]


def test_empty_and_objectless_instructions() -> None:
    assert parse_instruction("").clauses == ()
    assert parse_instruction("").target is None
    assert parse_instruction("   ").destination is None


def test_deterministic() -> None:
    text = "stack the red cube on the green cube"
    assert parse_instruction(text) == parse_instruction(text)
