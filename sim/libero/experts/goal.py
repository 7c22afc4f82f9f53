"""An expert from the task's own goal: each BDDL goal atom becomes a primitive, run in order.

`plan_goal` maps the parsed goal (`sim.libero.bddl`) onto the primitives written for
LIBERO-Goal: pick-and-place (`On` / `In` onto a known support), open a cabinet drawer (`Open`,
and before an `In` into that drawer), turn the stove knob (`TurnOn`). What it cannot map is kept
as a reason (the atom and why), never skipped: a plan with a reason builds no expert.

The grips and goal offsets are those measured in LIBERO-Goal's kitchen (`scene.py`); in another
scene a supported plan is only a candidate until its success is measured.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.env import SimEnv
from sim.errors import SimError
from sim.experts.base import Expert, ScriptedExpert
from sim.libero.bddl import Atom, BddlTask, Close, In, On, Open, TurnOff, TurnOn, read_bddl
from sim.libero.env import LiberoEnv, bddl_path
from sim.libero.experts.chain import ExpertChain
from sim.libero.experts.drawer import DRAWERS, DrawerExpert
from sim.libero.experts.fixtures import KNOB_BODY, StoveKnobExpert
from sim.libero.experts.pick_place import PickPlace, PickPlaceExpert
from sim.libero.experts.scene import (
    BOTTLE_GRASP,
    BOWL_ASIDE,
    BOWL_GRASP,
    BURNER_TOP,
    CABINET_TOP,
    CHEESE_GRASP,
    IN_TOP_DRAWER,
    PLATE_TOP,
    RACK_RELEASE_STEPS,
    RACK_TILT,
    on_rack,
)
from sim.libero.suites import LiberoTaskSpec
from sim.observation import Observation

Vec = tuple[float, float, float]
GoalFn = Callable[[LiberoEnv], np.ndarray]


@dataclass(frozen=True)
class Grip:
    """How an object category is held: grip site from its origin, default drop, regrasp."""

    offset: Vec
    drop: float = 0.02
    regrasp: bool = False


# Object categories (BDDL `:objects` types) with a measured grip.
GRIPS: dict[str, Grip] = {
    "akita_black_bowl": Grip(BOWL_GRASP, regrasp=True),
    "cream_cheese": Grip(CHEESE_GRASP, regrasp=True),
    "wine_bottle": Grip(BOTTLE_GRASP, drop=0.01),
}


@dataclass(frozen=True)
class Support:
    """A goal surface: a site (or an object) and the offset of the placed origin from it.

    goal: where the placed origin goes, when not the site plus `offset` (the rack's slope);
    tilt (rad about world x) and release_steps as in `PickPlace`.
    """

    offset: Vec
    drop: float | None = None  # overrides the object's drop
    goal: GoalFn | None = None
    tilt: float = 0.0
    release_steps: int = 8


# Fixture regions with a measured placement (the site's name as the goal names it).
REGION_SUPPORTS: dict[str, Support] = {
    "flat_stove_1_cook_region": Support((0.0, 0.0, BURNER_TOP)),
    "wooden_cabinet_1_top_side": Support((0.0, 0.0, CABINET_TOP)),
    "wine_rack_1_top_region": Support(
        (0.0, 0.0, 0.0),
        drop=0.0,
        goal=on_rack,
        tilt=float(np.deg2rad(RACK_TILT)),
        release_steps=RACK_RELEASE_STEPS,
    ),
}
# Object categories others can be set on (offset from that object's origin).
OBJECT_SUPPORTS: dict[str, Support] = {
    "plate": Support((0.0, 0.0, PLATE_TOP)),
    "akita_black_bowl": Support((0.0, 0.0, 0.01), drop=0.03),
}
# Drawers (cabinet regions) whose floor offset is measured, and the region's drawer.
DRAWER_FLOORS: dict[str, Vec] = {"wooden_cabinet_1_top_region": IN_TOP_DRAWER}
DRAWER_OF_REGION = {f"wooden_cabinet_1_{level}_region": level for level in DRAWERS}
# An object that starts this close (m, xy) to the drawer's handle blocks the hand once the
# drawer is open: the bowl in front of LIBERO-Goal's top drawer starts ~0.24 m from its handle
# (as measured by the hand-written chain, which always set it aside). It is set aside first.
BLOCKS_DRAWER = 0.30


@dataclass(frozen=True)
class Stage:
    """One primitive of a plan: what it achieves (`atom`, None for a preparation) and how."""

    name: str
    atom: Atom | None
    build: Callable[[], ScriptedExpert]


@dataclass(frozen=True)
class GoalPlan:
    """The stages for a goal, or the reasons it has none (one per atom that cannot be mapped)."""

    stages: tuple[Stage, ...]
    unsupported: tuple[str, ...]

    @property
    def supported(self) -> bool:
        return not self.unsupported and bool(self.stages)


def _at_site(site: str, offset: Vec) -> GoalFn:
    return lambda env: env.site_pos(site) + np.asarray(offset)


def _on_object(name: str, offset: Vec) -> GoalFn:
    return lambda env: env.object_pos(name) + np.asarray(offset)


def _aside(name: str) -> GoalFn:
    """`BOWL_ASIDE` (in xy) from where the object was when first asked (its start)."""
    start: list[np.ndarray] = []

    def goal(env: LiberoEnv) -> np.ndarray:
        if not start:
            start.append(env.object_pos(name).copy())
        return start[0] + [BOWL_ASIDE[0], BOWL_ASIDE[1], 0.0]

    return goal


def _pick_place(obj: str, grip: Grip, goal: GoalFn, support: Support, **kw: bool) -> PickPlace:
    drop = grip.drop if support.drop is None else support.drop
    return PickPlace(
        obj,
        grip.offset,
        support.goal or goal,
        drop=drop,
        regrasp=grip.regrasp,
        tilt=support.tilt,
        release_steps=support.release_steps,
        **kw,
    )


def _placement(task: BddlTask, atom: On | In) -> tuple[list[Stage], str | None]:
    """Stages that put `atom.obj` where the atom wants it, or why there are none."""
    obj = atom.obj
    target = atom.support if isinstance(atom, On) else atom.container
    if target in task.regions and task.regions[target].owner in task.fixtures:
        owner = task.regions[target].owner
        if task.fixtures[owner] == "table":
            # No push primitive solves the plate's task yet (docs/LIBERO.md).
            return [], f"{atom}: no primitive places on the table itself (push, free spot)"
    category = task.objects[obj]
    grip = GRIPS.get(category)
    if grip is None:
        return [], f"{atom}: no measured grip for a {category}"
    if isinstance(atom, In) and target in DRAWER_OF_REGION:
        floor = DRAWER_FLOORS.get(target)
        if floor is None:
            return [], f"{atom}: the floor of {target} is not measured"
        return _into_drawer(atom, grip, target, floor), None
    if target in REGION_SUPPORTS:
        support = REGION_SUPPORTS[target]
        goal = _at_site(target, support.offset)
    elif target in task.objects and task.objects[target] in OBJECT_SUPPORTS:
        support = OBJECT_SUPPORTS[task.objects[target]]
        goal = _on_object(target, support.offset)
    else:
        return [], f"{atom}: no measured placement on {target}"
    spec = _pick_place(obj, grip, goal, support)
    return [Stage(f"place {obj} on {target}", atom, lambda: PickPlaceExpert(spec))], None


def _into_drawer(atom: In, grip: Grip, region: str, floor: Vec) -> list[Stage]:
    """Set the object aside if it blocks the drawer, open the drawer, put the object in."""
    obj = atom.obj
    drawer = DRAWERS[DRAWER_OF_REGION[region]]
    here = Support((0.0, 0.0, 0.0))
    aside = _pick_place(obj, grip, _aside(obj), here)
    inside = _pick_place(obj, grip, _at_site(region, floor), here, approach_high=True)

    class SetAside(PickPlaceExpert):
        """Only moves the object when it starts in front of the drawer's handle."""

        def plan(self, env: SimEnv, obs: Observation) -> None:
            super().plan(env, obs)
            assert isinstance(env, LiberoEnv), "a LIBERO expert needs a LiberoEnv"

            gap = env.object_pos(obj)[:2] - env.geom_pos(drawer.handle)[:2]
            self.skip = bool(np.linalg.norm(gap) > BLOCKS_DRAWER)

        @property
        def finished(self) -> bool:
            return self.skip or super().finished

    return [
        Stage(f"set {obj} aside from the drawer", None, lambda: SetAside(aside)),
        Stage(f"open {region}", None, lambda: DrawerExpert(drawer)),
        Stage(f"put {obj} into {region}", atom, lambda: PickPlaceExpert(inside)),
    ]


def _fixture_stage(task: BddlTask, atom: Open | Close | TurnOn | TurnOff) -> Stage | str:
    """A stage for a fixture atom, or why there is none."""
    if isinstance(atom, Open):
        level = DRAWER_OF_REGION.get(atom.target)
        if level is None:
            return f"{atom}: no opening primitive for {atom.target}"
        drawer = DRAWERS[level]
        return Stage(f"open {atom.target}", atom, lambda: DrawerExpert(drawer))
    if isinstance(atom, TurnOn):
        if f"{atom.target}_button" != KNOB_BODY:
            return f"{atom}: the knob is measured on flat_stove_1 only"
        return Stage(f"turn on {atom.target}", atom, StoveKnobExpert)
    kind = "closing" if isinstance(atom, Close) else "turning-off"
    return f"{atom}: no {kind} primitive"


def plan_goal(task: BddlTask) -> GoalPlan:
    """The primitives for `task`'s goal atoms, in goal order; every atom that has none (and
    every unsupported goal term) gives a reason."""
    stages: list[Stage] = []
    reasons = [f"{term}: not a supported predicate" for term in task.unsupported]
    for atom in task.goal:
        if isinstance(atom, On | In):
            found, reason = _placement(task, atom)
            stages += found
            if reason:
                reasons.append(reason)
        else:
            stage = _fixture_stage(task, atom)
            if isinstance(stage, str):
                reasons.append(stage)
            else:
                stages.append(stage)
    # An `In` into a drawer opens it itself (after clearing its front): a separate `Open` of
    # the same drawer earlier in the goal is then already covered.
    names = [stage.name for stage in stages]
    kept = [s for i, s in enumerate(stages) if s.name not in names[i + 1 :] or s.atom is None]
    return GoalPlan(tuple(kept), tuple(reasons))


def task_plan(spec: LiberoTaskSpec) -> GoalPlan:
    """`plan_goal` of a task's own BDDL file (needs the LIBERO extra)."""
    return plan_goal(read_bddl(bddl_path(spec)))


def make_goal_expert(spec: LiberoTaskSpec) -> Expert:
    """A fresh goal-driven expert for `spec`; raises `SimError` with the reasons when the goal
    has atoms no primitive covers."""
    plan = task_plan(spec)
    if not plan.supported:
        reasons = "; ".join(plan.unsupported) or "an empty goal"
        raise SimError(f"no goal-driven expert for {spec.id}: {reasons}")
    stages = [stage.build() for stage in plan.stages]
    return stages[0] if len(stages) == 1 else ExpertChain(*stages)
