"""Versions of a skill base: rebuild an old one from history, compare two, render for a listing.

`history_version(base, v)` rebuilds version v of a file from its own history, so the `skills`
command can diff any two versions of one file; `diff` also compares two files (the copy in a
shards folder against the current base, say) and says whether the old ids are still valid.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

from skillbase.errors import SkillBaseError
from skillbase.schema import Alias, Skill, SkillBase


@dataclasses.dataclass(frozen=True)
class CountChange:
    """Segments assigned to skill `id` in the old and the new base."""

    id: int
    name: str
    old: int
    new: int


@dataclasses.dataclass(frozen=True)
class SkillDiff:
    """What changed from `old_version` to `new_version`.

    added: skills only in new; aliased: aliases new to skills present in both; counts: count
    changes of skills present in both. removed and renamed are empty between two versions of
    one file (a base only grows); otherwise the old base's ids are not valid in the new one.
    """

    old_version: int
    new_version: int
    added: tuple[Skill, ...] = ()
    aliased: tuple[Alias, ...] = ()
    counts: tuple[CountChange, ...] = ()
    removed: tuple[Skill, ...] = ()
    renamed: tuple[tuple[Skill, Skill], ...] = ()

    @property
    def compatible(self) -> bool:
        """Whether every id of the old base means the same skill in the new one."""
        return not self.removed and not self.renamed

    @property
    def unchanged(self) -> bool:
        return not (self.added or self.aliased or self.counts or self.removed or self.renamed)


def diff(old: SkillBase, new: SkillBase) -> SkillDiff:
    """Compare two bases skill by skill (by id)."""
    common = min(len(old.skills), len(new.skills))
    aliased: list[Alias] = []
    counts: list[CountChange] = []
    renamed: list[tuple[Skill, Skill]] = []
    for before, after in zip(old.skills[:common], new.skills[:common], strict=True):
        if before.name != after.name:
            renamed.append((before, after))
            continue
        known = set(before.aliases)
        aliased.extend(Alias(id=after.id, alias=a) for a in after.aliases if a not in known)
        if before.count != after.count:
            counts.append(CountChange(after.id, after.name, before.count, after.count))
    return SkillDiff(
        old_version=old.version,
        new_version=new.version,
        added=new.skills[common:],
        aliased=tuple(aliased),
        counts=tuple(counts),
        removed=old.skills[common:],
        renamed=tuple(renamed),
    )


def history_version(base: SkillBase, version: int) -> SkillBase:
    """`base` as it was at `version` (0 to base.version), rebuilt from its history."""
    if not 0 <= version <= base.version:
        raise SkillBaseError(f"version {version} is not in 0..{base.version}")
    entries = base.history[:version]
    counts: Counter[int] = Counter()
    aliases: dict[int, list[str]] = {}
    for entry in entries:
        counts.update(entry.counted)
        for a in entry.aliased:
            aliases.setdefault(a.id, []).append(a.alias)
    skills = tuple(
        dataclasses.replace(s, count=counts[s.id], aliases=tuple(sorted(aliases.get(s.id, []))))
        for s in base.skills
        if s.created_in_version <= version
    )
    return SkillBase(
        version=version,
        updated=entries[-1].updated if entries else None,
        skills=skills,
        history=entries,
    )


def format_diff(change: SkillDiff) -> str:
    """Lines for a terminal: a summary, then `+` added, `~` aliased, `=` counts, `!` breaking."""
    lines = [
        f"skill base v{change.old_version} -> v{change.new_version}: {len(change.added)} added, "
        f"{len(change.aliased)} aliased, {len(change.counts)} counts changed"
        + ("" if change.compatible else ", NOT COMPATIBLE (ids removed or renamed)")
    ]
    lines += [
        f"+ {s.id:>3}  {s.name}  (count {s.count}, first seen {_seen(s)})" for s in change.added
    ]
    lines += [f"~ {a.id:>3}  alias {a.alias!r}" for a in change.aliased]
    lines += [
        f"= {c.id:>3}  {c.name}  count {c.old} -> {c.new} ({c.new - c.old:+d})"
        for c in change.counts
    ]
    lines += [f"! {s.id:>3}  {s.name}  removed" for s in change.removed]
    lines += [f"! {a.id:>3}  renamed {a.name!r} -> {b.name!r}" for a, b in change.renamed]
    return "\n".join(lines)


def _seen(skill: Skill) -> str:
    return f"{skill.first_seen.task} / {skill.first_seen.episode}"


def format_table(base: SkillBase) -> str:
    """A `skills` listing: a summary line, then id, name, count, first seen, aliases."""
    total = sum(s.count for s in base.skills)
    head = (
        f"skill base version {base.version} (updated {base.updated or 'never'}): "
        f"{len(base.skills)} skills, {total} segments"
    )
    if not base.skills:
        return head
    rows = [("id", "name", "count", "first seen (task / episode)", "aliases")]
    rows += [(str(s.id), s.name, str(s.count), _seen(s), "; ".join(s.aliases)) for s in base.skills]
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = [head]
    for row in rows:
        cells = [
            row[0].rjust(widths[0]),
            row[1].ljust(widths[1]),
            row[2].rjust(widths[2]),
            row[3].ljust(widths[3]),
            row[4],
        ]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


__all__ = [
    "CountChange",
    "SkillDiff",
    "diff",
    "format_diff",
    "format_table",
    "history_version",
]
