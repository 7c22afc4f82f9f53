"""The HDF5 reader on real files: the project's recorder (LIBERO layout), a robomimic-layout file
written here with h5py, the robosuite human demos in tests/data, and damaged copies of them.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest

from annotate.demo import Demo, file_sha256
from annotate.errors import BadInputError
from annotate.readers.base import Inspection, ReadOptions
from annotate.readers.hdf5.meta import NO_INSTRUCTION, libero_language
from annotate.readers.hdf5.reader import Hdf5Reader
from annotate.rotation import axis_angle_to_quat, quat_to_axis_angle
from sim import make_env
from sim.episode import RecordedEpisode
from sim.record import record_episode
from sim.writers import WriterOptions, write_episode

READER = Hdf5Reader()
OPTIONS = ReadOptions()
REAL = Path(__file__).resolve().parents[3] / "data" / "robosuite-human"
RS101 = REAL / "rs101_panda_lift.hdf5"  # 1 demo, timestamps from 0.052 s
RS141 = REAL / "rs141_panda_lift.hdf5"  # 3 demos, timestamps from 0 s

Edit = Callable[[h5py.File], None]


def read_all(path: Path, options: ReadOptions = OPTIONS) -> list[Demo]:
    return list(READER.episodes(path, options))


def assert_bad(path: Path, episode: str | None = None, options: ReadOptions = OPTIONS) -> str:
    """Reading `path` to the end raises a one-line BadInputError naming the file (and demo)."""
    with pytest.raises(BadInputError) as caught:
        for _ in READER.episodes(path, options):
            pass
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{path}"), message
    if episode is not None:
        assert message.startswith(f"{path} episode {episode}: "), message
    return message


def edited(source: Path, target: Path, edit: Edit) -> Path:
    """A copy of `source` at `target` changed in place by `edit` (an open h5py file)."""
    shutil.copyfile(source, target)
    with h5py.File(target, "r+") as file:
        edit(file)
    return target


def replace_dataset(file: h5py.File, name: str, data: np.ndarray) -> None:
    del file[name]
    file.create_dataset(name, data=data)


# --- the project's recorder: LIBERO layout ---------------------------------------------------


@pytest.fixture(scope="module")
def episode() -> Iterator[RecordedEpisode]:
    env = make_env("lift", image_size=32)
    try:
        recorded = record_episode(env, 0)
    finally:
        env.close()
    assert recorded is not None, "the Lift expert failed on the test seed"
    yield recorded


@pytest.fixture(scope="module")
def recorded(episode: RecordedEpisode, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("recorded") / "lift.hdf5"
    return write_episode(episode, path, "hdf5", WriterOptions())


def test_recorder_round_trip(episode: RecordedEpisode, recorded: Path) -> None:
    """Every canonical field equals the recorded episode's, images top row first."""
    [demo] = read_all(recorded)
    assert (demo.task, demo.instruction) == (episode.task, episode.instruction)
    assert demo.length == episode.length
    np.testing.assert_allclose(demo.timestamps, episode.timestamps, atol=1e-12)
    np.testing.assert_allclose(demo.eef_pos, episode.eef_pos, atol=1e-6, rtol=0)
    # A quaternion and its negation are the same rotation.
    sign = np.sign(np.sum(demo.eef_quat * episode.eef_quat, axis=1, keepdims=True))
    np.testing.assert_allclose(demo.eef_quat * sign, episode.eef_quat, atol=1e-6, rtol=0)
    np.testing.assert_allclose(demo.gripper, episode.gripper, atol=1e-6, rtol=0)
    np.testing.assert_array_equal(demo.actions, episode.actions.astype(np.float32))
    assert demo.joints is not None and demo.joints.shape == (episode.length, 7)
    np.testing.assert_allclose(demo.joints, episode.joints, atol=1e-6, rtol=0)
    assert demo.images.keys() == episode.images.keys() == {"agentview", "eye_in_hand"}
    for camera, frames in episode.images.items():
        np.testing.assert_array_equal(demo.images[camera], frames)
    for array in (demo.eef_pos, demo.eef_quat, demo.gripper, demo.joints, demo.actions):
        assert array.dtype == np.float32
    source = demo.source
    assert (source.path, source.format, source.key) == (str(recorded), "hdf5", "demo_0")
    assert source.sha256 == file_sha256(recorded)
    assert demo.episode_id == read_all(recorded)[0].episode_id  # stable across reads
    assert demo.sync.kept == demo.length and demo.sync.warnings == ()


def test_recorder_inspect(episode: RecordedEpisode, recorded: Path) -> None:
    """One stream per dataset and role, frame counts, the control rate and the notes."""
    inspection = READER.inspect(recorded, OPTIONS)
    assert (inspection.format, inspection.episodes, inspection.missing) == ("hdf5", 1, ())
    streams = {(s.topic, s.role): s for s in inspection.streams}
    t = episode.length
    expected = {
        ("obs/ee_pos", "eef_pos"): "float64[T,3]",
        ("obs/ee_ori", "eef_quat"): "float64[T,3]",
        ("obs/gripper_states", "gripper"): "float64[T,2]",
        ("obs/joint_states", "joints"): "float64[T,7]",
        ("actions", "action"): "float64[T,7]",
        ("obs/agentview_rgb", "camera:agentview"): "uint8[T,32,32,3]",
        ("obs/eye_in_hand_rgb", "camera:eye_in_hand"): "uint8[T,32,32,3]",
        ("obs/ee_states", None): "float64[T,6]",
    }
    for key, type_ in expected.items():
        assert streams[key].type == type_ and streams[key].count == t
    assert all(s.rate_hz == episode.control_freq for s in inspection.streams)
    assert "images flipped from OpenGL convention (stored bottom row first)" in inspection.notes
    assert "no language instruction" not in inspection.notes


def test_libero_fallbacks_and_conventions(
    episode: RecordedEpisode, recorded: Path, tmp_path: Path
) -> None:
    """ee_states stands in for ee_pos/ee_ori; the image convention attrs decide the flip."""

    def states_only(file: h5py.File) -> None:
        del file["data/demo_0/obs/ee_pos"], file["data/demo_0/obs/ee_ori"]

    [demo] = read_all(edited(recorded, tmp_path / "states.hdf5", states_only))
    np.testing.assert_allclose(demo.eef_pos, episode.eef_pos, atol=1e-6, rtol=0)
    np.testing.assert_allclose(np.abs(np.sum(demo.eef_quat * episode.eef_quat, 1)), 1, atol=1e-6)

    def opencv(file: h5py.File) -> None:
        file["data"].attrs["macros_image_convention"] = "opencv"
        for camera in ("agentview_rgb", "eye_in_hand_rgb"):
            del file[f"data/demo_0/obs/{camera}"].attrs["image_convention"]

    [demo] = read_all(edited(recorded, tmp_path / "opencv.hdf5", opencv))
    np.testing.assert_array_equal(demo.images["agentview"], episode.images["agentview"][:, ::-1])

    def unlabelled(file: h5py.File) -> None:
        opencv(file)
        del file["data"].attrs["macros_image_convention"]  # LIBERO's default: opengl

    [demo] = read_all(edited(recorded, tmp_path / "unlabelled.hdf5", unlabelled))
    np.testing.assert_array_equal(demo.images["agentview"], episode.images["agentview"])


def test_libero_instruction_from_the_bddl_file_name(recorded: Path, tmp_path: Path) -> None:
    """LIBERO's benchmark language is the bddl file name's; problem_info may hold an older one."""

    def official(file: h5py.File) -> None:
        attrs = file["data"].attrs
        del attrs["sce_task"]
        attrs["problem_info"] = json.dumps(
            {"language_instruction": "open the middle layer of the drawer"}
        )
        attrs["bddl_file_name"] = (
            "libero/bddl_files/libero_goal/open_the_middle_drawer_of_the_cabinet.bddl"
        )

    [demo] = read_all(edited(recorded, tmp_path / "official.hdf5", official))
    assert demo.instruction == "open the middle drawer of the cabinet"
    assert demo.task == "open-the-middle-drawer-of-the-cabinet"
    assert libero_language(
        "KITCHEN_SCENE10_put_the_butter_at_the_back_in_the_top_drawer_of_the_cabinet.bddl"
    ) == "put the butter at the back in the top drawer of the cabinet"


def test_our_task_id_is_kept_verbatim(recorded: Path, tmp_path: Path) -> None:
    """The recorder's `sce_task` names the environment the evaluator builds, dots included;
    anything else in that attribute is slugified like an instruction."""

    def libero_id(file: h5py.File) -> None:
        file["data"].attrs["sce_task"] = "libero-goal.turn-on-the-stove"

    def free_text(file: h5py.File) -> None:
        file["data"].attrs["sce_task"] = "Turn On the Stove"

    [demo] = read_all(edited(recorded, tmp_path / "id.hdf5", libero_id))
    assert demo.task == "libero-goal.turn-on-the-stove"
    [demo] = read_all(edited(recorded, tmp_path / "text.hdf5", free_text))
    assert demo.task == "turn-on-the-stove"


def test_axis_angle_round_trip() -> None:
    """LIBERO's ee_ori (robosuite's quat2axisangle, angle in [0, 2π]) converts back with sign."""
    rng = np.random.default_rng(0)
    quats = rng.normal(size=(200, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    quats = np.concatenate([quats, [[0, 0, 0, 1.0], [0, 0, 0, -1.0], [1.0, 0, 0, 0]]])
    back = axis_angle_to_quat(quat_to_axis_angle(quats))
    np.testing.assert_allclose(back[:-2], quats[:-2], atol=1e-9)
    np.testing.assert_allclose(back[-2:], [[0, 0, 0, 1.0], [1.0, 0, 0, 0]], atol=1e-9)


# --- robomimic layout ------------------------------------------------------------------------

ROBOMIMIC_DEMOS = {"demo_0": 12, "demo_1": 9, "demo_2": 7, "demo_10": 5}


def write_robomimic(
    path: Path,
    *,
    robots: str = "Panda",
    gaps: dict[str, tuple[float, float]] | None = None,
    extra_env_kwargs: dict[str, object] | None = None,
    data_attrs: dict[str, str] | None = None,
) -> dict[str, dict[str, np.ndarray]]:
    """A file in robomimic's layout (its `dataset_states_to_obs` output); returns what it holds.

    gaps: demo -> (start, end) finger gap, linearly interpolated over the demo.
    """
    rng = np.random.default_rng(1)
    env_kwargs = {
        "robots": [robots],
        "control_freq": 20,
        "controller_configs": {"type": "OSC_POSE"},
    }
    env_args = {
        "env_name": "PickPlaceCan",
        "type": 1,
        "env_kwargs": env_kwargs | (extra_env_kwargs or {}),
    }
    written: dict[str, dict[str, np.ndarray]] = {}
    with h5py.File(path, "w") as file:
        data = file.create_group("data")
        data.attrs["env_args"] = json.dumps(env_args)
        data.attrs["total"] = sum(ROBOMIMIC_DEMOS.values())
        for name, value in (data_attrs or {}).items():
            data.attrs[name] = value
        # Written out of natural order, as h5py lists them: demo_0, demo_1, demo_10, demo_2.
        for key, t in ROBOMIMIC_DEMOS.items():
            quat = rng.normal(size=(t, 4))
            quat /= np.linalg.norm(quat, axis=1, keepdims=True)
            start, end = (gaps or {}).get(key, (0.08, 0.02))
            gap = np.linspace(start, end, t)
            obs = {
                "robot0_eef_pos": np.cumsum(rng.normal(0, 0.01, size=(t, 3)), axis=0),
                "robot0_eef_quat": quat,
                "robot0_gripper_qpos": np.stack([gap / 2, -gap / 2], axis=1),
                "robot0_joint_pos": rng.normal(size=(t, 7)),
                "agentview_image": rng.integers(0, 256, size=(t, 8, 6, 3), dtype=np.uint8),
                "robot0_eye_in_hand_image": rng.integers(0, 256, size=(t, 8, 6, 3), dtype=np.uint8),
                "agentview_depth": rng.random(size=(t, 8, 6, 1)).astype(np.float32),
                "object": rng.normal(size=(t, 14)),
            }
            demo = data.create_group(key)
            demo.attrs["num_samples"] = t
            demo.attrs["model_file"] = "<mujoco/>"
            actions = rng.uniform(-1, 1, size=(t, 7))
            demo.create_dataset("actions", data=actions)
            demo.create_dataset("states", data=rng.normal(size=(t, 45)))
            demo.create_dataset("rewards", data=np.zeros(t))
            demo.create_dataset("dones", data=np.eye(1, t, t - 1, dtype=np.int64)[0])
            for group in ("obs", "next_obs"):
                for name, value in obs.items():
                    demo.create_dataset(f"{group}/{name}", data=value)
            written[key] = {**obs, "actions": actions, "gap": gap}
        file.create_dataset("mask/train", data=np.array([b"demo_10", b"demo_0", b"demo_2"]))
        file.create_dataset("mask/valid", data=np.array([b"demo_1"]))
    return written


def test_robomimic_layout(tmp_path: Path) -> None:
    """Natural demo order, robomimic keys, flipped images, env_name task, no instruction."""
    path = tmp_path / "image.hdf5"
    written = write_robomimic(path)
    demos = read_all(path)
    assert [d.source.key for d in demos] == ["demo_0", "demo_1", "demo_2", "demo_10"]
    for demo in demos:
        stored = written[demo.source.key]
        assert (demo.task, demo.instruction) == ("pick-place-can", "")
        assert demo.sync.warnings == ("no language instruction",)
        np.testing.assert_allclose(demo.timestamps, np.arange(demo.length) / 20)
        np.testing.assert_allclose(demo.eef_pos, stored["robot0_eef_pos"], atol=1e-6)
        np.testing.assert_allclose(demo.eef_quat, stored["robot0_eef_quat"], atol=1e-6)
        np.testing.assert_allclose(demo.gripper, stored["gap"] / 0.08, atol=1e-6)  # Panda range
        np.testing.assert_allclose(demo.joints, stored["robot0_joint_pos"], atol=1e-6)
        np.testing.assert_array_equal(demo.actions, stored["actions"].astype(np.float32))
        assert demo.images.keys() == {"agentview", "robot0_eye_in_hand"}  # not the depth map
        np.testing.assert_array_equal(demo.images["agentview"], stored["agentview_image"][:, ::-1])
        # robomimic's object observation, unnamed in its files
        np.testing.assert_allclose(demo.objects, stored["object"], atol=1e-6)
        assert demo.object_names == tuple(f"object.{i}" for i in range(14))
    inspection = READER.inspect(path, OPTIONS)
    assert inspection.episodes == 4 and inspection.missing == ()
    assert "no language instruction" in inspection.notes
    streams = {(s.topic, s.role): s for s in inspection.streams}
    assert streams[("obs/robot0_eef_quat", "eef_quat")].count == sum(ROBOMIMIC_DEMOS.values())
    assert streams[("obs/agentview_depth", None)].type == "float32[T,8,6,1]"


def test_robomimic_filter_keys(tmp_path: Path) -> None:
    """mask/<key> selects demos (natural order); an unknown key lists the available ones."""
    path = tmp_path / "image.hdf5"
    write_robomimic(path)
    train = read_all(path, ReadOptions(filter_key="train"))
    assert [d.source.key for d in train] == ["demo_0", "demo_2", "demo_10"]
    assert [d.source.key for d in read_all(path, ReadOptions(filter_key="valid"))] == ["demo_1"]
    assert READER.inspect(path, ReadOptions(filter_key="train")).episodes == 3
    message = assert_bad(path, options=ReadOptions(filter_key="test"))
    assert "unknown filter key 'test'; available: train, valid" in message

    def phantom(file: h5py.File) -> None:
        replace_dataset(file, "mask/valid", np.array([b"demo_1", b"demo_99"]))

    message = assert_bad(
        edited(path, tmp_path / "phantom.hdf5", phantom), options=ReadOptions(filter_key="valid")
    )
    assert "demo_99" in message


def test_robomimic_instruction_and_opencv_images(tmp_path: Path) -> None:
    path = tmp_path / "lang.hdf5"
    written = write_robomimic(
        path,
        extra_env_kwargs={"env_lang": "put  the can in its bin"},
        data_attrs={"macros_image_convention": "opencv"},
    )
    demo = read_all(path)[0]
    assert demo.instruction == "put the can in its bin" and demo.sync.warnings == ()
    assert demo.task == "pick-place-can"
    np.testing.assert_array_equal(demo.images["agentview"], written["demo_0"]["agentview_image"])


def test_unknown_gripper_uses_the_file_wide_range(tmp_path: Path) -> None:
    """Without a known gripper the range is observed over every demo, whatever the filter."""
    path = tmp_path / "sawyer.hdf5"
    gaps = {
        "demo_0": (0.02, 0.03),
        "demo_1": (0.01, 0.03),
        "demo_2": (0.02, 0.05),
        "demo_10": (0.02, 0.02),
    }
    write_robomimic(path, robots="Sawyer", gaps=gaps)
    by_key = {d.source.key: d.gripper for d in read_all(path)}
    np.testing.assert_allclose(by_key["demo_0"][[0, -1]], [0.25, 0.5], atol=1e-6)
    np.testing.assert_allclose(by_key["demo_1"][0], 0.0, atol=1e-6)
    np.testing.assert_allclose(by_key["demo_2"][-1], 1.0, atol=1e-6)
    [valid] = read_all(path, ReadOptions(filter_key="valid"))
    np.testing.assert_array_equal(valid.gripper, by_key["demo_1"])


# --- real robosuite human demos --------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "frames"), [(RS101, [412]), (RS141, [482, 510, 392])], ids=["rs101", "rs141"]
)
def test_real_robosuite_human(path: Path, frames: list[int]) -> None:
    """Episode count, eef pose, a gripper that opens and closes, timestamps from 0 at 20 Hz."""
    demos = read_all(path)
    assert [d.source.key for d in demos] == [f"demo_{i + 1}" for i in range(len(frames))]
    assert [d.length for d in demos] == frames
    assert len({d.episode_id for d in demos}) == len(demos)
    for demo in demos:
        assert (demo.task, demo.instruction, demo.images, demo.joints) == ("lift", "", {}, None)
        assert demo.timestamps[0] == 0.0 and np.all(np.diff(demo.timestamps) > 0)
        np.testing.assert_allclose(np.diff(demo.timestamps), 0.05, atol=1e-6)
        assert demo.eef_pos.shape == (demo.length, 3) and np.ptp(demo.eef_pos[:, 2]) > 0.02
        np.testing.assert_allclose(np.linalg.norm(demo.eef_quat, axis=1), 1.0, atol=1e-5)
        assert demo.actions.shape == (demo.length, 7)
        gripper = demo.gripper
        assert gripper.min() >= 0.0 and gripper.max() <= 1.0
        opened = int(np.argmax(gripper > 0.95))
        assert gripper[opened] > 0.95, "the gripper never opens"
        assert gripper[opened:].min() < 0.6, "the gripper never closes after opening"


def test_real_inspect() -> None:
    inspection = READER.inspect(RS141, OPTIONS)
    assert (inspection.episodes, inspection.missing) == (3, ())
    assert {"no language instruction", "no camera images"} <= set(inspection.notes)
    roles = {s.role: s for s in inspection.streams if s.role}
    assert set(roles) == {"eef_pos", "eef_quat", "gripper", "action", "timestamps"}
    assert roles["gripper"].topic == "obs/robot0_gripper_qpos"
    assert roles["gripper"].count == 482 + 510 + 392
    assert roles["action"].rate_hz == pytest.approx(20.0, rel=1e-6)


# --- damaged inputs --------------------------------------------------------------------------


def test_truncated_recordings(recorded: Path, tmp_path: Path) -> None:
    """A file cut anywhere is a one-line BadInputError, for reading and inspecting alike."""
    blob = recorded.read_bytes()
    cuts = sorted({*np.linspace(0, len(blob) - 1, 20).astype(int).tolist(), 7, 8, 100, 511, 4096})
    assert len(cuts) >= 20
    plain = 0
    for cut in cuts:
        path = tmp_path / f"cut-{cut}.hdf5"
        path.write_bytes(blob[:cut])
        assert_bad(path)
        with pytest.raises(BadInputError) as caught:
            READER.inspect(path, OPTIONS)
        assert str(caught.value).startswith(str(path)) and "\n" not in str(caught.value)
        # HDF5's internal wording ("sblock->base_addr", "stored_eof") is translated.
        assert "stored_eof" not in str(caught.value)
        plain += f"{cut} of its {len(blob)} bytes are there" in str(caught.value)
    assert plain >= 15  # every cut past the superblock says how much of the file is there


@pytest.mark.parametrize(
    "content",
    [b"", b"\x00" * 4096, b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 16, b"not hdf5 at all\n"],
    ids=["empty", "zeros", "magic-then-garbage", "text"],
)
def test_not_hdf5(content: bytes, tmp_path: Path) -> None:
    path = tmp_path / "demo.hdf5"
    path.write_bytes(content)
    assert_bad(path)
    assert READER.probe(path) == content.startswith(b"\x89HDF\r\n\x1a\n")


def test_random_garbage(tmp_path: Path) -> None:
    path = tmp_path / "garbage.hdf5"
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 50_000, dtype=np.uint8).tobytes())
    assert "cannot open as HDF5" in assert_bad(path)


def _set_value(name: str, index: tuple[int, ...], value: float) -> Edit:
    def edit(file: h5py.File) -> None:
        file[name][index] = value

    return edit


def _delete(name: str) -> Edit:
    def edit(file: h5py.File) -> None:
        del file[name]

    return edit


def _swap_and_repeat_stamps(file: h5py.File) -> None:
    """demo_2: frames 10 and 11 swap stamps; frame 20 repeats frame 21's."""
    times = file["data/demo_2/timestamps"]
    times[10], times[11] = times[11], times[10]
    times[20] = times[21]


def _short_actions(file: h5py.File) -> None:
    replace_dataset(file, "data/demo_2/actions", file["data/demo_2/actions"][:-3])


def _zero_length(file: h5py.File) -> None:
    datasets = [*file["data/demo_2"].values(), *file["data/demo_2/obs"].values()]
    for dataset in datasets:
        if isinstance(dataset, h5py.Dataset):
            replace_dataset(file, dataset.name, np.zeros((0, *dataset.shape[1:])))


def _text_positions(file: h5py.File) -> None:
    replace_dataset(file, "data/demo_2/obs/robot0_eef_pos", np.array([b"x"] * 510))


def _demo_not_group(file: h5py.File) -> None:
    del file["data/demo_2"]
    file["data/demo_2"] = np.zeros(3)


def _scaled_quaternion(file: h5py.File) -> None:
    file["data/demo_2/obs/robot0_eef_quat"][5] = [0.0, 0.0, 0.0, 2.0]


DEMO_DAMAGE: dict[str, tuple[Edit, str]] = {
    "nan": (_set_value("data/demo_2/obs/robot0_eef_pos", (7, 1), np.nan), "NaN"),
    "inf-action": (_set_value("data/demo_2/actions", (3, 0), np.inf), "actions holds NaN or inf"),
    "nan-gripper": (_set_value("data/demo_2/obs/robot0_gripper_qpos", (0, 0), np.nan), "gripper"),
    "no-gripper": (_delete("data/demo_2/obs/robot0_gripper_qpos"), "missing gripper dataset"),
    "no-actions": (_delete("data/demo_2/actions"), "missing actions dataset"),
    "no-eef-pos": (_delete("data/demo_2/obs/robot0_eef_pos"), "missing end-effector position"),
    "no-eef-quat": (_delete("data/demo_2/obs/robot0_eef_quat"), "missing end-effector orientation"),
    "no-obs": (_delete("data/demo_2/obs"), "missing end-effector position"),
    "short-actions": (_short_actions, "actions has 507 rows but there are 510 timestamps"),
    "short-timestamps": (
        lambda f: replace_dataset(f, "data/demo_2/timestamps", np.arange(500) * 0.05),
        "500 timestamps",
    ),
    "nan-timestamp": (_set_value("data/demo_2/timestamps", (4,), np.nan), "not a finite"),
    "zero-length": (_zero_length, "zero-length demo"),
    "text-positions": (_text_positions, "cannot read demo"),
    "not-unit-quat": (_scaled_quaternion, "not unit length"),
    "demo-not-group": (_demo_not_group, "data/demo_2 is not a group"),
}


def test_out_of_order_and_repeated_stamps_are_repaired_with_warnings(tmp_path: Path) -> None:
    """Like the ROS readers: frames go in stamp order, a repeated stamp keeps its last frame,
    and the demo's sync warnings count both; the other demos are untouched."""
    path = edited(RS141, tmp_path / "stamps.hdf5", _swap_and_repeat_stamps)
    clean, demo, _ = read_all(path)
    assert clean.sync.warnings == (NO_INSTRUCTION,)
    assert demo.sync.warnings[:2] == ("timestamps: 1 out-of-order stamps, sorted",
                                      "timestamps: 1 duplicate stamps, kept the last")
    with h5py.File(RS141) as original:
        group = original["data/demo_2"]
        stamps, positions = group["timestamps"][()], group["obs/robot0_eef_pos"][()]
        actions = group["actions"][()]
    order = [*range(10), 11, 10, *range(12, 20), *range(21, len(stamps))]
    assert demo.length == demo.sync.kept == len(stamps) - 1
    assert np.all(np.diff(demo.timestamps) > 0)
    # Frames 10 and 11 traded stamps and places; frame 21 kept the stamp frame 20 repeated.
    np.testing.assert_allclose(demo.timestamps, np.delete(stamps, 20) - stamps[0])
    np.testing.assert_array_equal(demo.eef_pos, positions[order].astype(np.float32))
    np.testing.assert_array_equal(demo.actions, actions[order].astype(np.float32))


@pytest.mark.parametrize("damage", list(DEMO_DAMAGE), ids=list(DEMO_DAMAGE))
def test_damaged_demo(damage: str, tmp_path: Path) -> None:
    """The bad demo raises when it is reached, naming file and demo; demo_1 came out first."""
    edit, reason = DEMO_DAMAGE[damage]
    path = edited(RS141, tmp_path / "damaged.hdf5", edit)
    seen: list[str] = []
    with pytest.raises(BadInputError) as caught:
        for demo in READER.episodes(path, OPTIONS):
            seen.append(demo.source.key)
    message = str(caught.value)
    assert seen == ["demo_1"]
    assert message.startswith(f"{path} episode demo_2: ") and "\n" not in message
    assert reason.lower() in message.lower(), message


def test_missing_role_in_inspect(tmp_path: Path) -> None:
    path = edited(
        RS141, tmp_path / "no-gripper.hdf5", _delete("data/demo_3/obs/robot0_gripper_qpos")
    )
    inspection: Inspection = READER.inspect(path, OPTIONS)
    assert inspection.missing == ("gripper",) and "gripper missing from demo_3" in inspection.notes


def _bad_json(file: h5py.File) -> None:
    file["data"].attrs["env_info"] = "{not json"


def _bad_convention(file: h5py.File) -> None:
    file["data"].attrs["macros_image_convention"] = "upside-down"


def _no_demos(file: h5py.File) -> None:
    for key in list(file["data"]):
        del file["data"][key]


def _unknown_layout(file: h5py.File) -> None:
    for name in list(file["data"].attrs):
        del file["data"].attrs[name]
    for key in list(file["data"]):
        del file[f"data/{key}/obs"], file[f"data/{key}/timestamps"]


FILE_DAMAGE: dict[str, tuple[Edit, str]] = {
    "no-data": (_delete("data"), "no 'data' group"),
    "no-demos": (_no_demos, "no demo_N groups"),
    "bad-json": (_bad_json, "env_info is not valid JSON"),
    "bad-convention": (_bad_convention, "unknown image convention"),
    "unknown-layout": (_unknown_layout, "unknown HDF5 demo layout"),
}


@pytest.mark.parametrize("damage", list(FILE_DAMAGE), ids=list(FILE_DAMAGE))
def test_damaged_file(damage: str, tmp_path: Path) -> None:
    edit, reason = FILE_DAMAGE[damage]
    path = edited(RS141, tmp_path / "damaged.hdf5", edit)
    assert reason in assert_bad(path)
    with pytest.raises(BadInputError, match=reason):
        READER.inspect(path, OPTIONS)


def test_libero_missing_gripper(recorded: Path, tmp_path: Path) -> None:
    path = edited(recorded, tmp_path / "no-gripper.hdf5", _delete("data/demo_0/obs/gripper_states"))
    assert "missing gripper dataset (obs/gripper_states)" in assert_bad(path, episode="demo_0")
    assert READER.inspect(path, OPTIONS).missing == ("gripper",)


def test_missing_paths(tmp_path: Path) -> None:
    assert "no such file" in assert_bad(tmp_path / "absent.hdf5")
    assert "is a folder" in assert_bad(tmp_path)
    assert not READER.probe(tmp_path) and not READER.probe(tmp_path / "absent.hdf5")
    assert READER.probe(RS101)


def test_annotate_does_not_import_sim_or_train() -> None:
    code = (
        "import sys, annotate.readers.hdf5; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('sim', 'train')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _object_names(names: object) -> Edit:
    def edit(file: h5py.File) -> None:
        file["data/demo_2/obs/object"].attrs["names"] = json.dumps(names)

    return edit


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (_object_names(["a", "b"]), "obs/object attr names does not name its 14 columns"),
        (
            lambda f: replace_dataset(f, "data/demo_2/obs/object", np.full((5, 14), np.nan)),
            "objects has 5 rows",
        ),
        (_set_value("data/demo_2/obs/object", (3, 2), np.nan), "objects holds NaN"),
        (
            lambda f: replace_dataset(f, "data/demo_2/obs/object", np.zeros(15)),
            "obs/object must be (T, K)",
        ),
    ],
    ids=["names", "rows", "nan", "one-dimensional"],
)
def test_a_bad_object_observation_names_the_demo(edit: Edit, reason: str, tmp_path: Path) -> None:
    source = tmp_path / "robomimic.hdf5"
    write_robomimic(source)
    path = edited(source, tmp_path / "damaged.hdf5", edit)
    assert reason in assert_bad(path, episode="demo_2")
