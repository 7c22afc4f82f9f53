"""Canonical names: the examples the matching relies on, and what must stay apart."""

from __future__ import annotations

import pytest

from skillbase.names import alias_of, canonical_name, singular, surface_name


@pytest.mark.parametrize(
    "names",
    [
        ("Grasp the Bowl.", "grasp bowl", "grasp the bowls", " GRASP  the bowl!", "grasp a bowl"),
        ("Pick up the mug", "pick the mug", "grab the mug", "grasp mug", "picks up the mugs"),
        ("put the bowl on the plate", "place the bowl on the plate", "Put down the bowl on plate"),
        ("let go of the cup", "release the cup", "let go the cup"),
        ("switch on the stove", "turn on the stove", "Turn-on the stove"),
        ("open the drawer", "opens the drawers", "Open the drawer."),
        ("lift up the box", "lift the boxes"),
        ("move the robot's arm", "move the robots arm", "move the robot\u2019s arm"),
    ],
)
def test_variants_share_one_canonical_name(names: tuple[str, ...]) -> None:
    assert len({canonical_name(n) for n in names}) == 1


@pytest.mark.parametrize(
    "a, b",
    [
        ("carry the bowl to the plate", "carry the bowl"),
        ("place the bowl on the plate", "place the bowl in the basket"),
        ("lift the bowl", "grasp the bowl"),
        ("push the plate", "slide the plate"),
        ("open the top drawer", "open the drawer"),
        ("stack 2 blocks", "stack 3 blocks"),
        ("turn on the stove", "turn off the stove"),
    ],
)
def test_different_skills_stay_apart(a: str, b: str) -> None:
    assert canonical_name(a) != canonical_name(b)


def test_canonical_forms() -> None:
    assert canonical_name("Pick up the Bowls.") == "grasp bowl"
    assert canonical_name("put the ketchup in the basket") == "place ketchup in basket"
    assert canonical_name("stack_block-on TOWER") == "stack block on tower"
    assert canonical_name("the.") == ""
    # Canonical names are fixed points, so a stored name matches itself under the same rules.
    assert canonical_name(canonical_name("Picks up the cherries")) == "grasp cherry"


@pytest.mark.parametrize(
    "word, expected",
    [
        ("bowls", "bowl"), ("boxes", "box"), ("dishes", "dish"), ("glasses", "glass"),
        ("matches", "match"), ("cherries", "cherry"), ("plates", "plate"), ("cases", "case"),
        ("knives", "knife"), ("tomatoes", "tomato"), ("cookies", "cookie"), ("pies", "pie"),
        ("glass", "glass"), ("bus", "bus"), ("this", "this"), ("has", "has"), ("its", "its"),
        ("towards", "towards"), ("scissors", "scissors"), ("bowl", "bowl"), ("2", "2"),
    ],
)  # fmt: skip
def test_singular(word: str, expected: str) -> None:
    assert singular(word) == expected


def test_aliases_skip_case_punctuation_and_article_variants() -> None:
    assert surface_name("  Pick up the Bowl! ") == "pick up the bowl"
    assert alias_of("Grasp the Bowl.", "grasp bowl") is None
    assert alias_of("grasp  bowl", "grasp bowl") is None
    assert alias_of("Grasp the bowls", "grasp bowl") == "grasp the bowls"
    assert alias_of("Pick up the bowl!", "grasp bowl") == "pick up the bowl"
