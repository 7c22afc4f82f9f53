"""Canonical skill names: the key under which a candidate skill is matched against the base.

Two candidate names denote the same skill when their canonical forms are equal. The rules are
deliberately conservative, because a false merge is worse than a duplicate: a merge gives two
different behaviours one execution expert, while a duplicate only splits one skill's data.

1. The surface form (`surface_name`): Unicode NFKC, case folded, apostrophes dropped
   ("robot's" -> "robots"), every other run of non-letters/digits a space ("turn-on",
   "bowl." and "bowl_2" split into words).
2. The articles a/an/the dropped; no other word is (prepositions carry meaning:
   "carry the bowl to the plate" is not "carry the bowl").
3. Every word singularised by spelling rules (`singular`), with tables of irregular and
   invariant words. There is no part-of-speech tagger, so third-person verbs collapse too
   ("opens" -> "open"), which is what we want for skill names.
4. A short table of verb phrases mapped to one verb (`VERB_SYNONYMS`): pick up/pick/grab ->
   grasp; put/put down/set down/place down -> place; let go (of) -> release; switch on/off ->
   turn on/off; lift up -> lift. Nothing else: "push" and "slide", or "lift" and "grasp",
   stay apart.

Anything subtler (paraphrases, other verbs) is left to the optional embedder in `match`.
"""

from __future__ import annotations

import re
import unicodedata
from functools import lru_cache

ARTICLES = frozenset({"a", "an", "the"})

# Longest phrases first, so "pick up" wins over "pick" and "let go of" over "let go".
VERB_SYNONYMS: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = tuple(
    sorted(
        {
            ("pick", "up"): ("grasp",),
            ("pick",): ("grasp",),
            ("grab",): ("grasp",),
            ("put", "down"): ("place",),
            ("set", "down"): ("place",),
            ("place", "down"): ("place",),
            ("put",): ("place",),
            ("let", "go", "of"): ("release",),
            ("let", "go"): ("release",),
            ("switch", "on"): ("turn", "on"),
            ("switch", "off"): ("turn", "off"),
            ("lift", "up"): ("lift",),
        }.items(),
        key=lambda item: -len(item[0]),
    )
)

# Plurals that spelling rules get wrong.
IRREGULAR = {
    "children": "child",
    "people": "person",
    "men": "man",
    "women": "woman",
    "feet": "foot",
    "teeth": "tooth",
    "mice": "mouse",
    "geese": "goose",
    "knives": "knife",
    "leaves": "leaf",
    "shelves": "shelf",
    "halves": "half",
    "loaves": "loaf",
    "scarves": "scarf",
    "tomatoes": "tomato",
    "potatoes": "potato",
    "mangoes": "mango",
    "cookies": "cookie",
    "movies": "movie",
}

# Words that end in s but are not plurals (adverbs, pluralia tantum, Latin singulars).
INVARIANT = frozenset(
    {
        "this", "does", "goes", "always", "perhaps", "towards", "upwards", "downwards",
        "backwards", "forwards", "afterwards", "sideways", "across", "less", "unless", "plus",
        "minus", "thus", "whereas", "series", "species", "news", "lens", "canvas", "atlas",
        "chaos", "scissors", "tongs", "pliers", "tweezers", "pants", "jeans", "chopsticks",
    }
)  # fmt: skip

_APOSTROPHES = str.maketrans("", "", "'\u2019\u02bc")
_NON_WORD = re.compile(r"[\W_]+")


def singular(word: str) -> str:
    """`word` (lower case) singularised by spelling: bowls -> bowl, boxes -> box, berries -> berry.

    Words of three letters or fewer and words ending in ss/us/is are left alone (glass, bus,
    this, has, its), as are the `INVARIANT` words.
    """
    if word in IRREGULAR:
        return IRREGULAR[word]
    if len(word) <= 3 or word in INVARIANT or not word.endswith("s"):
        return word
    if word.endswith(("ss", "us", "is")):
        return word
    if word.endswith("ies") and len(word) > 4:
        return word[:-3] + "y"
    if word.endswith(("sses", "ches", "shes", "xes", "zzes")):
        return word[:-2]
    return word[:-1]


def _apply_synonyms(words: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(words):
        for phrase, replacement in VERB_SYNONYMS:
            if tuple(words[i : i + len(phrase)]) == phrase:
                out.extend(replacement)
                i += len(phrase)
                break
        else:
            out.append(words[i])
            i += 1
    return out


def surface_name(name: str) -> str:
    """Rule 1 only: "  Pick up the Bowl! " -> "pick up the bowl" (the form aliases are kept in)."""
    text = unicodedata.normalize("NFKC", name).casefold().translate(_APOSTROPHES)
    return " ".join(_NON_WORD.sub(" ", text).split())


@lru_cache(maxsize=8192)  # a run asks for the same few dozen names thousands of times
def canonical_name(name: str) -> str:
    """The canonical form of a skill name (module docstring); "" when nothing is left.

    >>> canonical_name("Pick up the Bowls.")
    'grasp bowl'
    """
    words = [singular(w) for w in surface_name(name).split() if w not in ARTICLES]
    return " ".join(_apply_synonyms(words))


def alias_of(name: str, skill_name: str) -> str | None:
    """The alias to record when candidate `name` is assigned to the skill named `skill_name`.

    Its surface form, or None when that differs from the skill name only by case, punctuation,
    spacing or articles ("Grasp the Bowl." for "grasp bowl"): such variants are not worth a
    line in the file, while plurals, synonyms and embedding matches are.
    """
    alias = surface_name(name)
    if " ".join(w for w in alias.split() if w not in ARTICLES) == skill_name:
        return None
    return alias


__all__ = ["ARTICLES", "VERB_SYNONYMS", "alias_of", "canonical_name", "singular", "surface_name"]
