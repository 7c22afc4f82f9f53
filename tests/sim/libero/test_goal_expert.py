"""The goal-driven expert: its plans from the BDDL goals (no simulation), and one closed-loop
episode per primitive in LIBERO's own environments (skipped without the LIBERO extra)."""

import importlib.util

import pytest

from sim import SimError
from sim.libero.bddl import parse_bddl
from sim.libero.experts.goal import plan_goal

needs_libero = pytest.mark.skipif(
    importlib.util.find_spec("libero") is None,
    reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)",
)

KITCHEN = """
(define (problem LIBERO_Tabletop_Manipulation)
  (:domain robosuite)
  (:regions
    (stove_front_region (:target main_table) (:ranges ((-0.09 0.17 -0.01 0.25))))
    (top_region (:target wooden_cabinet_1))
    (cook_region (:target flat_stove_1))
  )
  (:fixtures main_table - table wooden_cabinet_1 - wooden_cabinet flat_stove_1 - flat_stove)
  (:objects akita_black_bowl_1 - akita_black_bowl plate_1 - plate moka_pot_1 - moka_pot)
  (:goal (And {goal}))
)
"""


def plan(goal: str):
    return plan_goal(parse_bddl(KITCHEN.replace("{goal}", goal)))


def test_atoms_map_to_primitives_in_goal_order() -> None:
    result = plan("(TurnOn flat_stove_1) (On akita_black_bowl_1 flat_stove_1_cook_region)")
    assert result.supported
    assert [s.name for s in result.stages] == [
        "turn on flat_stove_1",
        "place akita_black_bowl_1 on flat_stove_1_cook_region",
    ]


def test_an_in_drawer_clears_and_opens_the_drawer_once() -> None:
    result = plan(
        "(Open wooden_cabinet_1_top_region) (In akita_black_bowl_1 wooden_cabinet_1_top_region)"
    )
    assert [s.name for s in result.stages] == [
        "set akita_black_bowl_1 aside from the drawer",
        "open wooden_cabinet_1_top_region",
        "put akita_black_bowl_1 into wooden_cabinet_1_top_region",
    ]
    assert result.stages[-1].atom is not None


@pytest.mark.parametrize(
    ("goal", "reason"),
    [
        ("(Close wooden_cabinet_1_top_region)", "no closing primitive"),
        ("(TurnOff flat_stove_1)", "no turning-off primitive"),
        ("(On moka_pot_1 flat_stove_1_cook_region)", "no measured grip for a moka_pot"),
        ("(On plate_1 main_table_stove_front_region)", "places on the table itself"),
        ("(Up plate_1)", "not a supported predicate"),
    ],
)
def test_what_has_no_primitive_is_a_reason_not_a_stage(goal: str, reason: str) -> None:
    # Beside a supported atom, so that a dropped atom would leave a "supported" plan.
    result = plan(f"(TurnOn flat_stove_1) {goal}")
    assert not result.supported
    assert len(result.unsupported) == 1 and reason in result.unsupported[0]


@needs_libero
def test_suite_plans_name_every_unsupported_task() -> None:
    from sim.libero.bddl import read_bddl, suite_bddl_files

    def plans(suite: str):
        return {t.name: plan_goal(read_bddl(t.path)) for t in suite_bddl_files(suite)}

    goal = plans("libero_goal")
    unsupported = [name for name, p in goal.items() if not p.supported]
    assert unsupported == ["push_the_plate_to_the_front_of_the_stove"]
    assert "table itself" in goal[unsupported[0]].unsupported[0]
    long = plans("libero_10")
    # Every LIBERO-Long task has an object without a measured grip or a Close: each names why.
    assert all(not p.supported and p.unsupported for p in long.values())
    ninety = plans("libero_90")
    assert sum(p.supported for p in ninety.values()) == 17


def _episode(task: str, index: int = 0) -> tuple[bool, int]:
    from sim.libero import get_libero_task, make_libero_env
    from sim.libero.expert_eval import run_libero_expert_episode
    from sim.libero.experts.goal import make_goal_expert

    env = make_libero_env(get_libero_task(task), cameras=())
    try:
        return run_libero_expert_episode(env, index, make_goal_expert)
    finally:
        env.close()


# One task per primitive, from fixed initial state 0 (the longest, the chain, ~300 steps).
@needs_libero
@pytest.mark.parametrize(
    "task",
    [
        "libero-goal.put-the-bowl-on-the-plate",  # pick and place onto an object
        "libero-goal.open-the-middle-drawer-of-the-cabinet",  # drawer
        "libero-goal.turn-on-the-stove",  # knob
        "libero-goal.open-the-top-drawer-and-put-the-bowl-inside",  # set aside, drawer, place
    ],
)
def test_goal_expert_solves_one_task_per_primitive(task: str) -> None:
    ok, steps = _episode(task)
    assert ok and steps < 600


@needs_libero
def test_unsupported_task_builds_no_expert() -> None:
    from sim.libero import get_libero_task
    from sim.libero.experts.goal import make_goal_expert

    with pytest.raises(SimError, match=r"no goal-driven expert.*table itself"):
        make_goal_expert(get_libero_task("libero-goal:5"))
    with pytest.raises(SimError, match="no closing primitive"):
        make_goal_expert(get_libero_task("libero-long:3"))
