"""The grounders' exception: one line, safe to show (it never holds an API key)."""

from __future__ import annotations

from annotate.errors import AnnotateError


class GroundingError(AnnotateError):
    """Phase 2 could not name a segment (bad settings, an unreachable model, no valid answer).

    str() is one line; secrets are scrubbed before the message is built.
    """

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class InvalidAnswer(GroundingError):
    """A model's reply that is not a usable skill candidate (retried, then the fallback)."""
