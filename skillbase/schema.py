"""The skill base document: frozen records, their invariants, and the JSON mapping (DESIGN.md).

A base only grows. Skill ids are dense from 0 and never change, because they index the execution
experts of every checkpoint trained on shards annotated with the base. `history` holds one entry
per version, and it is complete: the skills, aliases and counts of every earlier version can be
rebuilt from it (`skillbase.diff.history_version`). `SkillBase.__post_init__` enforces all of
this, so a `SkillBase` that exists is consistent, whether it was built in memory or read from disk.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from skillbase.errors import SkillBaseError

FORMAT = "sce-skillbase"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class FirstSeen:
    """Where a skill was first assigned: task id and episode id (DESIGN.md's canonical demo)."""

    task: str
    episode: str


@dataclass(frozen=True)
class Skill:
    """One reusable skill.

    id: dense from 0, stable forever; name: canonical (`skillbase.names.canonical_name`) when the
    base was written; aliases: the other names that matched it, in surface form
    (`skillbase.names.alias_of`), sorted; created_in_version:
    the version that added it; count: segments assigned to it over all versions.
    """

    id: int
    name: str
    description: str
    aliases: tuple[str, ...]
    created_in_version: int
    first_seen: FirstSeen
    count: int


@dataclass(frozen=True)
class Alias:
    """A raw name recorded as an alias of skill `id` in one version."""

    id: int
    alias: str


@dataclass(frozen=True)
class HistoryEntry:
    """What one version changed: ids added, aliases recorded, segments counted per id, by `run`.

    `counted` maps skill id -> segments assigned in this version (> 0); it is copied into id
    order on construction. Do not mutate it.
    """

    version: int
    run: str
    added: tuple[int, ...]
    aliased: tuple[Alias, ...]
    counted: Mapping[int, int]
    updated: str

    def __post_init__(self) -> None:
        # Own a sorted copy: the caller's dict may change later, and id order is the file order.
        object.__setattr__(self, "counted", dict(sorted(self.counted.items())))


@dataclass(frozen=True)
class SkillBase:
    """One version of a skill base; `SkillBase()` is the empty base (version 0, no history).

    updated: ISO-8601 UTC time of the latest version, None for version 0.
    """

    version: int = 0
    updated: str | None = None
    skills: tuple[Skill, ...] = ()
    history: tuple[HistoryEntry, ...] = ()

    def __post_init__(self) -> None:
        _check(self)

    @classmethod
    def empty(cls) -> SkillBase:
        """The base every demonstration stream starts from (paper Sec. 3.3: B = ∅)."""
        return cls()

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (plain dicts, lists, str and int)."""
        return {
            "format": FORMAT,
            "history": [_entry_to_dict(entry) for entry in self.history],
            "schema_version": SCHEMA_VERSION,
            "skills": [_skill_to_dict(skill) for skill in self.skills],
            "updated": self.updated,
            "version": self.version,
        }

    @classmethod
    def from_dict(cls, obj: object) -> SkillBase:
        """Parse the JSON document; SkillBaseError names the first bad field."""
        top = _mapping(obj, "document")
        fmt = top.get("format")
        if fmt != FORMAT:
            raise SkillBaseError(f"not a skill base (format is {fmt!r}, expected {FORMAT!r})")
        schema = _int(top, "schema_version", "document")
        if schema != SCHEMA_VERSION:
            raise SkillBaseError(
                f"schema_version {schema} is not supported (this toolkit reads {SCHEMA_VERSION})"
            )
        _keys(top, {"format", "history", "schema_version", "skills", "updated", "version"}, "")
        updated = top.get("updated")
        if updated is not None and not isinstance(updated, str):
            raise SkillBaseError("updated must be a string or null")
        return cls(
            version=_int(top, "version", "document"),
            updated=updated,
            skills=tuple(
                _skill_from(item, f"skills[{i}]")
                for i, item in enumerate(_list(top, "skills", "document"))
            ),
            history=tuple(
                _entry_from(item, f"history[{i}]")
                for i, item in enumerate(_list(top, "history", "document"))
            ),
        )


def _check(base: SkillBase) -> None:
    """Raise SkillBaseError unless `base` satisfies every invariant of the document."""
    if base.version != len(base.history):
        raise SkillBaseError(
            f"version is {base.version} but history has {len(base.history)} entries"
        )
    for i, entry in enumerate(base.history):
        if entry.version != i + 1:
            raise SkillBaseError(f"history[{i}].version is {entry.version}, expected {i + 1}")
    latest = base.history[-1].updated if base.history else None
    if base.updated != latest:
        raise SkillBaseError(f"updated is {base.updated!r} but the latest version says {latest!r}")
    names: set[str] = set()
    for i, skill in enumerate(base.skills):
        if skill.id != i:
            raise SkillBaseError(f"skills[{i}].id is {skill.id}, expected {i} (ids are dense)")
        if not skill.name or skill.name in names:
            raise SkillBaseError(f"skills[{i}].name {skill.name!r} is empty or not unique")
        names.add(skill.name)
        if not 1 <= skill.created_in_version <= base.version:
            raise SkillBaseError(f"skills[{i}].created_in_version is out of range")
        if i and skill.created_in_version < base.skills[i - 1].created_in_version:
            raise SkillBaseError(f"skills[{i}] was created before skills[{i - 1}]")
        if list(skill.aliases) != sorted(set(skill.aliases)) or skill.name in skill.aliases:
            raise SkillBaseError(f"skills[{i}].aliases must be sorted, unique and not the name")
    # The history must account for every skill, alias and count, so old versions can be rebuilt.
    counts: Counter[int] = Counter()
    aliases: dict[int, list[str]] = {}
    for entry in base.history:
        where = f"history[{entry.version - 1}]"
        known = sum(1 for s in base.skills if s.created_in_version <= entry.version)
        added = [s.id for s in base.skills if s.created_in_version == entry.version]
        if list(entry.added) != added:
            raise SkillBaseError(f"{where}.added is {list(entry.added)}, the skills say {added}")
        pairs = [(a.id, a.alias) for a in entry.aliased]
        if pairs != sorted(set(pairs)) or any(not 0 <= a.id < known for a in entry.aliased):
            raise SkillBaseError(f"{where}.aliased must be sorted, unique, of existing skills")
        for a in entry.aliased:
            aliases.setdefault(a.id, []).append(a.alias)
        for skill_id, n in entry.counted.items():
            if not 0 <= skill_id < known or n <= 0:
                raise SkillBaseError(f"{where}.counted[{skill_id}] is not a positive count")
            counts[skill_id] += n
    for skill in base.skills:
        if skill.count != counts[skill.id]:
            raise SkillBaseError(
                f"skills[{skill.id}].count is {skill.count}, the history says {counts[skill.id]}"
            )
        if sorted(aliases.get(skill.id, [])) != list(skill.aliases):
            raise SkillBaseError(f"skills[{skill.id}].aliases do not match the history")


def _skill_to_dict(skill: Skill) -> dict[str, Any]:
    return {
        "aliases": list(skill.aliases),
        "count": skill.count,
        "created_in_version": skill.created_in_version,
        "description": skill.description,
        "first_seen": {"episode": skill.first_seen.episode, "task": skill.first_seen.task},
        "id": skill.id,
        "name": skill.name,
    }


def _entry_to_dict(entry: HistoryEntry) -> dict[str, Any]:
    return {
        "added": list(entry.added),
        "aliased": [{"alias": a.alias, "id": a.id} for a in entry.aliased],
        "counted": {str(k): v for k, v in entry.counted.items()},  # JSON keys are strings
        "run": entry.run,
        "updated": entry.updated,
        "version": entry.version,
    }


def _skill_from(obj: object, where: str) -> Skill:
    item = _mapping(obj, where)
    _keys(
        item,
        {"aliases", "count", "created_in_version", "description", "first_seen", "id", "name"},
        where,
    )
    seen = _mapping(item.get("first_seen"), f"{where}.first_seen")
    _keys(seen, {"episode", "task"}, f"{where}.first_seen")
    return Skill(
        id=_int(item, "id", where),
        name=_str(item, "name", where),
        description=_str(item, "description", where),
        aliases=tuple(_strs(item, "aliases", where)),
        created_in_version=_int(item, "created_in_version", where),
        first_seen=FirstSeen(
            task=_str(seen, "task", f"{where}.first_seen"),
            episode=_str(seen, "episode", f"{where}.first_seen"),
        ),
        count=_int(item, "count", where),
    )


def _entry_from(obj: object, where: str) -> HistoryEntry:
    item = _mapping(obj, where)
    _keys(item, {"added", "aliased", "counted", "run", "updated", "version"}, where)
    aliased = []
    for i, raw in enumerate(_list(item, "aliased", where)):
        pair = _mapping(raw, f"{where}.aliased[{i}]")
        _keys(pair, {"alias", "id"}, f"{where}.aliased[{i}]")
        aliased.append(Alias(id=_int(pair, "id", where), alias=_str(pair, "alias", where)))
    counted = _mapping(item.get("counted"), f"{where}.counted")
    if not all(key.isdigit() for key in counted):
        raise SkillBaseError(f"{where}.counted keys must be skill ids")
    added = _list(item, "added", where)
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in added):
        raise SkillBaseError(f"{where}.added must be a list of skill ids")
    return HistoryEntry(
        version=_int(item, "version", where),
        run=_str(item, "run", where),
        added=tuple(added),
        aliased=tuple(aliased),
        counted={int(key): _int(counted, key, f"{where}.counted") for key in counted},
        updated=_str(item, "updated", where),
    )


# Small typed accessors: each names the field it rejects, so a damaged file is a one-line fix.


def _mapping(obj: object, where: str) -> Mapping[str, Any]:
    if not isinstance(obj, Mapping):
        raise SkillBaseError(f"{where or 'document'} must be a JSON object")
    return obj


def _keys(obj: Mapping[str, Any], expected: set[str], where: str) -> None:
    if set(obj) != expected:
        unknown, missing = sorted(set(obj) - expected), sorted(expected - set(obj))
        place = f"{where}: " if where else ""
        raise SkillBaseError(f"{place}unknown keys {unknown}, missing keys {missing}")


def _int(obj: Mapping[str, Any], key: str, where: str) -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise SkillBaseError(f"{where}.{key} must be an integer")
    return value


def _str(obj: Mapping[str, Any], key: str, where: str) -> str:
    value = obj.get(key)
    if not isinstance(value, str):
        raise SkillBaseError(f"{where}.{key} must be a string")
    return value


def _list(obj: Mapping[str, Any], key: str, where: str) -> list[Any]:
    value = obj.get(key)
    if not isinstance(value, list):
        raise SkillBaseError(f"{where}.{key} must be a list")
    return value


def _strs(obj: Mapping[str, Any], key: str, where: str) -> list[str]:
    value = _list(obj, key, where)
    if not all(isinstance(x, str) for x in value):
        raise SkillBaseError(f"{where}.{key} must be a list of strings")
    return value


__all__ = ["FORMAT", "SCHEMA_VERSION", "Alias", "FirstSeen", "HistoryEntry", "Skill", "SkillBase"]
