"""Phase 2's last step: adjacent segments grounded to the same skill become one segment.

Phase 1 cuts wherever the robot state changes; some of those cuts fall inside one skill (a
teleoperator's pause, a turn while reaching, a second look before grasping), and Phase 2 then
grounds both sides to the same skill. A transition the trainer would learn there is no skill
transition, so the shards keep one segment per run of equal skills: it spans the run, keeps the
first part's `boundary` (why the run starts), and segment indices are renumbered. So a skill
sequence reads as skills ("reach -> grasp -> lift"), and in the shards (schema version 2) no
two adjacent segments of an episode share a skill id.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["merge_same_skill"]


def merge_same_skill(
    segments: Sequence[tuple[int, int, str]], skills: Sequence[tuple[int, str]]
) -> tuple[tuple[tuple[int, int, str], ...], tuple[tuple[int, str], ...]]:
    """Segments (start, end exclusive, boundary) and their (skill id, name), one per run of
    equal skill ids: contiguous still, covering the same frames."""
    if len(segments) != len(skills):
        raise ValueError(f"{len(segments)} segments but {len(skills)} skills")
    merged: list[tuple[int, int, str]] = []
    names: list[tuple[int, str]] = []
    for (start, end, boundary), skill in zip(segments, skills, strict=True):
        if names and names[-1][0] == skill[0]:
            first, _, why = merged[-1]
            merged[-1] = (first, end, why)
        else:
            merged.append((start, end, boundary))
            names.append(skill)
    return tuple(merged), tuple(names)
