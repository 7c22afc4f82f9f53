"""Write under a temporary name in the same folder, then rename into place.

A reader (another process, the next run after a kill) sees the old file or the new one, never a
half-written one. The temporary name is hidden and carries the pid, so two writers never share
one and a leftover is recognisable (`.<name>.tmp-<pid>`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path


def temp_path(final: Path, suffix: str = "") -> Path:
    """The sibling temp name of `final`: same folder (so os.replace is a rename), hidden, per
    process. `suffix` keeps an extension a writer insists on (`np.savez` adds `.npz`)."""
    return final.with_name(f".{final.name}.tmp-{os.getpid()}{suffix}")


def fsync_file(path: Path) -> None:
    """Flush `path`'s contents to disk (for files a library wrote and closed itself)."""
    with open(path, "rb+") as handle:
        os.fsync(handle.fileno())


@contextmanager
def atomic_path(final: Path, *, suffix: str = "", fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write `final`'s contents to; on success it is fsynced and
    renamed onto `final` (replacing it), on any error it is removed and `final` is untouched.
    The parent folder is created."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(final, suffix)
    try:
        yield tmp
        if fsync:
            fsync_file(tmp)
        os.replace(tmp, final)
    finally:
        with suppress(FileNotFoundError):
            tmp.unlink()


def write_bytes(path: Path, data: bytes) -> None:
    """`path.write_bytes(data)`, atomically and durably."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: Path, text: str) -> None:
    """`path.write_text(text)` (UTF-8), atomically and durably."""
    write_bytes(path, text.encode("utf-8"))
