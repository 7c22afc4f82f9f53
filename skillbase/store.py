"""The skill base on disk: deterministic JSON, atomic writes, a file lock, locked sessions.

Readers (`load`) take no lock: every write goes to a temporary file in the same folder, is
fsynced and moved over the old file with `os.replace`, so a reader sees the old or the new
document, never half of one, and a crash mid-write leaves the old file as it was.

Writers serialise on `fcntl.flock` of a sidecar `<file>.lock` (never deleted: deleting a lock
file lets two processes lock two different inodes). flock is advisory and per host; on network
file systems it may not exclude processes on other machines.

Design choice for concurrent annotators: `open_session` holds the lock for the WHOLE run, from
reading the base to writing the new version. A run assigns skill ids segment by segment and writes
them into shards as it goes; those ids must stay valid after the commit, which an optimistic
merge at commit time cannot promise (another run may have taken the same ids for other skills).
Holding the lock makes the second annotator wait and then start from the first one's base, so
it reuses the first run's skills by name instead of duplicating them, and ids stay dense.
Phase 2 is sequential in demonstration order anyway, so little parallelism is lost.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from skillbase.errors import ConflictError, DamagedFileError, LockTimeoutError, SkillBaseError
from skillbase.match import DEFAULT_THRESHOLD, Embedder, Session
from skillbase.schema import SkillBase

Clock = Callable[[], str]

_POLL_S = 0.05
_held: set[tuple[str, int, int]] = set()  # (lock path, pid, thread) held by this process
_held_guard = threading.Lock()


def utc_now() -> str:
    """Now, ISO-8601 UTC to the second; `SOURCE_DATE_EPOCH` if set (byte-identical reruns)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None:
        moment = datetime.now(UTC)
    else:
        try:
            moment = datetime.fromtimestamp(int(epoch), UTC)
        except (ValueError, OverflowError, OSError) as err:
            raise SkillBaseError(f"SOURCE_DATE_EPOCH={epoch!r} is not a Unix time: {err}") from err
    return moment.strftime("%Y-%m-%dT%H:%M:%SZ")


def _ordered(obj: Any) -> Any:
    """Sort object keys; objects keyed by skill ids (all digits) sort numerically: 2 before 10."""
    if isinstance(obj, dict):
        keys = sorted(obj, key=lambda k: (0, int(k), "") if k.isdigit() else (1, 0, k))
        return {k: _ordered(obj[k]) for k in keys}
    if isinstance(obj, list):
        return [_ordered(x) for x in obj]
    return obj


def dumps(base: SkillBase) -> str:
    """The document as written: sorted keys, indent 2, UTF-8 text, newline at the end."""
    return json.dumps(_ordered(base.to_dict()), indent=2, ensure_ascii=False) + "\n"


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        raise SkillBaseError(f"duplicate key {next(k for k in keys if keys.count(k) > 1)!r}")
    return dict(pairs)


def loads(text: str, *, source: str = "<string>") -> SkillBase:
    """Parse a document; DamagedFileError "<source>: <reason>" when it is not a valid base."""
    if "\n<<<<<<< " in f"\n{text}":
        raise DamagedFileError(source, "unresolved merge conflict markers (<<<<<<<)")
    try:
        obj = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as err:
        raise DamagedFileError(source, f"not valid JSON ({err})") from err
    except SkillBaseError as err:
        raise DamagedFileError(source, err) from err
    try:
        return SkillBase.from_dict(obj)
    except SkillBaseError as err:
        raise DamagedFileError(source, err) from err


def load(path: str | Path) -> SkillBase:
    """The base in `path`; the empty base when the file does not exist."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return SkillBase.empty()
    except OSError as err:
        raise DamagedFileError(path, f"cannot read ({err.strerror or err})") from err
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise DamagedFileError(path, f"not UTF-8 text ({err.reason} at byte {err.start})") from err
    return loads(text, source=str(path))


def _write_atomic(path: Path, data: bytes) -> None:
    """Write `data` to `path` via a fsynced temp file and `os.replace`; no temp file survives."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            mode = path.stat().st_mode & 0o777  # keep the permissions others rely on
        except FileNotFoundError:
            mode = 0o644  # mkstemp's 0600 would lock other users of a shared base out
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise SkillBaseError(f"{path}: cannot write ({err.strerror or err})") from err
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fchmod(stream.fileno(), mode)
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise SkillBaseError(f"{path}: cannot write ({err.strerror or err})") from err
        raise
    with contextlib.suppress(OSError):  # make the rename itself durable (not on every platform)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def save(base: SkillBase, path: str | Path) -> None:
    """Write `base` to `path` atomically (no lock: use `open_session` for read-modify-write)."""
    _write_atomic(Path(path), dumps(base).encode("utf-8"))


def lock_path(path: str | Path) -> Path:
    """The sidecar lock file of the base at `path`: `<file>.lock`."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


@contextlib.contextmanager
def locked(path: str | Path, *, timeout: float | None = None, run: str = "") -> Iterator[None]:
    """Hold the exclusive lock of the base at `path` (creating its folder and lock file).

    timeout: seconds to wait, None to wait forever; LockTimeoutError names the holder. Locking
    the same base again from the same thread raises instead of deadlocking.
    """
    lock = lock_path(path)
    key = (os.path.realpath(lock), os.getpid(), threading.get_ident())
    with _held_guard:
        if key in _held:
            raise SkillBaseError(f"{path}: already locked by this thread (nested session?)")
        _held.add(key)
    try:
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as err:
            raise SkillBaseError(f"{lock}: cannot open the lock ({err.strerror or err})") from err
        try:
            _acquire(fd, lock, timeout)
            try:
                # Who holds it, for the other side's timeout message; the content is not the lock.
                since = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
                holder = f"pid {os.getpid()} on {socket.gethostname()} run {run!r} since {since}"
                os.ftruncate(fd, 0)
                os.pwrite(fd, holder.encode("utf-8"), 0)
                yield
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)
    finally:
        with _held_guard:
            _held.discard(key)


def _acquire(fd: int, lock: Path, timeout: float | None) -> None:
    if timeout is None:
        fcntl.flock(fd, fcntl.LOCK_EX)
        return
    deadline = time.monotonic() + timeout
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() >= deadline:
                holder = os.pread(fd, 512, 0).decode("utf-8", "replace").strip() or "unknown"
                raise LockTimeoutError(
                    f"{lock}: still locked after {timeout:g} s (held by {holder})"
                ) from None
            time.sleep(_POLL_S)


class LockedSession(Session):
    """A `Session` on the base at `path`, inside `open_session`'s lock; `commit` writes it."""

    def __init__(
        self,
        path: Path,
        base: SkillBase,
        *,
        run: str,
        clock: Clock,
        embedder: Embedder | None,
        threshold: float,
    ) -> None:
        super().__init__(base, embedder=embedder, threshold=threshold)
        self._path = path
        self._run = run
        self._clock = clock
        self._open = True

    @property
    def path(self) -> Path:
        return self._path

    def commit(self) -> SkillBase:
        """Write the pending changes as ONE new version and return it (the base when none).

        The file is re-read first: it can only differ if someone wrote it without the lock, and
        then nothing is written (ConflictError), because this run's ids might clash with theirs.
        """
        if not self._open:
            raise SkillBaseError(f"{self._path}: commit() after the session was closed")
        on_disk = load(self._path)
        if on_disk != self.base:
            raise ConflictError(
                f"{self._path}: changed by a writer that did not take the lock (version "
                f"{on_disk.version} on disk, {self.base.version} when this run read it); "
                "nothing was written"
            )
        new = self.build(run=self._run, updated=self._clock())
        if new is not self.base:
            _write_atomic(self._path, dumps(new).encode("utf-8"))
            self._reset(new)
        return new


@contextlib.contextmanager
def open_session(
    path: str | Path,
    *,
    run: str,
    embedder: Embedder | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    clock: Clock = utc_now,
    timeout: float | None = None,
) -> Iterator[LockedSession]:
    """Lock the base at `path`, read it, and yield a session on it until the block ends.

    Call `session.commit()` to write; leaving the block without it writes nothing (a dry run,
    or an exception). run: the run id recorded in the history; clock: the `updated` stamp.
    """
    if not run:
        raise SkillBaseError("a session needs a run id")
    path = Path(path)
    with locked(path, timeout=timeout, run=run):
        session = LockedSession(
            path, load(path), run=run, clock=clock, embedder=embedder, threshold=threshold
        )
        try:
            yield session
        finally:
            session._open = False


__all__ = [
    "Clock",
    "LockedSession",
    "dumps",
    "load",
    "loads",
    "lock_path",
    "locked",
    "open_session",
    "save",
    "utc_now",
]
