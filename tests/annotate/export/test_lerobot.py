"""`sce-annotate export --format lerobot`: the round trip through our LeRobot reader, the skill
convention, the prompt, the tables LeRobot reads with pandas, atomic output and errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from annotate.cli import app
from annotate.export import ExportConfig, ExportError, export_lerobot, format_report, read_skills
from annotate.export import writer as writer_module
from annotate.readers.base import ReadOptions
from annotate.readers.lerobot.reader import LeRobotReader
from tests.annotate.export.shard_fixtures import FPS, PLANS, TASKS, Shards, write_shards

# Our reader would rescale the gripper to the dataset's observed range; the shards' opening is
# already in [0, 1], so the map says so (and names nothing else: the rest is autodetected).
TOPIC_MAP = "gripper: {topic: observation.state, index: [7, 8], mode: width, range: [0, 1]}\n"


@pytest.fixture(scope="module")
def shards(tmp_path_factory: pytest.TempPathFactory) -> Shards:
    # 64 px, as the default demo records: chroma subsampling costs more on smaller frames.
    return write_shards(tmp_path_factory.mktemp("shards"), size=64)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


@pytest.mark.parametrize("config", [
    ExportConfig(frames_per_file=60),  # rolls over: 4 episodes in 3 data files and mp4s
    ExportConfig(vcodec="av1", crf=30),
], ids=["h264-rollover", "av1"])
def test_round_trip_through_our_lerobot_reader(shards: Shards, tmp_path: Path,
                                               config: ExportConfig) -> None:
    out = tmp_path / "lerobot"
    report = export_lerobot(shards.root, out, config, progress=False)
    assert (report.episodes, report.frames, report.fps) == (4, 150, FPS)
    topic_map = tmp_path / "map.yaml"
    topic_map.write_text(TOPIC_MAP)
    demos = list(LeRobotReader().episodes(out, ReadOptions(topic_map=topic_map)))
    exported = read_skills(out)
    assert len(demos) == len(exported) == len(shards.episodes)
    worst = np.inf
    for demo, skills, episode in zip(demos, exported, shards.episodes, strict=True):
        state = episode.state
        assert demo.length == len(episode.timestamps)
        np.testing.assert_allclose(demo.timestamps, np.arange(demo.length) / FPS, atol=1e-6)
        np.testing.assert_array_equal(demo.actions, episode.action)
        np.testing.assert_array_equal(demo.eef_pos, state[:, 0:3])
        np.testing.assert_array_equal(demo.eef_quat, state[:, 3:7])
        np.testing.assert_array_equal(demo.gripper, state[:, 7])
        np.testing.assert_array_equal(demo.joints, state[:, 8:])
        assert demo.instruction == episode.instruction
        # Skills: the per-frame index is the skill id, the segments are the shards' own.
        assert skills.segments == tuple(episode.segments)
        assert skills.skills == tuple(episode.skills)
        for index, (start, end, _) in enumerate(episode.segments):
            assert (skills.subtask_index[start:end] == episode.skills[index][0]).all()
            assert (skills.segment_index[start:end] == index).all()
        for camera, original in zip(("agentview", "eye_in_hand"),
                                    shards.frames[episode.episode_id], strict=True):
            back = demo.images[camera]
            assert back.shape == original.shape
            worst = min(worst, psnr(back, original))
            error = np.abs(back.astype(int) - original.astype(int)).mean()
            assert error < 4.5, (camera, error)  # measured: 3.1-3.2 h264, 3.9-4.1 AV1 (of 255)
    assert worst > 30.0, worst


def test_lerobot_tables_read_the_way_lerobot_reads_them(shards: Shards, tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    out = tmp_path / "lerobot"
    export_lerobot(shards.root, out, progress=False)
    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    assert list(tasks.index) == list(TASKS.values())
    assert list(tasks["task_index"]) == [0, 1]
    subtasks = pd.read_parquet(out / "meta/subtasks.parquet")
    base = json.loads((shards.root / "skillbase.json").read_text())
    assert list(subtasks.index) == [s["name"] for s in base["skills"]]
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["features"]["subtask_index"] == {"dtype": "int64", "shape": [1], "names": None}
    assert info["features"]["observation.images.agentview"]["shape"] == [64, 64, 3]
    assert info["total_frames"] == 150 and info["splits"] == {"train": "0:4"}
    stats = json.loads((out / "meta/stats.json").read_text())
    state = np.concatenate([e.state for e in shards.episodes])
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(0), atol=1e-5)
    np.testing.assert_allclose(stats["observation.state"]["std"], state.std(0), atol=1e-5)
    assert np.array(stats["observation.images.agentview"]["mean"]).shape == (3, 1, 1)
    provenance = json.loads((out / "meta/sce_export.json").read_text())
    assert provenance["skillbase_version"] == base["version"]
    assert (out / "meta/skillbase.json").read_bytes() == (shards.root / "skillbase.json"
                                                           ).read_bytes()


def test_skill_prompt_makes_each_frame_task_its_skill(shards: Shards, tmp_path: Path) -> None:
    out = tmp_path / "lerobot"
    export_lerobot(shards.root, out, ExportConfig(prompt="skill"), progress=False)
    texts = pq.read_table(out / "meta/tasks.parquet").column("__index_level_0__").to_pylist()
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    names = [texts[i] for i in data.column("task_index").to_pylist()]
    expected = [name for e in shards.episodes
                for (start, end, _), (_, name) in zip(e.segments, e.skills, strict=True)
                for _ in range(start, end)]
    assert names == expected
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert episodes[2]["tasks"] == [name for name, _ in PLANS["stack"]]
    assert episodes[2]["sce/instruction"] == TASKS["stack"]


def test_existing_output_is_refused(shards: Shards, tmp_path: Path) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    with pytest.raises(ExportError, match="already exists"):
        export_lerobot(shards.root, out, progress=False)
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


def test_a_failed_export_leaves_nothing_and_the_rerun_works(
    shards: Shards, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "lerobot"
    real_add = writer_module.DatasetWriter.add
    calls = []

    def failing_add(self: writer_module.DatasetWriter, *args: object) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise ExportError("disk full (simulated)")
        real_add(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(writer_module.DatasetWriter, "add", failing_add)
    with pytest.raises(ExportError, match="simulated"):
        export_lerobot(shards.root, out, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # A killed export's staging folder does not block the next one either.
    (tmp_path / ".lerobot.incomplete" / "data").mkdir(parents=True)
    monkeypatch.setattr(writer_module.DatasetWriter, "add", real_add)
    export_lerobot(shards.root, out, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lerobot"]


def test_jittered_timestamps_are_retimed_and_reported(tmp_path: Path) -> None:
    jittery = write_shards(tmp_path / "shards", per_task=1, jitter=0.02)
    report = export_lerobot(jittery.root, tmp_path / "lerobot", progress=False)
    assert report.fps == FPS
    assert 0.0 < report.max_retime_s <= 0.02
    assert "warning" not in format_report(report)  # within half a frame (0.025 s)
    data = pq.read_table(tmp_path / "lerobot/data/chunk-000/file-000.parquet")
    frame = np.array(data.column("frame_index").to_pylist())
    np.testing.assert_allclose(data.column("timestamp").to_numpy(), frame / FPS, atol=1e-6)


def test_cli_export_and_its_one_line_errors(shards: Shards, tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "lerobot"
    result = runner.invoke(app, ["export", str(shards.root), "--out", str(out), "--quiet",
                                 "--prompt", "skill"])
    assert result.exit_code == 0, result.output
    assert "LeRobot v3.0" in result.output and (out / "meta/info.json").is_file()
    again = runner.invoke(app, ["export", str(shards.root), "--out", str(out), "--quiet"])
    assert again.exit_code == 1 and "already exists" in again.output
    for args, message in [
        (["export", str(tmp_path), "--out", str(tmp_path / "x")], "no manifest.json"),
        (["export", str(shards.root), "--out", str(tmp_path / "x"), "--vcodec", "vp9"],
         "vcodec must be one of"),
        (["export", str(shards.root), "--out", str(tmp_path / "x"), "--format", "rlds"],
         "unknown export format"),
    ]:
        result = runner.invoke(app, args)
        assert result.exit_code == 1, result.output
        assert message in result.output and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_one_command_annotates_and_exports(shards: Shards, tmp_path: Path) -> None:
    """`sce-annotate DEMOS --out SHARDS --lerobot DIR`, with an export as the recordings: the
    annotator reads LeRobot datasets, so the export itself is a valid input."""
    first = tmp_path / "first"
    export_lerobot(shards.root, first, progress=False)
    topic_map = tmp_path / "map.yaml"
    topic_map.write_text(TOPIC_MAP)
    taken = tmp_path / "taken"
    taken.mkdir()
    runner = CliRunner()
    refused = runner.invoke(app, [str(first), "--out", str(tmp_path / "never"), "--lerobot",
                                  str(taken), "--topic-map", str(topic_map), "--quiet"])
    assert refused.exit_code == 1 and "already exists" in refused.output
    assert not (tmp_path / "never").exists()  # refused before annotating anything
    result = runner.invoke(app, [str(first), "--out", str(tmp_path / "shards"), "--lerobot",
                                 str(tmp_path / "second"), "--topic-map", str(topic_map),
                                 "--quiet"])
    assert result.exit_code == 0, result.output
    assert "LeRobot v3.0" in result.output
    again = [d.actions for d in LeRobotReader().episodes(tmp_path / "second",
                                                         ReadOptions(topic_map=topic_map))]
    assert len(again) == len(shards.episodes)
    for actions, episode in zip(again, shards.episodes, strict=True):
        np.testing.assert_array_equal(actions, episode.action)


@pytest.mark.parametrize("where", ["rows", "encoder"])
def test_an_error_on_a_writer_thread_fails_the_export_cleanly(
    shards: Shards, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    """Rows and encoding run on the writer's own threads: their errors reach the caller, and
    the staging folder goes as after any other error."""
    def fail(*args: object, **kwargs: object) -> None:
        raise ExportError(f"{where} failed (simulated)")

    if where == "rows":
        monkeypatch.setattr(writer_module.DatasetWriter, "_write_rows", fail)
    else:
        monkeypatch.setattr(writer_module.VideoEncoder, "write_converted", fail)
    with pytest.raises(ExportError, match="simulated"):
        export_lerobot(shards.root, tmp_path / "lerobot", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
