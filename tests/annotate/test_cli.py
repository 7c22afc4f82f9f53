"""`sce-annotate inspect` and `check`, and a corpus of damaged inputs in every format."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from annotate.cli import app
from sim import make_env
from sim.record import record_episode
from sim.writers import WriterOptions, output_name, write_episode
from tests.annotate.readers.lerobot import fixtures as lerobot_fixtures

DATA = Path(__file__).resolve().parents[1] / "data"
CUTS = 20
runner = CliRunner()


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One recorded Lift demo in every recorder format, plus a LeRobot dataset."""
    env = make_env("lift", image_size=32)
    try:
        episode = record_episode(env, 2)
    finally:
        env.close()
    assert episode is not None
    root = tmp_path_factory.mktemp("good")
    paths: dict[str, Path] = {}
    for fmt in ("hdf5", "mcap", "rosbag1", "rosbag2"):
        path = root / fmt / output_name("lift_000", fmt)
        path.parent.mkdir()
        paths[fmt] = write_episode(episode, path, fmt, WriterOptions())
    paths["lerobot"] = lerobot_fixtures.build(root / "lerobot" / "dataset").root
    return paths


def _cut(src: Path, dst: Path, fraction: float) -> None:
    data = src.read_bytes()
    dst.write_bytes(data[: max(1, int(len(data) * fraction))])


@pytest.fixture(scope="module")
def damaged(good: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Each format truncated at CUTS points, plus garbage and empty files and NaN data."""
    root = tmp_path_factory.mktemp("damaged")
    out: list[Path] = []
    fractions = np.linspace(0.03, 0.97, CUTS)
    for fmt in ("hdf5", "mcap", "rosbag1"):
        src = good[fmt]
        for i, fraction in enumerate(fractions):
            dst = root / f"{fmt}-cut{i:02d}{src.suffix}"
            _cut(src, dst, float(fraction))
            out.append(dst)
    bag = good["rosbag2"]
    (db3,) = bag.glob("*.db3")
    for i, fraction in enumerate(fractions):
        dst = root / f"rosbag2-cut{i:02d}"
        shutil.copytree(bag, dst)
        (dst / db3.name).unlink()
        _cut(db3, dst / db3.name, float(fraction))
        out.append(dst)
    for i, fraction in enumerate(fractions[::2]):
        dst = root / f"lerobot-cut{i:02d}"
        shutil.copytree(good["lerobot"], dst)
        parquet = sorted(dst.glob("data/**/*.parquet"))[0]
        data = parquet.read_bytes()
        parquet.write_bytes(data[: max(1, int(len(data) * fraction))])
        out.append(dst)
    rng = np.random.default_rng(0)
    for suffix in (".hdf5", ".mcap", ".bag", ".db3"):
        garbage = root / f"garbage{suffix}"
        garbage.write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
        empty = root / f"empty{suffix}"
        empty.write_bytes(b"")
        out += [garbage, empty]
    nan_dataset = lerobot_fixtures.build(
        root / "lerobot-nan", damage=lerobot_fixtures.Damage(nan_state=0)
    )
    out.append(nan_dataset.root)
    return out


@pytest.mark.parametrize("fmt", ["hdf5", "mcap", "rosbag1", "rosbag2", "lerobot"])
def test_inspect_maps_every_required_role_of_a_recording(good: dict[str, Path], fmt: str) -> None:
    result = runner.invoke(app, ["inspect", str(good[fmt])], terminal_width=200)
    assert result.exit_code == 0, result.output
    assert f"format={fmt}" in result.output
    assert "missing: nothing" in result.output
    for role in ("eef", "gripper", "action"):
        assert role in result.output


def test_inspect_a_real_pr2_bag_says_what_is_missing() -> None:
    result = runner.invoke(app, ["inspect", str(DATA / "ros1-pr2" / "pr1012_sensors_2013.bag")])
    assert result.exit_code == 0, result.output
    assert "/joint_states" in result.output
    missing = next(line for line in result.output.splitlines() if "missing:" in line)
    assert "eef_pose" in missing and "action" in missing


def test_check_reads_a_folder_of_every_format(good: dict[str, Path]) -> None:
    root = good["hdf5"].parents[1]
    result = runner.invoke(app, ["check", str(root)])
    assert result.exit_code == 0, result.output
    # 4 recorder files + 3 LeRobot episodes
    assert "read 7 episodes" in result.output


def test_every_damaged_input_gives_one_clean_line(damaged: list[Path]) -> None:
    assert len(damaged) >= 4 * CUTS
    for path in damaged:
        result = runner.invoke(app, ["check", str(path)])
        assert result.exit_code == 1, (path, result.output)
        assert isinstance(result.exception, SystemExit), (path, result.exception)
        errors = [line for line in result.output.splitlines() if "error:" in line]
        assert len(errors) == 1, (path, result.output)
        assert str(path) in errors[0], (path, errors[0])


def test_skip_bad_goes_on_past_the_damaged_inputs(
    good: dict[str, Path], damaged: list[Path], tmp_path: Path
) -> None:
    corpus = tmp_path / "corpus"
    shutil.copytree(good["hdf5"].parents[1], corpus / "good")
    shutil.copytree(damaged[0].parent, corpus / "damaged")
    report = tmp_path / "report.json"
    command = [sys.executable, "-m", "annotate.cli", "check", str(corpus), "--skip-bad"]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    done = subprocess.run(
        [*command, "--report", str(report)], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Traceback" not in done.stderr + done.stdout
    assert "read 7 episodes" in done.stdout
    assert f"skipped {len(damaged)} inputs" in done.stdout
    payload = json.loads(report.read_text())
    assert len(payload["skipped"]) == len(damaged)
    assert all("\n" not in s["reason"] for s in payload["skipped"])

    strict = subprocess.run(command[:-1], capture_output=True, text=True, env=env)
    assert strict.returncode == 1
    assert "Traceback" not in strict.stderr
    assert strict.stderr.strip().splitlines()[-1].startswith("sce-annotate: error:")
