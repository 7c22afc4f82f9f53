"""The BDDL goal parser: on text alone, and on every task of LIBERO-Goal, LIBERO-Long and
LIBERO-90 (those skipped without the LIBERO extra)."""

import importlib.util
from collections import Counter

import pytest

from sim.libero import import_libero
from sim.libero.bddl import (
    BddlError,
    Close,
    In,
    On,
    Open,
    TurnOff,
    TurnOn,
    Unsupported,
    atom_predicate,
    parse_bddl,
    read_bddl,
    suite_bddl_files,
)

needs_libero = pytest.mark.skipif(
    importlib.util.find_spec("libero") is None,
    reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)",
)

PROBLEM = """
(define (problem LIBERO_Tabletop_Manipulation)
  (:domain robosuite)
  (:language Put the bowl on the plate)  ; a comment (with parentheses) is ignored
  (:regions
    (plate_region (:target main_table) (:ranges ((0.04 -0.03 0.06 -0.01))))
    (cook_region (:target flat_stove_1))
  )
  (:fixtures main_table - table flat_stove_1 - flat_stove)
  (:objects akita_black_bowl_1 - akita_black_bowl plate_1 - plate)
  (:goal (And {goal}))
)
"""


def problem(goal: str) -> str:
    return PROBLEM.replace("{goal}", goal)


def test_scene_and_goal_are_typed_records() -> None:
    task = parse_bddl(problem("(On akita_black_bowl_1 plate_1) (TurnOn flat_stove_1)"))
    assert task.problem == "LIBERO_Tabletop_Manipulation"
    assert task.language == "Put the bowl on the plate"
    assert task.objects == {"akita_black_bowl_1": "akita_black_bowl", "plate_1": "plate"}
    assert task.fixtures == {"main_table": "table", "flat_stove_1": "flat_stove"}
    assert task.regions["main_table_plate_region"].ranges == ((0.04, -0.03, 0.06, -0.01),)
    assert task.regions["flat_stove_1_cook_region"].owner == "flat_stove_1"
    assert task.goal == (On("akita_black_bowl_1", "plate_1"), TurnOn("flat_stove_1"))
    assert task.supported and task.unsupported == ()
    assert [task.kind(n) for n in ("plate_1", "flat_stove_1", "flat_stove_1_cook_region")] == [
        "object",
        "fixture",
        "region",
    ]


def test_a_bare_atom_is_a_goal_of_one() -> None:
    text = problem("x").replace("(And x)", "(Open flat_stove_1_cook_region)")
    assert parse_bddl(text).goal == (Open("flat_stove_1_cook_region"),)


def test_unknown_predicates_are_reported_not_dropped() -> None:
    task = parse_bddl(
        problem("(Up plate_1) (In akita_black_bowl_1 plate_1) (Or (Open plate_1) (Close plate_1))")
    )
    assert task.goal == (In("akita_black_bowl_1", "plate_1"),)
    assert task.unsupported == (
        Unsupported("up", ("plate_1",)),
        Unsupported("or", ("Open", "plate_1", "Close", "plate_1")),
    )
    assert not task.supported


@pytest.mark.parametrize(
    ("goal", "message"),
    [
        ("(On akita_black_bowl_1 nowhere)", "'nowhere' is not declared"),
        ("(On akita_black_bowl_1)", "takes 2 arguments"),
        ("(TurnOff flat_stove_1 plate_1)", "takes 1 argument"),
    ],
)
def test_malformed_goals_are_errors(goal: str, message: str) -> None:
    with pytest.raises(BddlError, match=message):
        parse_bddl(problem(goal))


def test_unbalanced_text_is_an_error() -> None:
    with pytest.raises(BddlError, match="unbalanced"):
        parse_bddl(problem("(On plate_1 main_table_plate_region)") + ")")
    with pytest.raises(BddlError, match="unbalanced"):
        parse_bddl(problem("(On plate_1 main_table_plate_region"))


# Per suite: how many tasks, how many goal atoms of each predicate over all of them, and how
# many tasks have a conjunction of 1, 2 or 3 atoms (counted from the files of libero 0.1.1).
SUITE_COUNTS = {
    "libero_goal": (10, {"On": 7, "In": 1, "Open": 1, "TurnOn": 1}, {1: 10}),
    "libero_10": (10, {"In": 9, "On": 7, "TurnOn": 2, "Close": 2}, {1: 1, 2: 8, 3: 1}),
    "libero_90": (
        90,
        {"On": 37, "In": 43, "Close": 9, "Open": 6, "TurnOn": 5, "TurnOff": 1},
        {1: 79, 2: 11},
    ),
}


@needs_libero
@pytest.mark.parametrize("suite", sorted(SUITE_COUNTS))
def test_every_task_of_the_suite_parses_as_libero_parses_it(suite: str) -> None:
    import_libero()  # configures libero first, so that importing it never prompts
    from libero.libero.envs.bddl_utils import robosuite_parse_problem

    tasks, predicates, sizes = SUITE_COUNTS[suite]
    files = suite_bddl_files(suite)
    assert len(files) == tasks
    seen: Counter[str] = Counter()
    conjunctions: Counter[int] = Counter()
    for entry in files:
        task = read_bddl(entry.path)
        assert task.supported, (entry.name, task.unsupported)
        seen.update(atom_predicate(atom) for atom in task.goal)
        conjunctions[len(task.goal)] += 1
        # libero's own parser, the one its environments check success with: same atoms, same
        # order, same arguments.
        reference = robosuite_parse_problem(str(entry.path))["goal_state"]
        ours = [[atom_predicate(a).lower(), *vars(a).values()] for a in task.goal]
        assert ours == reference, entry.name
        for atom in task.goal:
            for name in vars(atom).values():
                task.kind(name)  # every argument is declared in its scene
            if isinstance(atom, On | In):
                assert task.kind(atom.obj) == "object", (entry.name, atom)
    assert dict(seen) == predicates
    assert dict(conjunctions) == sizes


@needs_libero
def test_known_tasks_parse_to_their_atoms() -> None:
    goal = {t.name: read_bddl(t.path).goal for t in suite_bddl_files("libero_goal")}
    assert goal["push_the_plate_to_the_front_of_the_stove"] == (
        On("plate_1", "main_table_stove_front_region"),
    )
    assert goal["put_the_wine_bottle_on_the_rack"] == (
        On("wine_bottle_1", "wine_rack_1_top_region"),
    )
    assert goal["open_the_middle_drawer_of_the_cabinet"] == (
        Open("wooden_cabinet_1_middle_region"),
    )
    assert goal["turn_on_the_stove"] == (TurnOn("flat_stove_1"),)
    # The drawer's opening is not part of the goal: only the bowl in it is checked.
    assert goal["open_the_top_drawer_and_put_the_bowl_inside"] == (
        In("akita_black_bowl_1", "wooden_cabinet_1_top_region"),
    )
    assert goal["put_the_cream_cheese_in_the_bowl"] == (On("cream_cheese_1", "akita_black_bowl_1"),)

    long = {t.index: read_bddl(t.path).goal for t in suite_bddl_files("libero_10")}
    assert long[3] == (
        Close("white_cabinet_1_bottom_region"),
        In("akita_black_bowl_1", "white_cabinet_1_bottom_region"),
    )
    assert long[8] == (
        On("moka_pot_1", "flat_stove_1_cook_region"),
        On("moka_pot_2", "flat_stove_1_cook_region"),
        TurnOn("flat_stove_1"),
    )
    assert long[9] == (
        In("white_yellow_mug_1", "microwave_1_heating_region"),
        Close("microwave_1"),
    )
    ninety = [read_bddl(t.path) for t in suite_bddl_files("libero_90")]
    off = [task for task in ninety if any(isinstance(a, TurnOff) for a in task.goal)]
    assert [task.goal for task in off] == [(TurnOff("flat_stove_1"),)]


@needs_libero
def test_an_unknown_suite_is_an_error() -> None:
    with pytest.raises(BddlError, match="unknown libero suite"):
        suite_bddl_files("libero_1000")
