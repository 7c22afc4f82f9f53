"""Before a run does any work: can the inputs of a folder that mixes formats share one layout?

Every episode of a shards folder has one layout (state names, action width, cameras), and the
shard writer refuses an episode whose layout differs ("its layout differs from the shards'").
Inputs of one format nearly always agree; a folder mixing formats (robomimic HDF5 without
cameras beside ROS bags with two) often does not, and finding out at the first bag, after the
HDF5 files were read and grounded, wastes the work. So when the inputs' formats differ, each
input's episode shapes are read first (`Reader.shapes`: metadata and at most the first joints
and action messages, no frame decoded) and turned into the layouts the run would write, by the
run's own rule (`prepare.episode_layout`: `--state`, `--cameras`, the joint count, the object
observation, the action width). An input is a misfit when one of its layouts differs from the
shards' layout or, in a new folder, from the layout most inputs share, or when it cannot be
stored as the settings ask (a camera named by `--cameras` or the object observation of
`--state robot+objects` missing). A misfit is an unusable input: the run stops before it
starts, or `--skip-bad` leaves the misfits out.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from annotate.config import AnnotateConfig
from annotate.errors import AnnotateError
from annotate.prepare import episode_layout
from annotate.readers import get_reader
from annotate.readers.detect import detect
from contract.layout import Layout

__all__ = ["Misfit", "describe", "misfits"]

_WAYS_ON = "annotate it into another --out{eef}, or pass --skip-bad to leave it out"
_EEF = (", or the whole folder with --state eef (eef pose and gripper only, the cameras named "
        "by --cameras)")


@dataclass(frozen=True)
class Misfit:
    """An input whose layout cannot join the others', and the one-line reason."""

    path: str
    reason: str


def describe(layout: Layout) -> str:
    """A layout in words: "cameras [a, b], 7 joints, objects (10), action width 7"."""
    names = layout.state_names
    joints = sum(name.startswith("joint.") for name in names)
    objects = len(names) - 8 - joints  # after eef pose (7) and gripper (1), then the joints
    words = [f"cameras [{', '.join(layout.cameras) or 'none'}]",
             f"{joints} joints" if joints else "no joints"]
    if objects:
        words.append(f"objects ({objects})")
    words.append(f"action width {layout.action_dim}")
    return ", ".join(words)


def _layouts(path: str, fmt: str, config: AnnotateConfig) -> tuple[Layout, ...] | str:
    """The layouts of an input's episodes (in episode order), or why it cannot be stored."""
    layouts: dict[Layout, None] = {}
    for shape in get_reader(fmt).shapes(Path(path), config.read):
        try:
            layouts[episode_layout(shape, config)] = None
        except ValueError as err:
            return f"{path}: {err}"
    return tuple(layouts)


def _reason(path: str, layout: Layout, reference: Layout, against: str) -> str:
    # --state eef keeps the action width: it only helps where the widths agree.
    eef = _EEF if layout.action_dim == reference.action_dim else ""
    return (f"{path}: its layout ({describe(layout)}) differs from {against} "
            f"({describe(reference)}); " + _WAYS_ON.format(eef=eef))


def misfits(paths: list[str], config: AnnotateConfig, shards: Layout | None) -> list[Misfit]:
    """The inputs of `paths` whose layout does not fit (see the module docstring), in input
    order. An input that cannot be read this far is left to the run, whose reader names the
    damage."""
    formats: dict[str, str] = {}
    for path in paths:
        try:
            formats[path] = config.pipeline.format or detect(Path(path))
        except AnnotateError:
            continue  # unrecognisable: the run names it where it comes
    if len(set(formats.values())) < 2:
        return []
    found: dict[str, tuple[Layout, ...]] = {}
    unfit: dict[str, str] = {}
    for path, fmt in formats.items():
        try:
            layouts = _layouts(path, fmt, config)
        except AnnotateError:
            continue
        if isinstance(layouts, str):
            unfit[path] = layouts
        elif layouts:
            found[path] = layouts
    if found:
        if shards is not None:
            reference, against = shards, "the shards'"
        else:  # a tie goes to the first input's, the layout an unchecked run would take
            reference = Counter(layouts[0] for layouts in found.values()).most_common(1)[0][0]
            against = "most inputs'"
        for path, layouts in found.items():
            other = next((layout for layout in layouts if layout != reference), None)
            if other is not None:
                unfit[path] = _reason(path, other, reference, against)
    return [Misfit(path, unfit[path]) for path in formats if path in unfit]
