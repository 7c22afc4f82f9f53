"""Small shards folders for the export tests, written with the annotator's own writers.

Episodes are synthetic but every file is the real one: parts by `contract.writer.write_part`,
the manifest by `contract.manifest.save_manifest`, the skill base by a `skillbase` session.
Frames are smooth moving patterns (what a video codec meets in camera images), JPEG-encoded
as the annotator stores them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from contract.layout import Layout, state_names
from contract.manifest import EpisodeRecord, Manifest, PartRecord, SkillBaseRecord, save_manifest
from contract.schema import part_path, schema
from contract.writer import EpisodeRows, write_part
from skillbase import open_session

FPS = 20
CAMERAS = ("agentview", "eye_in_hand")
TASKS = {"lift": "pick up the red cube", "stack": "stack the red cube on the green cube"}
# (skill name, boundary) per segment of each task's episodes
PLANS = {
    "lift": [("reach red cube", "start"), ("grasp red cube", "gripper"),
             ("lift red cube", "motion")],
    "stack": [("reach red cube", "start"), ("grasp red cube", "gripper"),
              ("carry red cube to green cube", "motion"), ("release red cube", "gripper")],
}


@dataclass(frozen=True)
class Shards:
    root: Path
    episodes: list[EpisodeRows]
    frames: dict[str, list[np.ndarray]]  # episode id -> per camera, decoded JPEG (T, H, W, 3)


def frames(length: int, size: int, seed: int) -> np.ndarray:
    """uint8 (T, size, size, 3): colour gradients that drift, plus a moving square."""
    y, x = np.mgrid[0:size, 0:size] / size
    out = np.empty((length, size, size, 3), dtype=np.uint8)
    for t in range(length):
        phase = 0.15 * t + seed
        image = np.stack([0.5 + 0.4 * np.sin(6 * x + phase), 0.3 + 0.6 * y,
                          0.5 + 0.4 * np.cos(5 * (x + y) - phase)], axis=-1)
        c = int((t * 2 + seed * 5) % (size - 8))
        image[c : c + 8, size // 3 : size // 3 + 8] = (0.9, 0.1, 0.1)
        out[t] = np.clip(image * 255, 0, 255).astype(np.uint8)
    return out


def robot_state(rng: np.random.Generator, length: int) -> np.ndarray:
    """float32 (T, 15) in the canonical layout: position, unit quaternion, opening, 7 joints."""
    quat = rng.normal(size=(length, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return np.concatenate([rng.normal(size=(length, 3)), quat, rng.uniform(0, 1, (length, 1)),
                           rng.normal(size=(length, 7))], axis=1).astype(np.float32)


def jpeg(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return data.tobytes()


def decode(data: bytes) -> np.ndarray:
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR),
                        cv2.COLOR_BGR2RGB)


def write_shards(root: Path, per_task: int = 2, size: int = 32, lengths: tuple[int, ...] = (31, 44),
                 jitter: float = 0.0) -> Shards:
    """A shards folder with `per_task` episodes of each task; jitter (s) moves timestamps."""
    rng = np.random.default_rng(0)
    layout = Layout(state_names=state_names(7), action_dim=7, cameras=CAMERAS)
    target = schema(layout)
    manifest = Manifest(layout=layout)
    episodes: list[EpisodeRows] = []
    decoded: dict[str, list[np.ndarray]] = {}
    with open_session(root / "skillbase.json", run="fixture") as session:
        for task, instruction in TASKS.items():
            task_index = manifest.task_index(task)
            part = part_path(root, task, 0)
            rows: list[EpisodeRows] = []
            for k in range(per_task):
                length = lengths[(k + task_index) % len(lengths)]
                index = len(episodes)
                episode_id = f"{task}-{k:03d}"
                plan = PLANS[task]
                cuts = np.linspace(0, length, len(plan) + 1).round().astype(int)
                skills = [
                    (session.match_or_add(name, task=task, episode=episode_id).skill.id, name)
                    for name, _ in plan
                ]
                images = {c: frames(length, size, seed=index * 2 + i)
                          for i, c in enumerate(CAMERAS)}
                jpegs = {c: [jpeg(f) for f in images[c]] for c in CAMERAS}
                times = np.arange(length) / FPS + rng.uniform(-jitter, jitter, length)
                times[0] = 0.0
                episode = EpisodeRows(
                    episode_id=episode_id, episode_index=index, task=task, task_index=task_index,
                    instruction=instruction, timestamps=times,
                    state=robot_state(rng, length),
                    action=rng.uniform(-1, 1, size=(length, 7)).astype(np.float32),
                    images=jpegs,
                    segments=[(int(a), int(b), boundary) for a, b, (_, boundary)
                              in zip(cuts[:-1], cuts[1:], plan, strict=True)],
                    skills=skills,
                )
                decoded[episode_id] = [np.stack([decode(j) for j in jpegs[c]]) for c in CAMERAS]
                start = sum(r.timestamps.shape[0] for r in rows)
                manifest.episodes.append(EpisodeRecord(
                    episode_id=episode_id, episode_index=index, task=task,
                    frames=length, file=str(part.relative_to(root)),
                    rows=(start, start + length), skills=tuple(s for s, _ in skills),
                ))
                rows.append(episode)
                episodes.append(episode)
            count = write_part(part, rows, target)
            manifest.parts[str(part.relative_to(root))] = PartRecord(rows=count)
        base = session.commit()
    manifest.skillbase = SkillBaseRecord(version=base.version)
    save_manifest(manifest, root)
    return Shards(root=root, episodes=episodes, frames=decoded)
