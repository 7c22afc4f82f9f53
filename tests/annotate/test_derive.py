"""Actions derived from the state, on a recorded MCAP whose action topic was left out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from annotate.config import AnnotateConfig, resolve_config
from annotate.derive import POSITION_SCALE_M, derive_actions
from annotate.errors import BadInputError
from annotate.pipeline import annotate
from annotate.readers.base import ReadOptions
from annotate.readers.ros.mcap import McapReader
from tests.annotate.readers.ros import fixtures as fx

ACTION = "/robot/action"


def test_derived_actions_follow_the_pose_in_the_osc_pose_convention() -> None:
    t = 6
    pos = np.zeros((t, 3))
    pos[:, 0] = np.arange(t) * 0.01  # 1 cm per frame along x: 0.2 of the 5 cm unit
    pos[5, 0] = 1.0  # a jump far past one unit: clipped
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (t, 1))
    half = np.radians(5.0) / 2  # frame 2 -> 3 turns 10 degrees about z
    quat[3:] = [0.0, 0.0, np.sin(half * 2), np.cos(half * 2)]
    opening = np.array([1.0, 1.0, 0.4, 0.3, 0.3, 0.9])
    actions = derive_actions(pos, quat, opening)
    assert actions.shape == (t, 7) and actions.dtype == np.float32
    np.testing.assert_allclose(actions[:4, 0], 0.01 / POSITION_SCALE_M, atol=1e-6)
    assert actions[4, 0] == 1.0 and actions[5, 0] == 1.0  # clipped; the last repeats
    np.testing.assert_allclose(actions[2, 5], np.radians(10.0) / 0.5, atol=1e-5)
    assert actions[[0, 1, 3], 5].tolist() == [0.0, 0.0, 0.0]
    # Closed from the frame whose action starts the closing (the last one still open), as
    # Phase 1 places a gripper boundary; open again from the last closed frame.
    assert actions[:, 6].tolist() == [-1, 1, 1, 1, -1, -1]
    assert (derive_actions(pos, quat, np.full(t, 0.9))[:, 6] == -1).all()  # never closes


@pytest.fixture(scope="module")
def no_action(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The recorder's lift demo as MCAP, every /robot/action message left out."""
    folder = tmp_path_factory.mktemp("no-action") / "demos"
    return fx.write_mcap(fx.drop(fx.stream(), ACTION), folder / "lift_000.mcap")


def test_a_recording_without_actions_names_the_option(no_action: Path) -> None:
    with pytest.raises(BadInputError) as info:
        list(McapReader().episodes(no_action, ReadOptions()))
    message = str(info.value)
    assert "missing required roles: action" in message and "--derive-actions" in message
    assert "--topic-map" not in message  # no topic map can name what was never recorded


def test_derive_actions_reads_it_and_the_manifest_says_so(no_action: Path,
                                                           tmp_path: Path) -> None:
    (demo,) = McapReader().episodes(no_action, ReadOptions(derive_actions=True))
    recorded = fx.recorded_episode()
    steps = fx.camera_steps(recorded)
    assert demo.action_source == "derived" and demo.actions.shape == (len(steps), 7)
    # The recorded commands and the motion they caused point the same way (x, y, z).
    commanded = recorded.actions[steps, :3]
    moving = np.linalg.norm(commanded, axis=1) > 0.2
    cosine = np.sum(demo.actions[moving, :3] * commanded[moving], axis=1) / (
        np.linalg.norm(demo.actions[moving, :3], axis=1) * np.linalg.norm(commanded[moving], axis=1)
    )
    assert np.median(cosine) > 0.8
    # ... and the gripper command agrees with the recorded one on most frames.
    agree = np.mean(np.sign(demo.actions[:, 6]) == np.sign(recorded.actions[steps, 6]))
    assert agree > 0.8

    config = resolve_config(None, {"read": {"derive_actions": True}})
    assert isinstance(config, AnnotateConfig)
    annotate(no_action.parent, tmp_path / "shards", config, progress=False)
    manifest = json.loads((tmp_path / "shards" / "manifest.json").read_text())
    (episode,) = manifest["episodes"]
    assert episode["action"] == "derived"
    assert manifest["runs"][0]["config"]["read"]["derive_actions"] is True
