"""The one exception root of `annotate`."""

from __future__ import annotations


class AnnotateError(Exception):
    """A problem with the user's input or settings, reported as one line."""


class BadInputError(AnnotateError):
    """An input file (or one episode/topic in it) that cannot be read, and why.

    str() is the one line shown to the user: "<path>[ episode <key>][ topic <topic>]: <reason>".
    """

    def __init__(
        self, path: str, reason: str, *, episode: str | None = None, topic: str | None = None
    ) -> None:
        self.path = str(path)
        self.reason = " ".join(str(reason).split())  # never more than one line
        self.episode = episode
        self.topic = topic
        where = self.path
        if episode is not None:
            where += f" episode {episode}"
        if topic is not None:
            where += f" topic {topic}"
        super().__init__(f"{where}: {self.reason}")
