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

from sim.errors import SimError


def temp_path(final: Path) -> Path:
    """The sibling temp name: same folder (so os.replace is a rename), hidden, per process."""
    return final.with_name(f".{final.name}.tmp-{os.getpid()}")


def _remove(path: Path) -> None:
    # Best effort: a failure to clean up must not hide the error that made us clean up.
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with suppress(OSError):
            path.unlink(missing_ok=True)


def one_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


@contextmanager
def atomic_output(
    final: Path,
    *,
    directory: bool = False,
    library_errors: tuple[type[BaseException], ...] = (OSError,),
) -> Iterator[Path]:
    """Yield the path to write to; on success it becomes `final`, on any error it is removed.

    directory=True is for formats that are a folder (rosbag2): the yielded path does not exist
    yet and lies inside a temporary folder, so the bag's own files get `final`'s name; an
    existing `final` folder is refused rather than deleted. `library_errors` raised inside
    become a SimError naming `final`.
    """
    final = Path(final)
    if directory and final.exists():
        raise SimError(f"cannot write {final}: it exists already (not replacing a folder)")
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
        os.replace(target, final)
        if directory:
            tmp.rmdir()
    except SimError:
        _remove(tmp)
        raise
    except library_errors as err:
        _remove(tmp)
        raise SimError(f"cannot write {final}: {one_line(err)}") from err
    except BaseException:
        _remove(tmp)
        raise
