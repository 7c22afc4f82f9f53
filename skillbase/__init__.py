"""The versioned JSON skill base (DESIGN.md "The skill base"; paper Sec. 3.3, Phase 2).

Typical annotation run::

    with open_session("data/skillbase.json", run=run_id) as session:
        for segment in segments:                       # in demonstration order
            got = session.match_or_add(candidate, description, task=task, episode=episode)
            write_rows(segment, skill_id=got.skill.id)
        base = session.commit()                        # ONE new version, atomically
"""

from __future__ import annotations

from skillbase.diff import CountChange, SkillDiff, diff, format_diff, format_table, history_version
from skillbase.errors import ConflictError, DamagedFileError, LockTimeoutError, SkillBaseError
from skillbase.match import DEFAULT_THRESHOLD, Assignment, Embedder, Session
from skillbase.names import canonical_name
from skillbase.schema import Alias, FirstSeen, HistoryEntry, Skill, SkillBase
from skillbase.store import LockedSession, dumps, load, loads, locked, open_session, save, utc_now

__all__ = [
    "DEFAULT_THRESHOLD",
    "Alias",
    "Assignment",
    "ConflictError",
    "CountChange",
    "DamagedFileError",
    "Embedder",
    "FirstSeen",
    "HistoryEntry",
    "LockTimeoutError",
    "LockedSession",
    "Session",
    "Skill",
    "SkillBase",
    "SkillBaseError",
    "SkillDiff",
    "canonical_name",
    "diff",
    "dumps",
    "format_diff",
    "format_table",
    "history_version",
    "load",
    "loads",
    "locked",
    "open_session",
    "save",
    "utc_now",
]
