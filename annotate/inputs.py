"""Walk a folder of recordings and stream its demos, one episode in memory at a time.

With `skip_bad`, an input (or one episode of it) that fails to read is recorded with its reason
and the walk goes on; without it, the first bad input stops the walk with its one-line error.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from annotate.demo import Demo
from annotate.errors import BadInputError
from annotate.readers import get_reader
from annotate.readers.base import ReadOptions
from annotate.readers.detect import detect, iter_inputs


@dataclass(frozen=True)
class Skipped:
    """An input (or episode) left out by `--skip-bad`, and why (the one-line error)."""

    path: str
    reason: str


def iter_demos(
    root: Path,
    options: ReadOptions,
    fmt: str | None = None,
    skip_bad: bool = False,
    on_skip: Callable[[Skipped], None] | None = None,
) -> Iterator[Demo]:
    """Demos of every input under `root` in sorted path order.

    fmt forces one format for every input instead of detecting it.
    """
    for path in iter_inputs(root):
        try:
            reader = get_reader(fmt or detect(path))
            yield from reader.episodes(path, options)
        except BadInputError as error:
            if not skip_bad:
                raise
            if on_skip is not None:
                on_skip(Skipped(str(path), str(error)))
