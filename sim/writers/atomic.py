"""`atomic_output`: write under a temporary name, then move into place only when complete.

An interrupted or failed write must never leave a half-written demo under the final name,
where a reader would mistake it for a finished one.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from contract.atomic import temp_path
from sim.errors import SimError


def _remove(path: Path) -> None:
    # Best effort: a failure to clean up must not hide the error that made us clean up.
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with suppress(OSError):
            path.unlink(missing_ok=True)


def _check_replaceable_folder(final: Path, marker: str) -> None:
    if not final.exists() and not final.is_symlink():
        return
    if final.is_symlink() or not final.is_dir():
        raise SimError(f"cannot write {final}: it exists and is not a folder")
    if any(final.iterdir()) and not (final / marker).is_file():
        raise SimError(
            f"cannot write {final}: it is a non-empty folder without {marker}; not replacing it"
        )


def _replace_folder(new: Path, final: Path, parking: Path) -> None:
    """Move `new` to `final`, first parking an existing `final` beside it (same filesystem).

    A folder cannot be os.replace()d onto a non-empty one, so there is a moment with no
    `final` at all; a reader then sees a missing demo, never a mix of old and new files.
    """
    if final.exists():
        os.replace(final, parking)
        try:
            os.replace(new, final)
        except BaseException:
            os.replace(parking, final)
            raise
    else:
        os.replace(new, final)


def one_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


@contextmanager
def atomic_output(
    final: Path,
    *,
    folder_marker: str | None = None,
    library_errors: tuple[type[BaseException], ...] = (OSError,),
) -> Iterator[Path]:
    """Yield the path to write to; on success it becomes `final`, on any error it is removed.

    An existing file `final` is replaced, like os.replace does. `folder_marker` is for formats
    that are a folder (rosbag2): the file every such folder contains (metadata.yaml). The
    yielded path then does not exist yet and lies inside a temporary folder, so the format's
    own files get `final`'s name; an existing `final` folder is replaced only if it is empty
    or has the marker, so a mistyped path cannot delete an unrelated folder.
    `library_errors` raised inside become a SimError naming `final`.
    """
    final = Path(final)
    directory = folder_marker is not None
    if folder_marker is not None:
        _check_replaceable_folder(final, folder_marker)
    tmp = temp_path(final)
    try:
        # A leftover from a crashed process that had our pid; it was never complete.
        _remove(tmp)
        if directory:
            tmp.mkdir()
            target = tmp / final.name
        else:
            target = tmp
        yield target
        if directory:
            _replace_folder(target, final, tmp / ".replaced")
            _remove(tmp)
        else:
            os.replace(target, final)
    except SimError:
        _remove(tmp)
        raise
    except library_errors as err:
        _remove(tmp)
        raise SimError(f"cannot write {final}: {one_line(err)}") from err
    except BaseException:
        _remove(tmp)
        raise
