"""The offline grounder: names a segment from its robot state and the instruction's nouns.

Deterministic and reproducible, no model: the default, the fallback of the model grounders, and
a baseline. Names are "<verb> the <object>" with the object's head noun, so tasks that share an
object and an action share a skill ("grasp the can" in every can task, "reach the <object>" in
every pick task). Which object a segment is about follows the instruction's clauses in order: the
k-th grasp of an episode is on the k-th clause's object.

The action, from the segment's summary:
  gripper closes -> grasp; gripper opens -> release; hardly any motion -> hold;
  holding, the clause pulls / pushes / turns (open the door, close the drawer): pull / push / turn;
  holding, mostly up -> lift; mostly down -> lower onto/into the destination; else carry to it;
  gripper open, objects left to grasp -> reach; nothing left -> retreat from the destination.

With `skill_names="action"` a name is its action alone ("grasp", "lower", "retreat"): every task
that grasps shares one "grasp" skill, whatever it grasps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from annotate.grounding.base import (
    Candidate,
    KnownSkill,
    SegmentView,
    SkillNames,
    Source,
    find_existing,
)
from annotate.grounding.nouns import Clause, InstructionNouns, parse_instruction

__all__ = ["StubGrounder", "name_segment"]

STILL_PATH_M = 0.01  # a segment that travels less than this is a "hold"
_UNKNOWN = Clause("manipulate", "transport", "object", "object")


@dataclass(frozen=True)
class _Named:
    name: str
    description: str


def _clause_at(nouns: InstructionNouns, index: int) -> Clause:
    """The instruction's index-th object (clamped: extra grasps stay on the last object)."""
    if not nouns.clauses:
        return _UNKNOWN
    return nouns.clauses[max(0, min(index, len(nouns.clauses) - 1))]


def _object(clause: Clause) -> str:
    """The object as the instruction names it, adjectives included ("red cube"), so that two
    tasks naming the same object the same way share its skills whatever else they name."""
    return clause.target_phrase or clause.target or "object"


def _place(clause: Clause) -> str | None:
    return clause.destination_phrase or clause.destination


def _grip_name(clause: Clause) -> str:
    """What the gripper closes on: a fixture's handle, or the object itself."""
    target = _object(clause)
    return f"{target} handle" if clause.is_fixture else target


def _holding_motion(view: SegmentView, clause: Clause) -> _Named:
    obj = _object(clause)
    if clause.verb_class != "transport" or clause.is_fixture:
        verb = "pull" if clause.verb_class == "transport" else clause.verb_class
        return _Named(f"{verb} the {obj}", f"{verb.capitalize()} the {obj} while holding it.")
    dx, dy, dz = view.motion.displacement
    lateral = math.hypot(dx, dy)
    dest = _place(clause)
    if abs(dz) >= lateral and dz > 0:
        return _Named(f"lift the {obj}", f"Raise the grasped {obj} upward.")
    if abs(dz) >= lateral:
        if dest is None:
            return _Named(f"lower the {obj}", f"Move the grasped {obj} down.")
        prep = "into" if clause.relation == "into" else "onto"
        return _Named(f"lower the {obj} {prep} the {dest}",
                      f"Move the grasped {obj} down {prep} the {dest}.")
    if dest is None:
        return _Named(f"carry the {obj}", f"Move the grasped {obj} sideways.")
    return _Named(f"carry the {obj} to the {dest}",
                  f"Move the grasped {obj} sideways to above the {dest}.")


def _free_motion(view: SegmentView, nouns: InstructionNouns) -> _Named:
    if view.grasps_before < max(len(nouns.clauses), 1):
        obj = _object(_clause_at(nouns, view.grasps_before))
        return _Named(f"reach the {obj}", f"Move the open gripper to the {obj}.")
    last = _clause_at(nouns, len(nouns.clauses) - 1)
    place = _place(last) or _object(last)
    return _Named(f"retreat from the {place}", f"Move the open gripper away from the {place}.")


def _action_only(named: _Named) -> _Named:
    """The action of an object-level name: every name above starts with its verb."""
    verb = named.name.split()[0]
    if verb == named.name:
        return named
    return _Named(verb, f"{verb.capitalize()}, whatever the object (e.g. {named.name}).")


def name_segment(
    view: SegmentView, nouns: InstructionNouns | None = None, skill_names: SkillNames = "object"
) -> tuple[str, str]:
    """(name, one-sentence description) of the skill `view` performs, by the rules above."""
    nouns = nouns if nouns is not None else parse_instruction(view.instruction)
    event = view.motion.gripper_event
    if event == "close":
        grip = _grip_name(_clause_at(nouns, view.grasps_before))
        named = _Named(f"grasp the {grip}", f"Close the gripper on the {grip}.")
    elif event == "open" and view.holding:
        # An opening with nothing held (a gripper that starts half closed) is no release.
        grip = _grip_name(_clause_at(nouns, view.grasps_before - 1))
        named = _Named(f"release the {grip}", f"Open the gripper to let go of the {grip}.")
    elif view.motion.path_length < STILL_PATH_M:
        named = _Named("hold", "Keep the end effector still.")
    elif view.holding:
        named = _holding_motion(view, _clause_at(nouns, view.grasps_before - 1))
    else:
        named = _free_motion(view, nouns)
    if skill_names == "action":
        named = _action_only(named)
    return named.name, named.description


class StubGrounder:
    """Names segments by rule (see the module docstring); reuses known skills by exact name."""

    def __init__(self, source: Source = "stub", skill_names: SkillNames = "object") -> None:
        self.source: Source = source
        self.skill_names: SkillNames = skill_names
        self._nouns: dict[str, InstructionNouns] = {}

    def _parse(self, instruction: str) -> InstructionNouns:
        # Every segment of an episode shares the instruction: parse it once.
        nouns = self._nouns.get(instruction)
        if nouns is None:
            nouns = self._nouns[instruction] = parse_instruction(instruction)
        return nouns

    def ground(self, view: SegmentView, skills: Sequence[KnownSkill]) -> Candidate:
        name, description = name_segment(view, self._parse(view.instruction), self.skill_names)
        return Candidate(name, description, find_existing(name, skills), self.source)

    def ground_many(
        self, views: Sequence[SegmentView], skills: Sequence[KnownSkill]
    ) -> list[Candidate]:
        return [self.ground(view, skills) for view in views]
