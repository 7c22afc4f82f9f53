"""The one exception root of `skillbase`: every error is one line the user can act on."""

from __future__ import annotations

from pathlib import Path


def one_line(text: object) -> str:
    """`text` with every run of whitespace (newlines included) collapsed to one space."""
    return " ".join(str(text).split())


class SkillBaseError(Exception):
    """A problem with a skill base, its file or how it is used; str() is one line."""

    def __init__(self, message: object) -> None:
        super().__init__(one_line(message))


class DamagedFileError(SkillBaseError):
    """A skill base file that cannot be read or is not a valid skill base: "<path>: <reason>"."""

    def __init__(self, path: str | Path, reason: object) -> None:
        self.path = str(path)
        self.reason = one_line(reason)
        super().__init__(f"{self.path}: {self.reason}")


class LockTimeoutError(SkillBaseError):
    """Another process held the skill base lock for longer than the caller was willing to wait."""


class ConflictError(SkillBaseError):
    """The file changed under a session that held the lock: someone wrote it without the lock.

    Nothing was written; the session's changes (and the skill ids it handed out) were not saved.
    """


__all__ = ["ConflictError", "DamagedFileError", "LockTimeoutError", "SkillBaseError", "one_line"]
