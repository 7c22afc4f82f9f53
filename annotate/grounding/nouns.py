"""Instruction -> the objects it manipulates: a small deterministic parser for skill names.

"put the black bowl on the plate" -> target "bowl" (phrase "black bowl"), destination "plate".
Skill names use the head noun without adjectives ("grasp the bowl"), so tasks that share an
object share skills; adjectives stay only where target and destination would otherwise read
the same ("stack the red cube on the green cube" -> "red cube" / "green cube").
Instructions like "open the drawer and put the bowl inside" give one clause per manipulated
object, in order.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

Relation = Literal["onto", "into", "to"]
VerbClass = Literal["transport", "pull", "push", "turn"]


def _wordset(text: str) -> frozenset[str]:
    """The words of `text` (long word lists read better as text)."""
    return frozenset(text.split())


_ARTICLES = _wordset("the a an its their his her this that these those some one")
_PRONOUNS = _wordset("it them")
# Words that describe rather than name an object: dropped from the noun used in skill names.
_ADJECTIVES = _wordset(
    """red green blue yellow black white brown orange purple pink gray grey silver gold golden
    dark light small large big little tiny tall short long wide narrow round square rectangular
    circular flat top middle bottom upper lower left right front back rear near far first second
    third other wooden metal metallic plastic glass ceramic empty full open closed new
    old"""
)
# Words that locate a destination relative to another object: "on top of the cabinet".
_RELATIONAL = _wordset("top front back side left right middle center centre edge bottom")
# Preposition -> how the object relates to the destination in skill names.
_DESTINATION_PREPS: dict[str, Relation] = {
    "on": "onto", "onto": "onto", "over": "onto", "above": "onto", "atop": "onto",
    "in": "into", "into": "into", "inside": "into", "within": "into",
    "to": "to", "toward": "to", "towards": "to", "at": "to", "near": "to", "beside": "to",
    "next": "to", "behind": "to", "under": "to", "below": "to", "between": "to",
}
_STOP = frozenset({"of", "from", "with", "then", "using", "by", "off", "out", "up", "down"})
_PARTICLES = _wordset("up down on off over out")
_PHRASAL = frozenset({"pick up", "put down", "turn on", "turn off", "switch on", "switch off",
                      "lift up", "take out", "set down", "pull out", "push in"})
_VERB_CLASS: dict[str, VerbClass] = {
    "open": "pull", "pull": "pull", "pull out": "pull", "take out": "pull",
    "close": "push", "shut": "push", "push": "push", "push in": "push", "press": "push",
    "turn": "turn", "turn on": "turn", "turn off": "turn", "switch on": "turn",
    "switch off": "turn", "rotate": "turn", "twist": "turn",
}
_VERBS = _wordset(
    """put place pick stack move lift open close shut push pull turn switch press rotate twist
    take set insert hang slide grab grasp drop pour wipe fold flip stir bring carry remove lay
    transfer load unload fetch get"""
)
# Articulated fixtures: the gripper holds their handle, and moving them is pulling or pushing.
FIXTURES = _wordset("door drawer cabinet microwave fridge refrigerator oven dishwasher")


@dataclass(frozen=True)
class Clause:
    """One manipulated object of an instruction.

    verb: the (phrasal) verb; verb_class: how a held object moves ("transport" by default);
    target / destination: the nouns skill names use; *_phrase: with the adjectives.
    relation: how the target ends up relative to the destination.
    """

    verb: str
    verb_class: VerbClass
    target: str | None
    target_phrase: str | None
    destination: str | None = None
    destination_phrase: str | None = None
    relation: Relation | None = None

    @property
    def is_fixture(self) -> bool:
        """Whether the target is an articulated fixture (door, drawer, ...)."""
        return self.target is not None and self.target.split()[-1] in FIXTURES


@dataclass(frozen=True)
class InstructionNouns:
    """The instruction's clauses in order; target / destination are the first clause's."""

    instruction: str
    clauses: tuple[Clause, ...]

    @property
    def target(self) -> str | None:
        return self.clauses[0].target if self.clauses else None

    @property
    def target_phrase(self) -> str | None:
        return self.clauses[0].target_phrase if self.clauses else None

    @property
    def destination(self) -> str | None:
        return next((c.destination for c in self.clauses if c.destination), None)

    @property
    def destination_phrase(self) -> str | None:
        return next((c.destination_phrase for c in self.clauses if c.destination), None)


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+(?:[-'][a-z0-9]+)*", text.lower())


def _noun_phrase(words: list[str], i: int) -> tuple[list[str], int]:
    """The noun phrase starting at words[i] (articles skipped) and the index after it."""
    while i < len(words) and words[i] in _ARTICLES:
        i += 1
    start = i
    while i < len(words) and words[i] not in _STOP and words[i] not in _DESTINATION_PREPS:
        i += 1
    return words[start:i], i


def _head(phrase: list[str]) -> str:
    """The noun without adjectives ("black bowl" -> "bowl"; "milk carton" stays)."""
    nouns = [w for w in phrase if w not in _ADJECTIVES]
    # "yellow and white mug" -> "mug", but "salt and pepper" stays.
    while nouns and nouns[0] == "and":
        nouns.pop(0)
    while nouns and nouns[-1] == "and":
        nouns.pop()
    return " ".join(nouns or phrase[-1:])


def _destination(words: list[str], i: int) -> tuple[list[str], int]:
    """The destination phrase after a preposition at words[i - 1], through "top of" etc."""
    if i < len(words) and words[i] == "to" and words[i - 1] == "next":
        i += 1
    phrase, i = _noun_phrase(words, i)
    # "on top of the cabinet", "to the front of the stove": the object is after "of".
    while phrase and phrase[-1] in _RELATIONAL and i < len(words) and words[i] == "of":
        phrase, i = _noun_phrase(words, i + 1)
    return phrase, i


def _clause(words: list[str], previous: Clause | None) -> Clause | None:
    """One clause ("put the bowl on the plate"); None for one without a verb or object."""
    if not words:
        return None
    verb, i = words[0], 1
    if len(words) > 1 and words[1] in _PARTICLES and f"{words[0]} {words[1]}" in _PHRASAL:
        verb, i = f"{words[0]} {words[1]}", 2
    target, i = _noun_phrase(words, i)
    if len(target) == 1 and target[0] in _PRONOUNS:
        target = []  # "place it in the basket": the previous clause's object
    destination: list[str] = []
    relation: Relation | None = None
    while i < len(words) and not destination:
        word = words[i]
        if word in _DESTINATION_PREPS:
            relation = _DESTINATION_PREPS[word]
            destination, i = _destination(words, i + 1)
        else:
            i += 1
    dest_noun = dest_phrase = None
    if destination and not (len(destination) == 1 and destination[0] in _PRONOUNS):
        dest_noun, dest_phrase = _head(destination), " ".join(destination)
    elif relation is not None and previous is not None and previous.target:
        # "... and put the bowl inside" / "put the pot on it": the previous clause's object.
        dest_noun, dest_phrase = previous.target, previous.target_phrase
    verb_class = _VERB_CLASS.get(verb, _VERB_CLASS.get(verb.split()[0], "transport"))
    if not target and previous is not None and verb_class != "transport" and previous.destination:
        # "put the mug in the microwave and close it": "it" is the fixture, not the mug.
        target = (previous.destination_phrase or previous.destination).split()
    if not target:
        if previous is None:
            return None
        return Clause(previous.verb, previous.verb_class, previous.target, previous.target_phrase,
                      dest_noun, dest_phrase, relation if dest_noun else None)
    noun, phrase = _head(target), " ".join(target)
    if dest_noun is not None and dest_noun == noun and dest_phrase != phrase:
        noun, dest_noun = phrase, dest_phrase  # "red cube" on "green cube"
    return Clause(verb, verb_class, noun, phrase, dest_noun, dest_phrase,
                  relation if dest_noun else None)


def parse_instruction(instruction: str) -> InstructionNouns:
    """The clauses of `instruction`, one per manipulated object (none for "" or no object)."""
    parts: list[list[str]] = [[]]
    for word in _words(instruction):
        # "and" / "then" start a new clause only before a verb, so "salt and pepper" stays one
        # object; "and then" is one joint.
        if parts[-1] and parts[-1][-1] in ("and", "then") and word in _VERBS:
            parts[-1].pop()
            if parts[-1] and parts[-1][-1] == "and":
                parts[-1].pop()
            parts.append([])
        parts[-1].append(word)
    clauses: list[Clause] = []
    for part in parts:
        clause = _clause(part, clauses[-1] if clauses else None)
        if clause is None:
            continue
        if clauses and clause.target == clauses[-1].target and not clauses[-1].destination:
            clauses[-1] = clause  # "pick up the soup and place it in the basket": one object
        elif not (clauses and clause.target == clauses[-1].target):
            clauses.append(clause)
    return InstructionNouns(instruction=instruction, clauses=tuple(clauses))
