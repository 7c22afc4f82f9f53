"""Phase 2 of CSG: grounders that name each Phase 1 segment with a candidate skill.

    grounder = get_grounder("openai", GroundingConfig(base_url=..., model=..., cache_dir=...))
    candidates = ground_all(grounder, views, skills)   # one episode's segments, stream order

Grounders come from a registry ("stub", "openai", "transformers"; `register_grounder` adds
more); the model grounders are imported only when asked for, so the stub needs neither network
nor torch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from annotate.grounding.base import (
    BatchGrounder,
    Candidate,
    Grounder,
    GroundingConfig,
    KnownSkill,
    MotionSummary,
    SegmentView,
    find_existing,
    ground_all,
    normalize_name,
)
from annotate.grounding.errors import GroundingError
from annotate.grounding.nouns import InstructionNouns, parse_instruction
from annotate.grounding.stub import StubGrounder

__all__ = [
    "BatchGrounder",
    "Candidate",
    "Grounder",
    "GroundingConfig",
    "GroundingError",
    "InstructionNouns",
    "KnownSkill",
    "MotionSummary",
    "SegmentView",
    "StubGrounder",
    "available_grounders",
    "find_existing",
    "get_grounder",
    "ground_all",
    "normalize_name",
    "parse_instruction",
    "register_grounder",
]

GrounderFactory = Callable[[GroundingConfig], Grounder]


def _stub(config: GroundingConfig) -> Grounder:
    return StubGrounder(skill_names=config.skill_names)


def _openai(config: GroundingConfig) -> Grounder:
    from annotate.grounding.openai import OpenAIGrounder

    return OpenAIGrounder(config)


def _transformers(config: GroundingConfig) -> Grounder:
    from annotate.grounding.transformers_vlm import TransformersGrounder

    return TransformersGrounder(config)


_REGISTRY: dict[str, GrounderFactory] = {
    "stub": _stub,
    "openai": _openai,
    "transformers": _transformers,
}


def register_grounder(name: str, factory: GrounderFactory) -> None:
    """Make `factory` available as get_grounder(name, ...) (replaces an earlier one)."""
    _REGISTRY[name] = factory


def available_grounders() -> tuple[str, ...]:
    """The registered grounder names."""
    return tuple(_REGISTRY)


def get_grounder(name: str | None = None, config: GroundingConfig | None = None) -> Grounder:
    """The grounder `name` (default: config.grounder) built from `config` (default settings).

    Raises GroundingError for an unknown name or settings the grounder cannot use.
    """
    config = config if config is not None else GroundingConfig()
    name = name if name is not None else config.grounder
    if name not in _REGISTRY:
        raise GroundingError(f"unknown grounder {name!r}; known: {', '.join(_REGISTRY)}")
    if config.grounder != name:
        config = replace(config, grounder=name)
    return _REGISTRY[name](config)
