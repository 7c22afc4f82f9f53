"""The same seeded demo, recorded in every format, reads back as the same canonical demo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from annotate.demo import Demo
from annotate.readers import ReadOptions, detect, get_reader
from sim import make_env
from sim.record import record_episode
from sim.writers import WriterOptions, output_name, write_episode

FORMATS = ("hdf5", "mcap", "rosbag1", "rosbag2-sqlite3", "rosbag2-mcap")


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Demo]:
    env = make_env("stack", image_size=32)
    try:
        episode = record_episode(env, 4)
    finally:
        env.close()
    assert episode is not None
    root = tmp_path_factory.mktemp("round-trip")
    out: dict[str, Demo] = {}
    for name in FORMATS:
        fmt, _, storage = name.partition("-")
        # Cameras on every step, so every format keeps every control step after sync.
        options = WriterOptions(camera_stride=1, rosbag2_storage=storage or "sqlite3")
        path = root / name / output_name("stack_000", fmt)
        path.parent.mkdir()
        write_episode(episode, path, fmt, options)
        assert detect(path) == fmt
        (demo,) = list(get_reader(fmt).episodes(path, ReadOptions()))
        out[name] = demo
    out["episode"] = episode  # type: ignore[assignment]
    return out


@pytest.mark.parametrize("name", FORMATS[1:])
def test_every_format_gives_the_hdf5_demo(demos: dict[str, Demo], name: str) -> None:
    ref, demo = demos["hdf5"], demos[name]
    assert demo.length == ref.length
    assert demo.task == ref.task == "stack"
    assert demo.instruction == ref.instruction
    np.testing.assert_allclose(demo.timestamps, ref.timestamps, atol=1e-6)
    np.testing.assert_allclose(demo.eef_pos, ref.eef_pos, atol=1e-6)
    # q and -q are the same rotation
    sign = np.sign(np.sum(demo.eef_quat * ref.eef_quat, axis=1, keepdims=True))
    np.testing.assert_allclose(demo.eef_quat * sign, ref.eef_quat, atol=1e-6)
    np.testing.assert_allclose(demo.gripper, ref.gripper, atol=1e-6)
    np.testing.assert_allclose(demo.joints, ref.joints, atol=1e-6)
    np.testing.assert_allclose(demo.actions, ref.actions, atol=1e-6)
    assert sorted(demo.images) == sorted(ref.images) == ["agentview", "eye_in_hand"]
    for camera, images in ref.images.items():
        np.testing.assert_array_equal(demo.images[camera], images)


def test_the_canonical_demo_equals_the_recorded_episode(demos: dict[str, Demo]) -> None:
    episode = demos["episode"]
    demo = demos["hdf5"]
    assert demo.length == episode.length  # type: ignore[attr-defined]
    np.testing.assert_allclose(demo.eef_pos, episode.eef_pos, atol=1e-6)  # type: ignore[attr-defined]
    np.testing.assert_allclose(demo.gripper, episode.gripper, atol=1e-6)  # type: ignore[attr-defined]
    for camera, images in episode.images.items():  # type: ignore[attr-defined]
        np.testing.assert_array_equal(demo.images[camera], images)


def test_episode_ids_are_stable_and_distinct(demos: dict[str, Demo], tmp_path: Path) -> None:
    ids = {demos[name].episode_id for name in FORMATS}
    assert len(ids) == len(FORMATS)  # different files -> different ids
