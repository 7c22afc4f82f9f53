"""What a VLM grounder is asked, the JSON schema of its answer, and how the answer is read.

The prompt is versioned: a version names one fixed text, and the version is part of every cache
key, so changing the words means adding a version, never editing one. The paper defines the
task (ground a segment's frames and the instruction against the current skill base, propose a
candidate skill, Sec. 3.3) but prints no prompt, so "csg-1" is ours.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from annotate.grounding.base import (
    KnownSkill,
    MotionSummary,
    SegmentView,
    find_existing,
    normalize_name,
)
from annotate.grounding.errors import GroundingError, InvalidAnswer

MAX_NAME_CHARS = 80

ANSWER_SCHEMA: dict[str, object] = {
    "type": "object",
    "properties": {
        "name": {"type": "string", "minLength": 1, "maxLength": MAX_NAME_CHARS},
        "description": {"type": "string"},
        "existing_id": {"type": ["integer", "null"]},
    },
    "required": ["name", "description", "existing_id"],
    "additionalProperties": False,
}

_SYSTEM_CSG1 = (
    "You annotate robot manipulation demonstrations with reusable skills. A demonstration has "
    "been cut into segments at gripper changes and at changes of the arm's motion; you name the "
    "one primitive skill a segment performs. Skills are shared across tasks: prefer an existing "
    "skill of the skill base whenever the segment does the same thing. Answer with JSON only."
)

_RULES_CSG1 = """Answer with one JSON object and nothing else:
{"name": "...", "description": "...", "existing_id": <id or null>}
- name: a short imperative verb phrase for one primitive skill and its object, lower case, at \
most 8 words, e.g. "reach the bowl", "grasp the bowl", "lift the bowl", "carry the bowl to the \
plate", "lower the bowl onto the plate", "release the bowl", "pull the drawer". No task \
numbers, colours or positions unless two objects of the same kind must be told apart.
- description: one sentence saying what the robot does.
- existing_id: the id of the skill base entry this segment performs (then use its exact \
name), or null to propose a new skill."""


def _motion_lines(label: str, motion: MotionSummary) -> list[str]:
    dx, dy, dz = motion.displacement
    lateral = math.hypot(dx, dy)
    trend = ("still" if motion.path_length < 0.01 else "mostly up" if dz > lateral
             else "mostly down" if -dz > lateral else "mostly sideways")
    event = {"close": "the gripper closes", "open": "the gripper opens",
             None: "the gripper does not change"}[motion.gripper_event]
    return [
        f"{label}: {event} (opening {motion.gripper_start:.2f} -> {motion.gripper_end:.2f}, "
        f"1 = open); the end effector moves dx={dx:+.3f} m, dy={dy:+.3f} m, dz={dz:+.3f} m "
        f"({trend}), path {motion.path_length:.3f} m, mean speed {motion.mean_speed:.3f} m/s, "
        f"{motion.duration_s:.2f} s."
    ]


def _user_csg1(view: SegmentView, skills: Sequence[KnownSkill]) -> str:
    count = f" of {view.segment_count}" if view.segment_count else ""
    start = {"start": "the start of the demonstration", "gripper": "a gripper change",
             "motion": "a change of the arm's motion"}[view.boundary]
    n = len(view.key_frames)
    camera = f" from the {view.camera} camera" if view.camera else ""
    frames = (f"The {n} image(s) are key frames of this segment{camera}, in time order."
              if n else "No images are available for this segment.")
    lines = [
        f'Task instruction: "{view.instruction or "(none)"}"',
        f"Segment {view.segment_index + 1}{count}, frames {view.start}-{view.end - 1}, "
        f"starting at {start}. {frames}",
        f"Before this segment the gripper closed {view.grasps_before} time(s) and opened "
        f"{view.releases_before} time(s); it is "
        f"{'holding an object' if view.holding else 'not holding anything'} at the start.",
        *_motion_lines("This segment", view.motion),
    ]
    if view.previous is not None:
        lines += _motion_lines("Previous segment", view.previous)
    if view.next is not None:
        lines += _motion_lines("Next segment", view.next)
    lines.append("")
    if skills:
        lines.append("Skill base (id: name - description):")
        lines += [f"{s.id}: {s.name} - {s.description}".rstrip(" -") for s in skills]
    else:
        lines.append("The skill base is empty: propose the first skill (existing_id null).")
    lines += ["", _RULES_CSG1]
    return "\n".join(lines)


PROMPTS = {"csg-1": (_SYSTEM_CSG1, _user_csg1)}


def check_prompt_version(version: str) -> None:
    """Raise GroundingError unless `version` names a prompt."""
    if version not in PROMPTS:
        raise GroundingError(f"unknown prompt version {version!r}; known: {', '.join(PROMPTS)}")


def prompt_texts(
    view: SegmentView, skills: Sequence[KnownSkill], version: str
) -> tuple[str, str]:
    """(system, user) prompt text of `version` for one segment and the current skill base."""
    check_prompt_version(version)
    system, user = PROMPTS[version]
    return system, user(view, skills)


def response_format() -> dict[str, object]:
    """The OpenAI `response_format` asking for ANSWER_SCHEMA (vLLM, SGLang, Ollama honour it)."""
    return {"type": "json_schema",
            "json_schema": {"name": "skill_candidate", "strict": True, "schema": ANSWER_SCHEMA}}


@dataclass(frozen=True)
class Answer:
    """A model's valid answer, with existing_id checked against the skills it was shown."""

    name: str
    description: str
    existing_id: int | None


_THINK = re.compile(r"<think>.*?</think>", re.DOTALL | re.IGNORECASE)
_FENCE = re.compile(r"```[a-zA-Z]*\s*(.*?)```", re.DOTALL)


def extract_json(text: str) -> dict[str, object]:
    """The first JSON object in a reply, past <think> blocks and ``` fences.

    Raises InvalidAnswer for a reply with none (truncated, prose, an unclosed <think>).
    """
    text = _THINK.sub("", text)
    if re.search(r"<think>", text, re.IGNORECASE):
        raise InvalidAnswer("the reasoning block never ends (answer cut off?)")
    fenced = _FENCE.findall(text)
    decoder = json.JSONDecoder()
    for chunk in [*fenced, text]:
        for match in re.finditer(r"\{", chunk):
            try:
                value, _ = decoder.raw_decode(chunk, match.start())
            except json.JSONDecodeError:
                continue
            if isinstance(value, dict):
                return value
    snippet = " ".join(text.split())[:80]
    raise InvalidAnswer(f"no complete JSON object in the answer: {snippet!r}")


def parse_answer(text: str, skills: Sequence[KnownSkill]) -> Answer:
    """The answer in `text`, validated: a one-line name, a description, a known id or None.

    A known existing_id wins (the name becomes that skill's); an unknown one is dropped; a name
    equal to a known skill's gets that skill's id.
    """
    data = extract_json(text)
    name, description, existing = data.get("name"), data.get("description", ""), \
        data.get("existing_id")
    if not isinstance(name, str) or not name.strip():
        raise InvalidAnswer("the answer has no name")
    name = normalize_name(name)
    if len(name) > MAX_NAME_CHARS:
        raise InvalidAnswer(f"the skill name is longer than {MAX_NAME_CHARS} characters")
    if not isinstance(description, str):
        description = ""
    description = " ".join(description.split())
    if isinstance(existing, str) and existing.strip().isdigit():
        existing = int(existing)
    if isinstance(existing, bool) or not isinstance(existing, int):
        existing = None
    by_id = {s.id: s for s in skills}
    if existing in by_id:
        return Answer(by_id[existing].name, description or by_id[existing].description, existing)
    return Answer(name, description, find_existing(name, skills))
