"""Versions: every old version rebuilt from history, diffs between versions and files, listings."""

from __future__ import annotations

import pytest

from skillbase.diff import CountChange, diff, format_diff, format_table, history_version
from skillbase.errors import SkillBaseError
from skillbase.match import Session
from skillbase.schema import Alias, SkillBase

RUNS = [
    ("r1", ["grasp the bowl", "place the bowl on the plate", "grasp bowl"]),
    ("r2", ["pick up the bowl", "open the drawer"]),
    ("r3", ["open the drawers", "close the drawer", "place the bowl on the plate"]),
]


def grow(base: SkillBase, names: list[str], *, run: str) -> SkillBase:
    session = Session(base)
    for k, name in enumerate(names):
        session.match_or_add(name, f"how to {name}", task=f"task-{run}", episode=f"ep{k}")
    return session.build(run=run, updated=f"2024-01-0{base.version + 1}T00:00:00Z")


@pytest.fixture
def versions() -> list[SkillBase]:
    """The base after each run, as it was built: versions[v] is version v."""
    out = [SkillBase.empty()]
    for run, names in RUNS:
        out.append(grow(out[-1], names, run=run))
    return out


def test_every_version_is_rebuilt_exactly_from_the_latest(versions: list[SkillBase]) -> None:
    latest = versions[-1]
    for v, expected in enumerate(versions):
        assert history_version(latest, v) == expected
    with pytest.raises(SkillBaseError, match=r"not in 0\.\.3"):
        history_version(latest, 4)


def test_a_diff_lists_added_aliased_and_count_changes(versions: list[SkillBase]) -> None:
    change = diff(versions[1], versions[3])
    assert (change.old_version, change.new_version) == (1, 3)
    assert [s.name for s in change.added] == ["open drawer", "close drawer"]
    assert change.aliased == (Alias(0, "pick up the bowl"),)
    assert change.counts == (
        CountChange(0, "grasp bowl", 2, 3),
        CountChange(1, "place bowl on plate", 1, 2),
    )
    assert change.compatible and not change.unchanged
    assert diff(versions[2], versions[2]).unchanged
    assert format_diff(change).splitlines() == [
        "skill base v1 -> v3: 2 added, 1 aliased, 2 counts changed",
        "+   2  open drawer  (count 2, first seen task-r2 / ep1)",
        "+   3  close drawer  (count 1, first seen task-r3 / ep1)",
        "~   0  alias 'pick up the bowl'",
        "=   0  grasp bowl  count 2 -> 3 (+1)",
        "=   1  place bowl on plate  count 1 -> 2 (+1)",
    ]


def test_a_diff_of_unrelated_bases_says_the_ids_are_not_compatible() -> None:
    one = grow(SkillBase.empty(), ["grasp bowl", "place bowl"], run="a")
    other = grow(SkillBase.empty(), ["grasp bowl"], run="b")
    other = grow(other, ["open drawer"], run="b2")
    shrunk = diff(one, grow(SkillBase.empty(), ["grasp bowl"], run="c"))
    assert [s.name for s in shrunk.removed] == ["place bowl"] and not shrunk.compatible
    renamed = diff(one, other)
    assert [(a.name, b.name) for a, b in renamed.renamed] == [("place bowl", "open drawer")]
    assert format_diff(renamed).splitlines() == [
        "skill base v1 -> v2: 0 added, 0 aliased, 0 counts changed, "
        "NOT COMPATIBLE (ids removed or renamed)",
        "!   1  renamed 'place bowl' -> 'open drawer'",
    ]


def test_the_table_lists_id_name_count_first_seen_and_aliases(versions: list[SkillBase]) -> None:
    lines = format_table(versions[3]).splitlines()
    assert lines[0] == "skill base version 3 (updated 2024-01-03T00:00:00Z): 4 skills, 8 segments"
    assert lines[1].split() == ["id", "name", "count", "first", "seen", "(task", "/", "episode)",
                                "aliases"]  # fmt: skip
    assert lines[2].split() == ["0", "grasp", "bowl", "3", "task-r1", "/", "ep0", "pick", "up",
                                "the", "bowl"]  # fmt: skip
    assert lines[4].split()[:3] == ["2", "open", "drawer"] and lines[4].endswith("open the drawers")
    assert format_table(SkillBase.empty()) == (
        "skill base version 0 (updated never): 0 skills, 0 segments"
    )
