"""Match-or-add (CSG Phase 2, paper Sec. 3.3): assign each candidate skill to a skill of the base.

A `Session` starts from one version of the base and takes the candidates of one annotation run
in demonstration order. Each candidate is matched, in this order, by

1. canonical name: `canonical_name(candidate) == canonical_name(skill.name)`;
2. alias: the canonical form of one of a skill's recorded aliases (this remembers what the
   embedder matched before, so a rerun without an embedder assigns the same ids);
3. embedding, only when an `Embedder` is given: the skill whose canonical name has the highest
   cosine similarity with the candidate's, if it reaches `threshold` (ties: the lowest id);

and when nothing matches it is added with the next dense id. Ids handed out by a session are
final: the session only appends, and `store.open_session` holds the file lock for the whole run
so no other writer can take the same ids (see `store`). `Session.build` turns the accumulated
changes into ONE new version.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, Protocol

import numpy as np

from skillbase.errors import SkillBaseError
from skillbase.names import alias_of, canonical_name
from skillbase.schema import Alias, FirstSeen, HistoryEntry, Skill, SkillBase

DEFAULT_THRESHOLD = 0.85

MatchedBy = Literal["name", "alias", "embedding", "new"]


class Embedder(Protocol):
    """Text embeddings for similarity matching (a sentence encoder, a VLM's text tower...)."""

    def embed(self, texts: list[str]) -> np.ndarray:
        """One row per text: float (N, D), same D on every call; need not be normalised."""
        ...


@dataclasses.dataclass(frozen=True)
class Assignment:
    """The skill a candidate was assigned to, as it is after the assignment (count included).

    score: the best cosine similarity when the embedder was consulted (also when it fell short
    of the threshold and the candidate was added, which helps to tune the threshold), else None.
    """

    skill: Skill
    added: bool
    matched_by: MatchedBy
    score: float | None = None


class Session:
    """The changes of one annotation run on top of `base`, built into one version by `build`."""

    def __init__(
        self,
        base: SkillBase,
        *,
        embedder: Embedder | None = None,
        threshold: float = DEFAULT_THRESHOLD,
    ) -> None:
        if not -1.0 <= threshold <= 1.0:
            raise SkillBaseError(f"threshold {threshold} is not a cosine similarity in [-1, 1]")
        self._embedder = embedder
        self._threshold = threshold
        # Unit rows for skills[:k]; kept across commits because skills are only ever appended.
        self._vectors: np.ndarray | None = None
        self._reset(base)

    def _reset(self, base: SkillBase) -> None:
        """Start over from `base` (after a commit: the written version) with nothing pending."""
        self._base = base
        self._skills = list(base.skills)
        self._added: list[int] = []
        self._aliased: set[tuple[int, str]] = set()
        self._counted: dict[int, int] = {}
        self._by_name: dict[str, int] = {}
        self._by_alias: dict[str, int] = {}
        for skill in base.skills:
            self._index(skill)

    def _index(self, skill: Skill) -> None:
        # setdefault: when canonicalisation rules change, two old names may collide; the lowest
        # id keeps winning, so assignments stay stable.
        self._by_name.setdefault(canonical_name(skill.name), skill.id)
        for alias in skill.aliases:
            self._by_alias.setdefault(canonical_name(alias), skill.id)

    @property
    def base(self) -> SkillBase:
        """The version this session started from (or last committed)."""
        return self._base

    @property
    def skills(self) -> tuple[Skill, ...]:
        """The skills as they are now, pending changes included (for the grounder's prompt)."""
        return tuple(self._skills)

    @property
    def pending(self) -> bool:
        """Whether there is anything for `build` to turn into a new version."""
        return bool(self._added or self._aliased or self._counted)

    def match_or_add(
        self, name: str, description: str = "", *, task: str, episode: str, count: bool = True
    ) -> Assignment:
        """Assign one segment's candidate skill `name`; add it when nothing matches.

        description is kept only for a new skill. task/episode become its `first_seen`.
        count: count the candidate as one segment of its skill. False leaves that to
        `count_segments`, for a caller whose stored segments are not its candidates (an
        annotation run merges adjacent candidates of one skill into one segment, and the count
        says how many segments of the skill the shards hold).
        """
        key = canonical_name(name)
        if not key:
            raise SkillBaseError(f"skill name {name!r} is empty after normalisation")
        matched_by: MatchedBy
        skill_id: int | None
        score: float | None = None
        if key in self._by_name:
            skill_id, matched_by = self._by_name[key], "name"
        elif key in self._by_alias:
            skill_id, matched_by = self._by_alias[key], "alias"
        else:
            skill_id, score = self._nearest(key)
            matched_by = "embedding"
        if skill_id is None:
            skill_id, matched_by = self._add(key, description, task=task, episode=episode), "new"
        skill = self._skills[skill_id]
        alias = alias_of(name, skill.name)
        aliases = skill.aliases
        if alias is not None and alias not in aliases:
            aliases = tuple(sorted((*aliases, alias)))
            self._aliased.add((skill_id, alias))
            self._by_alias.setdefault(canonical_name(alias), skill_id)
        self._skills[skill_id] = skill = dataclasses.replace(skill, aliases=aliases)
        if count:
            skill = self.count_segments(skill_id)
        added = matched_by == "new"
        return Assignment(skill=skill, added=added, matched_by=matched_by, score=score)

    def count_segments(self, skill_id: int, segments: int = 1) -> Skill:
        """Count `segments` more segments of skill `skill_id`; returns the skill as it is now."""
        if not 0 <= skill_id < len(self._skills):
            raise SkillBaseError(f"no skill {skill_id} to count (the base has {len(self._skills)})")
        if segments < 1:
            raise SkillBaseError(f"a count of {segments} segments is not positive")
        skill = self._skills[skill_id]
        self._skills[skill_id] = skill = dataclasses.replace(skill, count=skill.count + segments)
        self._counted[skill_id] = self._counted.get(skill_id, 0) + segments
        return skill

    def _add(self, key: str, description: str, *, task: str, episode: str) -> int:
        skill = Skill(
            id=len(self._skills),
            name=key,
            description=description.strip(),
            aliases=(),
            created_in_version=self._base.version + 1,
            first_seen=FirstSeen(task=task, episode=episode),
            count=0,
        )
        self._skills.append(skill)
        self._added.append(skill.id)
        self._index(skill)
        return skill.id

    def _nearest(self, key: str) -> tuple[int | None, float | None]:
        """The id and cosine of the skill nearest to `key` if it reaches the threshold."""
        if self._embedder is None or not self._skills:
            return None, None
        known = 0 if self._vectors is None else len(self._vectors)
        texts = [canonical_name(s.name) for s in self._skills[known:]] + [key]
        rows = _unit_rows(self._embedder.embed(texts), len(texts))
        if self._vectors is not None and rows.shape[1] != self._vectors.shape[1]:
            raise SkillBaseError("the embedder changed its vector size between calls")
        old = self._vectors if self._vectors is not None else rows[:0]
        self._vectors = np.vstack([old, rows[:-1]])
        cosines = self._vectors @ rows[-1]  # (K,)
        best = int(np.argmax(cosines))  # first maximum: ties go to the lowest id
        score = float(cosines[best])
        return (best if score >= self._threshold else None), score

    def build(self, *, run: str, updated: str) -> SkillBase:
        """The base with this session's changes as ONE new version; `base` itself when none.

        run: the caller's run id, recorded in the history; updated: ISO-8601 UTC time.
        """
        if not self.pending:
            return self._base
        version = self._base.version + 1
        entry = HistoryEntry(
            version=version,
            run=run,
            added=tuple(self._added),
            aliased=tuple(Alias(id=i, alias=a) for i, a in sorted(self._aliased)),
            counted=self._counted,
            updated=updated,
        )
        return SkillBase(
            version=version,
            updated=updated,
            skills=tuple(self._skills),
            history=(*self._base.history, entry),
        )


def _unit_rows(vectors: np.ndarray, n: int) -> np.ndarray:
    """`vectors` as float64 (n, D) rows of unit length (zero rows stay zero: cosine 0)."""
    rows = np.asarray(vectors, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[0] != n or rows.shape[1] == 0:
        raise SkillBaseError(f"the embedder returned shape {rows.shape}, expected ({n}, D)")
    if not np.isfinite(rows).all():
        raise SkillBaseError("the embedder returned non-finite values")
    norms = np.linalg.norm(rows, axis=1, keepdims=True)
    return np.divide(rows, norms, out=np.zeros_like(rows), where=norms > 0)


__all__ = ["DEFAULT_THRESHOLD", "Assignment", "Embedder", "MatchedBy", "Session"]
