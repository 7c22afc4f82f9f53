"""Which format an input is: folder markers, magic bytes, then the suffix."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from annotate.errors import BadInputError

FORMATS = ("hdf5", "mcap", "rosbag1", "rosbag2", "lerobot")

MAGIC: dict[bytes, str] = {
    b"\x89HDF\r\n\x1a\n": "hdf5",
    b"\x89MCAP0\r\n": "mcap",
    b"#ROSBAG V2.0\n": "rosbag1",
}
SUFFIXES: dict[str, str] = {
    ".hdf5": "hdf5",
    ".h5": "hdf5",
    ".mcap": "mcap",
    ".bag": "rosbag1",
    ".db3": "rosbag2",
}
# Files a demo folder may hold besides demos (sidecars, indexes, notes): never inputs.
IGNORED_SUFFIXES = {".json", ".yaml", ".yml", ".md", ".txt", ".png", ".jpg", ".csv", ".log"}


def is_rosbag2(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def is_lerobot(path: Path) -> bool:
    return path.is_dir() and (path / "meta" / "info.json").is_file()


def detect(path: Path) -> str:
    """The format of `path`; raises `BadInputError` when nothing matches."""
    if not path.exists():
        raise BadInputError(str(path), "no such file or folder")
    if path.is_dir():
        if is_lerobot(path):
            return "lerobot"
        if is_rosbag2(path):
            return "rosbag2"
        raise BadInputError(str(path), "folder is neither a rosbag2 bag nor a LeRobot dataset")
    with open(path, "rb") as handle:
        head = handle.read(16)
    if not head:
        raise BadInputError(str(path), "empty file")
    for magic, fmt in MAGIC.items():
        if head.startswith(magic):
            return fmt
    if head.startswith(b"SQLite format 3\x00"):
        return "rosbag2"
    suffix = path.suffix.lower()
    if suffix in SUFFIXES:
        fmt = SUFFIXES[suffix]
        raise BadInputError(str(path), f"not a valid {fmt} file (wrong magic bytes)")
    raise BadInputError(str(path), "unrecognised file format")


def iter_inputs(root: Path) -> Iterator[Path]:
    """Inputs under `root` in sorted order: demo files, rosbag2 and LeRobot folders.

    A bag or dataset folder is one input (its files are not visited separately); sidecars,
    indexes and notes are skipped.
    """
    if not root.is_dir() or is_rosbag2(root) or is_lerobot(root):
        yield root
        return
    for child in sorted(root.iterdir()):
        if child.name.startswith("."):
            continue  # temporary and hidden files (an interrupted writer's .tmp)
        if child.is_dir():
            if is_rosbag2(child) or is_lerobot(child):
                yield child
            else:
                yield from iter_inputs(child)
        elif child.suffix.lower() not in IGNORED_SUFFIXES:
            yield child
