"""`--preview DIR`: one PNG per episode showing how it was cut and named.

Top: key frames (the first frame of every segment) in a strip. Middle: the segments as coloured
bands labelled with their skill. Bottom: gripper opening and end-effector speed over time, with
each boundary marked by its rule (solid = gripper, dashed = motion).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")  # files only; never a window

import matplotlib.pyplot as plt
import numpy as np

from annotate.errors import AnnotateError
from annotate.prepare import PreparedEpisode
from contract import atomic

MAX_KEY_FRAMES = 8


def _decode(jpeg: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:  # the frames are this run's own JPEGs: only a bug gets here
        raise AnnotateError("preview: a key frame is not a decodable JPEG")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def write_preview(
    episode: PreparedEpisode, skills: Sequence[tuple[int, str]], folder: Path
) -> Path:
    """Write `<folder>/<task>_<episode_id>.png` atomically and return its path."""
    folder.mkdir(parents=True, exist_ok=True)
    t = episode.timestamps
    starts = [start for start, _, _ in episode.segments][:MAX_KEY_FRAMES]
    camera = sorted(episode.images)[0] if episode.images else None
    rows = 3 if camera else 2
    fig, axes = plt.subplots(
        rows, 1, figsize=(10, 2.2 * rows), gridspec_kw={"height_ratios": [2, 1, 2][-rows:]}
    )
    axes = list(np.atleast_1d(axes))
    if camera:
        strip = np.concatenate([_decode(episode.images[camera][i]) for i in starts], axis=1)
        axes[0].imshow(strip)
        axes[0].set_axis_off()
        axes[0].set_title(f"{episode.task}: {episode.instruction}  ({camera}, segment starts)")
    bands, signals = axes[-2], axes[-1]
    colours = plt.get_cmap("tab20")
    for (start, end, _), (skill_id, name) in zip(episode.segments, skills, strict=True):
        left, right = t[start], t[min(end, len(t) - 1)]
        bands.axvspan(left, right, color=colours(skill_id % 20), alpha=0.8)
        bands.text((left + right) / 2, 0.5, f"{skill_id}: {name}", ha="center", va="center",
                   rotation=90 if right - left < 0.1 * (t[-1] - t[0] + 1e-9) else 0, fontsize=7)
    bands.set_yticks([])
    bands.set_xlim(t[0], t[-1])
    bands.set_ylabel("skills")
    signals.plot(t, episode.gripper, label="gripper opening")
    signals.plot(t, episode.speed / max(float(episode.speed.max()), 1e-9), label="speed (norm.)")
    for start, _, boundary in episode.segments[1:]:
        style = "-" if boundary == "gripper" else "--"
        signals.axvline(t[start], color="k", linestyle=style, linewidth=0.8)
    signals.set_xlim(t[0], t[-1])
    signals.set_xlabel("time (s)   boundaries: solid = gripper (Rule 1), dashed = motion (Rule 2)")
    signals.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    path = folder / f"{episode.task}_{episode.episode_id}.png"
    try:
        with atomic.atomic_path(path, suffix=".png") as tmp:  # savefig picks the format by it
            fig.savefig(tmp, dpi=80)
    finally:
        plt.close(fig)
    return path
