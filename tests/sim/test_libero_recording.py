"""`sce-sim libero-record`: two demos of one LIBERO-Goal task at 32 px, in LIBERO's own layout,
checked with h5py, with LIBERO's own dataset reader, and read back by `sce-annotate`'s reader.

Skipped without the LIBERO extra. ~55 s in all: ~20 s for the two demos, ~35 s for the
annotation check on three bowl tasks.
"""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip(
    "libero", reason="the LIBERO extra is not installed (SCE_EXTRAS=libero scripts/setup.sh)"
)

from typer.testing import CliRunner

from annotate.readers.base import ReadOptions
from annotate.readers.hdf5.reader import Hdf5Reader
from sim import SimError
from sim.cli import app
from sim.libero import get_libero_task
from sim.libero.recording import LiberoRecordConfig, parse_libero_tasks
from sim.writers.hdf5 import quat_to_axis_angle

TASK = get_libero_task("libero-goal:0")  # open the middle drawer: the shortest expert (~80 steps)
IMAGE = 32
OBS_KEYS = {
    "agentview_rgb",
    "eye_in_hand_rgb",
    "ee_pos",
    "ee_ori",
    "ee_states",
    "gripper_states",
    "joint_states",
}
ARGS = ["--tasks", "libero-goal:0", "--demos-per-task", "2", "--image-size", str(IMAGE)]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("libero")
    result = CliRunner().invoke(app, ["libero-record", *ARGS, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_one_file_per_task_in_the_official_layout(recorded: Path) -> None:
    path = recorded / "libero_goal" / f"{TASK.name}_demo.hdf5"
    assert sorted(p.name for p in path.parent.iterdir()) == [
        f"{TASK.name}_demo.hdf5",
        f"{TASK.name}_demo.phases.json",
    ], "no temporary file is left behind"
    with h5py.File(path, "r") as file:
        data = file["data"]
        attrs = data.attrs
        problem = json.loads(attrs["problem_info"])
        # libero's own problem_info, from the bddl: its (:language) is an older wording than
        # the benchmark's instruction, which LIBERO takes from the file name.
        assert problem["language_instruction"] == "open the middle layer of the drawer"
        assert problem["problem_name"] == "libero_tabletop_manipulation"
        env_args = json.loads(attrs["env_args"])
        assert env_args["type"] == 1 and env_args["env_name"] == TASK.env_name
        kwargs = env_args["env_kwargs"]
        assert kwargs["camera_heights"] == kwargs["camera_widths"] == IMAGE
        assert kwargs["control_freq"] == 20 and kwargs["bddl_file_name"].endswith(".bddl")
        assert attrs["bddl_file_name"] == kwargs["bddl_file_name"]
        assert "(:goal" in attrs["bddl_file_content"]
        assert attrs["macros_image_convention"] == "opengl"
        assert sorted(data) == ["demo_0", "demo_1"] and attrs["num_demos"] == 2
        total = 0
        for index, key in enumerate(("demo_0", "demo_1")):
            demo = data[key]
            steps = demo["actions"].shape[0]
            total += steps
            assert demo.attrs["num_samples"] == steps and demo.attrs["sce_init_index"] == index
            assert set(demo["obs"]) == OBS_KEYS
            for camera in ("agentview_rgb", "eye_in_hand_rgb"):
                images = demo["obs"][camera]
                assert images.dtype == np.uint8 and images.shape == (steps, IMAGE, IMAGE, 3)
            assert demo["actions"].shape == (steps, 7)
            states = demo["states"][()]
            np.testing.assert_array_equal(demo.attrs["init_state"], states[0])
            for name in ("rewards", "dones"):
                flags = demo[name][()]
                assert flags.dtype == np.uint8 and flags.sum() == 1 and flags[-1] == 1
            obs = {name: demo["obs"][name][()] for name in OBS_KEYS if "rgb" not in name}
            robot = demo["robot_states"][()]
            assert robot.shape == (steps, 9)
            np.testing.assert_allclose(obs["gripper_states"], robot[:, :2])
            np.testing.assert_allclose(obs["ee_pos"], robot[:, 2:5])
            np.testing.assert_allclose(obs["ee_ori"], quat_to_axis_angle(robot[:, 5:]))
            np.testing.assert_allclose(
                obs["ee_states"], np.concatenate([obs["ee_pos"], obs["ee_ori"]], 1)
            )
            assert obs["joint_states"].shape == (steps, 7)
        assert attrs["total"] == total


def test_libero_reads_its_own_layout(recorded: Path, capsys: pytest.CaptureFixture) -> None:
    from libero.libero.utils.dataset_utils import get_dataset_info

    get_dataset_info(str(recorded / "libero_goal" / f"{TASK.name}_demo.hdf5"), verbose=False)
    printed = capsys.readouterr().out
    assert "total trajectories: 2" in printed
    assert "language instruction: open the middle layer of the drawer" in printed


def test_index_sidecar_and_resume(recorded: Path) -> None:
    index = json.loads((recorded / "recording.json").read_text())
    entry = index["tasks"][TASK.id]
    assert entry["demos"] == 2 and entry["failed_states"] == []
    sidecar = json.loads((recorded / "libero_goal" / f"{TASK.name}_demo.phases.json").read_text())
    phases = [segment["phase"] for segment in sidecar["demos"][0]["phases"]]
    assert phases[:3] == ["approach", "descend", "grasp"] and "pull" in phases
    path = recorded / "libero_goal" / f"{TASK.name}_demo.hdf5"
    before = path.stat().st_mtime_ns
    result = CliRunner().invoke(app, ["libero-record", *ARGS, "--out", str(recorded)])
    assert result.exit_code == 0, result.output
    assert path.stat().st_mtime_ns == before, "a file recorded alike is kept"
    other = CliRunner().invoke(
        app, ["libero-record", *ARGS[:4], "--image-size", "48", "--out", str(recorded)]
    )
    assert other.exit_code == 1 and "other settings" in other.output


def test_annotate_reads_the_demos(recorded: Path) -> None:
    path = recorded / "libero_goal" / f"{TASK.name}_demo.hdf5"
    demos = list(Hdf5Reader().episodes(path, ReadOptions()))
    assert len(demos) == 2
    with h5py.File(path, "r") as file:
        stored = file["data/demo_0/obs/agentview_rgb"][()]
        fingers = file["data/demo_0/obs/gripper_states"][()]
    demo = demos[0]
    assert demo.instruction == TASK.instruction and demo.sync.warnings == ()
    assert set(demo.images) == {"agentview", "eye_in_hand"}
    np.testing.assert_array_equal(demo.images["agentview"], stored[:, ::-1])
    np.testing.assert_allclose(np.linalg.norm(demo.eef_quat, axis=1), 1.0, atol=1e-4)
    # The Panda's finger gap: opened wide on the approach, closed on the handle while pulling.
    assert demo.gripper.max() > 0.9 and demo.gripper[-1] < 0.6
    np.testing.assert_allclose(
        demo.gripper, np.clip((fingers[:, 0] - fingers[:, 1]) / 0.08, 0, 1), atol=0.02
    )


def test_bad_settings_are_refused_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(SimError, match="no scripted expert"):
        LiberoRecordConfig(tasks=("libero-long:0",), out=tmp_path)
    with pytest.raises(SimError, match="demos-per-task"):
        LiberoRecordConfig(tasks=(TASK.id,), out=tmp_path, demos_per_task=51)
    assert TASK.id in parse_libero_tasks("libero-goal")
    assert parse_libero_tasks("libero-goal:0,libero-goal:0") == (TASK.id,)


def test_sce_sim_record_takes_libero_tasks_from_the_last_states(tmp_path: Path) -> None:
    """`sce-sim record` (the DVC record stage) records LIBERO ids as `libero-record` does,
    from the last fixed states, so evaluation episodes (state 0 up) never start at a demo's."""
    out = tmp_path / "demos"
    result = CliRunner().invoke(
        app,
        ["record", "--tasks", f" {TASK.id}", "--demos-per-task", "1", "--cameras", "",
         "--out", str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    index = json.loads((out / "recording.json").read_text())
    assert index["settings"]["first_state"] == 49
    with h5py.File(out / "libero_goal" / f"{TASK.name}_demo.hdf5", "r") as file:
        assert file["data"].attrs["sce_task"] == TASK.id
        assert list(file["data"]) == ["demo_0"]
        assert file["data/demo_0"].attrs["sce_init_index"] == 49


BOWL_TASKS = ("libero-goal:8", "libero-goal:1", "libero-goal:4")  # plate, stove, cabinet top


def test_annotate_shares_the_bowl_skills_across_tasks(tmp_path: Path) -> None:
    """The issue's must-show on recorded LIBERO demos: the bowl tasks share grasp/place skills.

    ~35 s: 2 demos of each of three bowl tasks (one 32 px camera), then `sce-annotate` with the
    offline stub grounder (under a second).
    """
    from annotate.cli import app as annotate_app

    demos, shards = tmp_path / "demos", tmp_path / "shards"
    result = CliRunner().invoke(
        app,
        [
            "libero-record", "--tasks", ",".join(BOWL_TASKS), "--demos-per-task", "2",
            "--cameras", "agentview", "--image-size", str(IMAGE), "--out", str(demos),
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(annotate_app, ["run", str(demos), "--out", str(shards), "--quiet"])
    assert result.exit_code == 0, result.output
    lines = result.output.split("skill sequence per task (first episode):")[1].splitlines()
    sequences = {
        task.strip(): names.split(" -> ")
        for task, _, names in (line.partition(": ") for line in lines if line.startswith("  "))
    }
    assert len(sequences) == len(BOWL_TASKS), result.output
    shared = set.intersection(*(set(names) for names in sequences.values()))
    assert {"reach bowl", "grasp bowl", "lift bowl", "release bowl"} <= shared, sequences
    # ... and each its own destination: carry bowl to plate / stove / cabinet.
    carries = {name for names in sequences.values() for name in names if name.startswith("carry")}
    assert len(carries) == len(BOWL_TASKS), sequences
