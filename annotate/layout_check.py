"""Before a run does any work: can the inputs of a folder that mixes formats share one layout?

Every episode of a shards folder has one layout (state names, action width, cameras). Inputs of
one format nearly always agree; a folder mixing formats (robomimic HDF5 without cameras beside
ROS bags with two) does not, and finding out at the first bag, after the HDF5 files were read
and grounded, wastes the work. So when the inputs' formats differ, each input is inspected
first (its streams and their roles, no frame decoded) and its layout signature (the cameras the
run would store, whether it has joints) compared with the shards' layout, or, in a new folder,
with the signature most inputs share. A misfit is an unusable input: the run stops before it
starts, or `--skip-bad` leaves the misfits out. With `--state eef` the layout does not depend
on the input (no joints, only the cameras named), so nothing needs checking.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from annotate.config import AnnotateConfig
from annotate.errors import AnnotateError
from annotate.readers import get_reader
from annotate.readers.base import Inspection
from annotate.readers.detect import detect
from annotate.shards import Layout

__all__ = ["Misfit", "Signature", "misfits"]


@dataclass(frozen=True)
class Signature:
    """The part of a layout that `inspect` can tell: the cameras stored, joints or none."""

    cameras: tuple[str, ...]
    joints: bool

    def describe(self) -> str:
        cameras = ", ".join(self.cameras) or "none"
        return f"cameras [{cameras}], {'joints' if self.joints else 'no joints'}"

    @classmethod
    def of_layout(cls, layout: Layout) -> Signature:
        joints = any(name.startswith("joint.") for name in layout.state_names)
        return cls(tuple(layout.cameras), joints)


@dataclass(frozen=True)
class Misfit:
    """An input whose layout cannot join the others', and the one-line reason."""

    path: str
    reason: str


def _signature(report: Inspection, config: AnnotateConfig) -> Signature:
    roles = {r for s in report.streams if s.role for r in s.role.split("+")}
    found = tuple(sorted(r.split(":", 1)[1] for r in roles if r.startswith("camera:")))
    cameras = found if config.pipeline.cameras is None else tuple(config.pipeline.cameras)
    return Signature(cameras, "joints" in roles)


def misfits(paths: list[str], config: AnnotateConfig, shards: Layout | None) -> list[Misfit]:
    """The inputs of `paths` whose layout differs (see the module docstring), in input order.

    An input that cannot be inspected is left to the run, whose reader names the damage.
    """
    if config.pipeline.state == "eef":
        return []
    formats: dict[str, str] = {}
    for path in paths:
        try:
            formats[path] = config.pipeline.format or detect(Path(path))
        except AnnotateError:
            continue  # unrecognisable: the run names it where it comes
    if len(set(formats.values())) < 2:
        return []
    signatures: dict[str, Signature] = {}
    for path, fmt in formats.items():
        try:
            report = get_reader(fmt).inspect(Path(path), config.read)
        except AnnotateError:
            continue
        if not report.missing:  # an input without its roles fails on its own
            signatures[path] = _signature(report, config)
    if not signatures:
        return []
    if shards is not None:
        reference, against = Signature.of_layout(shards), "the shards'"
    else:
        reference = Counter(signatures.values()).most_common(1)[0][0]
        against = "most inputs'"
    return [
        Misfit(
            path,
            f"{path}: its layout ({signature.describe()}) differs from {against} "
            f"({reference.describe()}); annotate it into another --out, or the whole folder "
            f"with --state eef (eef pose and gripper only, the cameras named by --cameras), or "
            f"pass --skip-bad to leave it out",
        )
        for path, signature in signatures.items()
        if signature != reference
    ]
