"""Match-or-add: canonical and alias matches, embedder matches with a threshold, dense ids."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from skillbase.errors import SkillBaseError
from skillbase.match import Session
from skillbase.schema import Alias, FirstSeen, HistoryEntry, Skill, SkillBase

T0 = "2024-01-01T00:00:00Z"


class BagOfWords:
    """A deterministic test embedder: word-count vectors over a vocabulary grown on first sight."""

    def __init__(self, dim: int = 64) -> None:
        self.vocab: dict[str, int] = {}
        self.dim = dim
        self.calls: list[list[str]] = []

    def embed(self, texts: list[str]) -> np.ndarray:
        self.calls.append(list(texts))
        out = np.zeros((len(texts), self.dim), dtype=np.float32)
        for row, text in enumerate(texts):
            for word in text.split():
                out[row, self.vocab.setdefault(word, len(self.vocab))] += 1
        return out


def assign(session: Session, name: str, episode: str = "ep0") -> int:
    return session.match_or_add(name, task="task", episode=episode).skill.id


def test_the_first_candidate_of_an_empty_base_is_skill_0() -> None:
    session = Session(SkillBase.empty())
    got = session.match_or_add("Grasp the Bowl.", "close on the bowl", task="t1", episode="e1")
    assert got.added and got.matched_by == "new" and got.score is None
    assert got.skill == Skill(
        id=0, name="grasp bowl", description="close on the bowl", aliases=(),
        created_in_version=1, first_seen=FirstSeen("t1", "e1"), count=1,
    )  # fmt: skip


def test_canonical_matches_reuse_and_new_names_get_the_next_dense_id() -> None:
    session = Session(SkillBase.empty())
    names = [
        "grasp the bowl",
        "Grasp the bowls",
        "carry the bowl to the plate",
        "carry the bowl",
        "pick up the bowl",
        "place the bowl on the plate",
        "put the bowl on the plate",
    ]
    assert [assign(session, n) for n in names] == [0, 0, 1, 2, 0, 3, 3]
    assert [s.count for s in session.skills] == [3, 1, 1, 2]
    # Only real variants become aliases; case, punctuation and articles do not.
    assert session.skills[0].aliases == ("grasp the bowls", "pick up the bowl")
    assert session.skills[3].aliases == ("put the bowl on the plate",)


def test_a_matched_skill_keeps_its_first_description_and_first_seen() -> None:
    session = Session(SkillBase.empty())
    session.match_or_add("open drawer", "first", task="a", episode="1")
    got = session.match_or_add("open the drawer", "second", task="b", episode="2")
    assert not got.added and got.matched_by == "name"
    assert got.skill.description == "first" and got.skill.first_seen == FirstSeen("a", "1")


def test_build_makes_one_version_with_its_history_entry() -> None:
    session = Session(SkillBase.empty())
    for name in ["grasp bowl", "pick up the bowl", "place bowl", "grasp bowl"]:
        assign(session, name)
    base = session.build(run="run-1", updated=T0)
    assert base.version == 1 and base.updated == T0
    assert base.history == (
        HistoryEntry(version=1, run="run-1", added=(0, 1),
                     aliased=(Alias(0, "pick up the bowl"),), counted={0: 3, 1: 1}, updated=T0),
    )  # fmt: skip
    again = Session(base)
    assert again.build(run="run-2", updated=T0) is base  # no change, no version
    assert assign(again, "place the bowl") == 1 and assign(again, "push plate") == 2
    grown = again.build(run="run-2", updated="2024-01-02T00:00:00Z")
    assert grown.version == 2 and grown.skills[:2] == (base.skills[0], grown.skills[1])
    assert grown.skills[2].created_in_version == 2 and grown.history[1].added == (2,)


def test_a_caller_that_merges_candidates_counts_the_segments_itself() -> None:
    """count=False assigns without counting; count_segments counts what the caller stores
    (an annotation run: one segment per run of one skill), in the skill and the history."""
    session = Session(SkillBase.empty())
    names = ["reach the cube", "reach cube", "grasp the cube", "reach the cube"]
    got = [session.match_or_add(n, task="t", episode="e", count=False) for n in names]
    assert [g.skill.id for g in got] == [0, 0, 1, 0] and [g.skill.count for g in got] == [0] * 4
    assert got[0].added and not got[1].added
    assert session.count_segments(0, 2).count == 2 and session.count_segments(1).count == 1
    base = session.build(run="r", updated=T0)
    assert [s.count for s in base.skills] == [2, 1]
    assert base.history[0].counted == {0: 2, 1: 1}
    assert SkillBase.from_dict(base.to_dict()) == base  # the history accounts for the counts
    with pytest.raises(SkillBaseError, match="no skill 2"):
        Session(base).count_segments(2)
    with pytest.raises(SkillBaseError, match="not positive"):
        Session(base).count_segments(0, 0)


def test_the_embedder_matches_above_the_threshold_and_records_an_alias() -> None:
    base = Session(SkillBase.empty())
    assign(base, "grasp bowl")
    built = base.build(run="r", updated=T0)
    # cos("grasp bowl", "grasp red bowl") = 2 / sqrt(2 * 3) = 0.816
    strict = Session(built, embedder=BagOfWords(), threshold=0.85)
    got = strict.match_or_add("grasp the red bowl", task="t", episode="e")
    assert got.added and got.score == pytest.approx(2 / np.sqrt(6))
    loose = Session(built, embedder=BagOfWords(), threshold=0.8)
    got = loose.match_or_add("grasp the red bowl", task="t", episode="e")
    assert not got.added and got.matched_by == "embedding" and got.skill.id == 0
    assert got.skill.aliases == ("grasp the red bowl",)
    # The alias remembers the match: a later run without an embedder assigns the same id.
    rerun = Session(loose.build(run="r2", updated=T0))
    got = rerun.match_or_add("Grasp the red bowl.", task="t", episode="e")
    assert got.matched_by == "alias" and got.skill.id == 0


def test_the_embedder_sees_each_skill_once_and_ties_go_to_the_lowest_id() -> None:
    embedder = BagOfWords()
    session = Session(SkillBase.empty(), embedder=embedder, threshold=0.6)
    assert assign(session, "grasp bowl") == 0
    assert assign(session, "grasp plate") == 1  # cos 0.5 < 0.6: new
    # "grasp" alone is equally near both (cos 0.707): the lowest id wins.
    got = session.match_or_add("grasp", task="t", episode="e")
    assert got.matched_by == "embedding" and got.skill.id == 0
    # Each skill name is embedded once, in one call with the candidate that needs it.
    assert embedder.calls == [["grasp bowl", "grasp plate"], ["grasp plate", "grasp"]]


def test_a_bad_embedder_or_threshold_is_an_error() -> None:
    class Wrong:
        def embed(self, texts: list[str]) -> np.ndarray:
            return np.ones((len(texts) + 1, 3))

    session = Session(SkillBase.empty(), embedder=Wrong())
    assign(session, "grasp bowl")  # an empty base needs no embedding
    with pytest.raises(SkillBaseError, match="shape"):
        assign(session, "lift bowl")
    with pytest.raises(SkillBaseError, match="threshold"):
        Session(SkillBase.empty(), threshold=1.5)


def test_an_empty_name_is_an_error() -> None:
    with pytest.raises(SkillBaseError, match="empty after normalisation"):
        assign(Session(SkillBase.empty()), "The...")


def test_an_inconsistent_base_cannot_be_built() -> None:
    good = Session(SkillBase.empty())
    assign(good, "grasp bowl")
    base = good.build(run="r", updated=T0)
    skill = base.skills[0]
    for skills, words in [
        ((replace(skill, id=1),), "dense"),
        ((replace(skill, count=5),), "the history says 1"),
        ((replace(skill, aliases=("x",)),), "aliases"),
    ]:
        with pytest.raises(SkillBaseError, match=words):
            SkillBase(version=1, updated=T0, skills=skills, history=base.history)
    with pytest.raises(SkillBaseError, match="version is 2"):
        SkillBase(version=2, updated=T0, skills=base.skills, history=base.history)
