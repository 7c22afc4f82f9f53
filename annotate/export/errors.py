"""The export's exception: a one-line `AnnotateError`, so the CLI reports it like any other."""

from __future__ import annotations

from annotate.errors import AnnotateError


class ExportError(AnnotateError):
    """Shards that cannot be exported, a bad setting or an output in the way, and why."""
