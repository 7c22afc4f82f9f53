"""`sce-annotate DEMOS --out SHARDS` end to end, on demos the recorder wrote in several formats.

The demos are recorded once for the module (4 tasks x 2 demos, 32 px); every test copies the
ones it needs into its own input folder and runs the real CLI, in process (typer's CliRunner)
or, where processes must die or race, as subprocesses. See `pipeline_fixtures`.
"""

from __future__ import annotations

import hashlib
import json
import random
import re
import shutil
import signal
import subprocess
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import cv2
import duckdb
import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner, Result

from annotate.cli import app
from skillbase import load, locked
from tests.annotate.pipeline_fixtures import (
    CRASH_DRIVER,
    EPOCH,
    REPO,
    SCE_ANNOTATE,
    assert_consistent,
    cli_env,
    gather,
    manifest,
    parquet_files,
    record,
    run_cli,
)

# One format per task, two tasks in MCAP: the run must treat every reader's demos alike.
PLAN = (("lift", "mcap"), ("stack", "rosbag2"), ("pick-place-can", "hdf5"),
        ("pick-place-bread", "mcap"))
TASKS = tuple(task for task, _ in PLAN)
FORMAT = dict(PLAN)
COLUMNS = [
    "episode_id", "episode_index", "task", "task_index", "instruction", "frame_index",
    "timestamp", "observation.images.agentview", "observation.images.eye_in_hand",
    "observation.state", "action", "skill_id", "skill", "segment_index", "segment_start",
    "segment_end", "boundary",
]
STATE_DIM, ACTION_DIM, IMAGE = 15, 7, 32  # eef pos 3 + quat 4 + gripper 1 + 7 joints
runner = CliRunner()


def invoke(*args: str | Path, code: int = 0, env: dict[str, str] | None = None) -> Result:
    """`sce-annotate ARGS` in this process (SOURCE_DATE_EPOCH set: reproducible stamps)."""
    result = runner.invoke(app, [str(a) for a in args],
                           env={"SOURCE_DATE_EPOCH": EPOCH, **(env or {})})
    assert result.exit_code == code, f"{result.output}\n{result.exception!r}"
    return result


def summary_value(result: Result, key: str) -> str:
    match = re.search(rf"^{re.escape(key)}\s+(.+)$", result.stdout, re.MULTILINE)
    assert match, result.stdout
    return match.group(1).strip()


def sequences(result: Result) -> dict[str, list[str]]:
    """The summary's "skill sequence per task" lines: task -> skill names."""
    lines = result.stdout.splitlines()
    start = lines.index("skill sequence per task (first episode):") + 1
    out: dict[str, list[str]] = {}
    for line in lines[start:]:
        if not line.startswith("  "):
            break
        task, names = line.strip().split(": ", 1)
        out[task] = names.split(" -> ")
    return out


def skill_names(out: Path) -> dict[int, str]:
    return {s.id: s.name for s in load(out / "skillbase.json").skills}


def shard_skills(out: Path) -> set[tuple[int, str]]:
    """Distinct (skill_id, skill) pairs of every row of a shards folder."""
    rows = duckdb.sql(
        f"SELECT DISTINCT skill_id, skill FROM read_parquet('{out}/data/**/*.parquet', "
        "hive_partitioning = true)"
    ).fetchall()
    return {(int(i), str(n)) for i, n in rows}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    """Two demos of each task of PLAN in its format (the slow part: ~40 s of simulation)."""
    return record(tmp_path_factory.mktemp("recorded"), PLAN, demos=2)


@pytest.fixture(scope="module")
def mixed(recorded: dict[str, list[Path]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every recorded demo in one folder: MCAP, rosbag2 folders and HDF5 side by side."""
    return gather(tmp_path_factory.mktemp("mixed"), [p for t in TASKS for p in recorded[t]])


@pytest.fixture(scope="module")
def mixed_run(mixed: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Result, Path]:
    out = tmp_path_factory.mktemp("mixed-run") / "shards"
    return invoke(mixed, "--out", out, "--quiet"), out


# --- 1. mixed formats, one run ---------------------------------------------------------------


def test_mixed_formats_one_run_shares_skills_across_tasks(mixed_run: tuple[Result, Path]
                                                          ) -> None:
    result, out = mixed_run
    data = manifest(out)
    assert summary_value(result, "episodes") == "8"
    assert summary_value(result, "inputs skipped") == "0"
    assert {e["task"]: e["source"]["format"] for e in data["episodes"]} == FORMAT
    # One sequence line per task, naming the first episode's skills in order.
    names = skill_names(out)
    seqs = sequences(result)
    assert set(seqs) == set(TASKS)
    for task, line in seqs.items():
        first = next(e for e in data["episodes"] if e["task"] == task)
        assert line == [names[i] for i in first["skills"]]
    # Skills used by more than one task, seen from the manifest and from the rows alike.
    tasks_of: dict[int, set[str]] = defaultdict(set)
    for episode in data["episodes"]:
        for skill_id in episode["skills"]:
            tasks_of[skill_id].add(episode["task"])
    shared = {i for i, tasks in tasks_of.items() if len(tasks) > 1}
    assert shared, tasks_of
    rows = duckdb.sql(
        f"SELECT skill_id FROM read_parquet('{out}/data/**/*.parquet', hive_partitioning = true)"
        " GROUP BY skill_id HAVING count(DISTINCT task) > 1"
    ).fetchall()
    assert {int(r[0]) for r in rows} == shared
    assert set(tasks_of) == set(names)  # every skill of the base is used by some episode


def test_action_skill_names_share_one_skill_per_action_across_tasks(
    mixed: Path, mixed_run: tuple[Result, Path], tmp_path: Path
) -> None:
    by_object, object_out = mixed_run
    out = tmp_path / "shards"
    by_action = invoke(mixed, "--out", out, "--quiet", "--skill-names", "action")
    # Each task's skill sequence is the object-level one with the objects dropped...
    assert sequences(by_action) == {
        task: [name.split()[0] for name in names] for task, names in sequences(by_object).items()}
    # ...so there are fewer skills, and every one is an action that any task can reuse.
    actions = set(skill_names(out).values())
    assert actions == {name.split()[0] for name in skill_names(object_out).values()}
    assert len(actions) < len(skill_names(object_out))
    assert manifest(out)["runs"][-1]["config"]["grounding"]["skill_names"] == "action"
    refused = invoke(mixed, "--out", tmp_path / "bad", "--quiet", "--skill-names", "verb", code=1)
    line = refused.stderr.strip()
    assert line.startswith("sce-annotate: error: ") and "\n" not in line
    assert line.endswith("skill_names must be one of object, action")
    assert not (tmp_path / "bad").exists()


# --- 2. the shards open with other tools -----------------------------------------------------


def test_shards_open_with_duckdb_polars_and_datasets(
    mixed_run: tuple[Result, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _, out = mixed_run
    data = manifest(out)
    frames = sum(e["frames"] for e in data["episodes"])
    glob = f"{out}/data/**/*.parquet"

    # DuckDB: every column of DESIGN.md, in order, and the rows the manifest promises.
    con = duckdb.connect()
    table = con.execute(f"SELECT * FROM read_parquet('{glob}', hive_partitioning = true) "
                        "ORDER BY episode_index, frame_index")
    assert [d[0] for d in table.description] == COLUMNS
    rows = [dict(zip(COLUMNS, r, strict=True)) for r in table.fetchall()]
    assert len(rows) == frames
    names = skill_names(out)
    by_episode: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        by_episode[row["episode_index"]].append(row)
    for entry in data["episodes"]:
        ep = by_episode[entry["episode_index"]]
        assert [r["frame_index"] for r in ep] == list(range(entry["frames"]))
        assert all(r["episode_id"] == entry["episode_id"] and r["task"] == entry["task"]
                   and r["task_index"] == data["task_order"].index(entry["task"]) for r in ep)
        assert np.all(np.diff([r["timestamp"] for r in ep]) > 0)
        assert ep[0]["boundary"] == "start" and ep[0]["segment_start"] == 0
        assert ep[-1]["segment_end"] == entry["frames"]
        segments = sorted({(r["segment_index"], r["segment_start"], r["segment_end"],
                            r["skill_id"]) for r in ep})
        assert [s[0] for s in segments] == list(range(entry["segments"]))
        assert [s[3] for s in segments] == entry["skills"]
        for row in ep:
            assert row["segment_start"] <= row["frame_index"] < row["segment_end"]
            assert row["boundary"] in ("start", "gripper", "motion")
            assert names[row["skill_id"]] == row["skill"]
            assert len(row["observation.state"]) == STATE_DIM
            assert len(row["action"]) == ACTION_DIM
    # JPEG bytes that OpenCV decodes into the recorded frame size.
    for row in rows:
        for camera in ("agentview", "eye_in_hand"):
            image = cv2.imdecode(np.frombuffer(row[f"observation.images.{camera}"], np.uint8),
                                 cv2.IMREAD_COLOR)
            assert image is not None and image.shape == (IMAGE, IMAGE, 3)
    # The state's dimension names travel in the Parquet schema metadata (DuckDB reads them).
    meta = con.execute(f"SELECT value FROM parquet_kv_metadata('{glob}') WHERE key = 'sce'"
                       ).fetchall()
    assert len(meta) == len(data["parts"])
    layout = json.loads(meta[0][0])
    assert layout["state_names"] == data["layout"]["state_names"]
    assert len(layout["state_names"]) == STATE_DIM and layout["state_names"][7] == "gripper"
    assert pq.read_schema(out / next(iter(data["parts"]))).field("observation.state").type \
        .list_size == STATE_DIM

    # Polars: fixed-size float32 arrays, the same rows.
    import polars as pl

    frame = pl.scan_parquet(glob, hive_partitioning=True).collect()
    assert frame.columns == COLUMNS and frame.height == frames
    assert frame.schema["observation.state"] == pl.Array(pl.Float32, STATE_DIM)
    assert frame.schema["action"] == pl.Array(pl.Float32, ACTION_DIM)
    first = frame.sort("episode_index", "frame_index").row(0, named=True)
    assert np.allclose(first["observation.state"], rows[0]["observation.state"])
    assert dict(frame.group_by("task").len().iter_rows()) == {
        t: sum(e["frames"] for e in data["episodes"] if e["task"] == t) for t in TASKS}

    # Hugging Face datasets, offline, with a private cache.
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    import datasets

    monkeypatch.setattr(datasets.config, "HF_DATASETS_OFFLINE", True, raising=False)
    loaded = datasets.load_dataset("parquet", data_dir=str(out / "data"), split="train",
                                   cache_dir=str(tmp_path / "hf-cache"))
    assert list(loaded.features) == COLUMNS and len(loaded) == frames
    sample = loaded[0]
    assert len(sample["observation.state"]) == STATE_DIM
    assert cv2.imdecode(np.frombuffer(sample["observation.images.agentview"], np.uint8),
                        cv2.IMREAD_COLOR).shape == (IMAGE, IMAGE, 3)

    # The manifest and the skill base copy it names.
    copy = (out / "skillbase.json").read_bytes()
    assert hashlib.sha256(copy).hexdigest() == data["skillbase"]["sha256"]
    assert load(out / "skillbase.json").version == data["skillbase"]["version"]
    assert data["layout"]["cameras"] == ["agentview", "eye_in_hand"]


# --- 3. reproducible bytes --------------------------------------------------------------------


def _folder_bytes(out: Path) -> dict[str, bytes]:
    # The lock file holds its holder's pid and time: it is not part of the shards.
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and not p.name.endswith(".lock")}


def test_same_inputs_give_the_same_bytes_whatever_the_workers(
    mixed: Path, mixed_run: tuple[Result, Path], tmp_path: Path
) -> None:
    _, reference = mixed_run
    again = tmp_path / "again"
    invoke(mixed, "--out", again, "--quiet")
    # With SOURCE_DATE_EPOCH even the manifest and the skill base are byte-identical.
    assert _folder_bytes(again) == _folder_bytes(reference)
    two = tmp_path / "workers2"
    invoke(mixed, "--out", two, "--quiet", "--workers", "2")
    assert parquet_files(two) == parquet_files(reference)
    assert (two / "skillbase.json").read_bytes() == (reference / "skillbase.json").read_bytes()


def test_ray_executor_gives_the_same_parquet_bytes(
    mixed: Path, mixed_run: tuple[Result, Path], tmp_path: Path
) -> None:
    _, reference = mixed_run
    out = tmp_path / "ray"
    done = run_cli([str(mixed), "--out", str(out), "--quiet", "--executor", "ray",
                    "--workers", "2"], timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    assert parquet_files(out) == parquet_files(reference)


# --- 4. appending ----------------------------------------------------------------------------


def test_appending_a_new_task_keeps_earlier_files_and_ids(
    recorded: dict[str, list[Path]], tmp_path: Path
) -> None:
    # The new task, stack, names the red cube as lift does: it reuses lift's reach and grasp.
    old_tasks = ("lift", "pick-place-bread", "pick-place-can")
    old = gather(tmp_path / "old", [p for t in old_tasks for p in recorded[t]])
    both = gather(tmp_path / "both", [p for t in TASKS for p in recorded[t]])
    out = tmp_path / "shards"
    invoke(old, "--out", out, "--quiet")
    before, base1 = parquet_files(out), load(out / "skillbase.json")

    second = invoke(both, "--out", out, "--quiet")
    after, base2 = parquet_files(out), load(out / "skillbase.json")
    assert {name: after[name] for name in before} == before  # byte-identical
    assert set(after) - set(before) == {"data/task=stack/part-00000.parquet"}
    assert summary_value(second, "episodes") == "2"
    assert summary_value(second, "episodes already in the shards") == "6"
    assert base2.version == base1.version + 1
    assert [(s.id, s.name) for s in base2.skills[: len(base1.skills)]] == \
        [(s.id, s.name) for s in base1.skills]
    data = manifest(out)
    new = [e for e in data["episodes"] if e["task"] == "stack"]
    assert len(new) == 2 and data["task_order"] == [*sorted(old_tasks), "stack"]
    assert [e["episode_index"] for e in data["episodes"]] == list(range(8))
    old_ids = {s.id: s.name for s in base1.skills}
    reused = {i for e in new for i in e["skills"]} & set(old_ids)
    assert reused  # the new task reuses skills of the earlier ones, under their old ids
    assert {"reach red cube", "grasp red cube"} <= {old_ids[i] for i in reused}  # lift's
    new_part = pq.read_table(out / "data/task=stack/part-00000.parquet")
    pairs = set(zip(new_part["skill_id"].to_pylist(), new_part["skill"].to_pylist(), strict=True))
    assert {(i, old_ids[i]) for i in reused} <= pairs

    third = invoke(both, "--out", out, "--quiet")
    assert summary_value(third, "episodes") == "0"
    assert summary_value(third, "episodes already in the shards") == "8"
    assert parquet_files(out) == after
    assert load(out / "skillbase.json").version == base2.version
    data = manifest(out)
    runs = data["runs"]
    assert [r["episodes_added"] for r in runs] == [6, 2, 0]
    assert all(r["finished"] for r in runs)
    added_by = {e["episode_id"]: e["run"] for e in data["episodes"]}
    assert {added_by[e["episode_id"]] for e in new} == {runs[1]["run"]}
    assert set(added_by.values()) == {runs[0]["run"], runs[1]["run"]}
    assert data["parts"]["data/task=stack/part-00000.parquet"]["run"] == runs[1]["run"]
    assert [h.run for h in load(out / "skillbase.json").history] == [runs[0]["run"],
                                                                       runs[1]["run"]]
    assert hashlib.sha256((out / "skillbase.json").read_bytes()).hexdigest() == \
        data["skillbase"]["sha256"]


# --- 5. kill -9 and --resume -----------------------------------------------------------------


def _kill_when(process: subprocess.Popen[str], out: Path, episodes: int | None,
               delay: float | None) -> None:
    """SIGKILL `process` after `delay` s, or once the manifest lists `episodes` episodes."""
    deadline = time.monotonic() + 60
    start = time.monotonic()
    while process.poll() is None and time.monotonic() < deadline:
        if delay is not None and time.monotonic() - start >= delay:
            break
        # Read while it runs: the manifest is replaced atomically, never seen half-written.
        if episodes is not None and (out / "manifest.json").exists() \
                and len(manifest(out)["episodes"]) >= episodes:
            break
        time.sleep(0.005)
    if process.poll() is None:
        process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)


def _leftover(point: str, out: Path, data: dict[str, Any]) -> bool:
    """Whether the folder shows the half-done step a crash point kills in."""
    parts = {p for p in out.glob("data/**/*.parquet") if not p.name.startswith(".")}
    if point.startswith("write_part_before"):
        return not data["episodes"] and not parts
    if point.startswith("write_table"):
        return bool(list(out.glob("data/**/.part-*.parquet.tmp-*")))
    if point.startswith("write_part_after"):
        return any(str(p.relative_to(out)) not in data["parts"] for p in parts)
    if point.startswith("commit"):
        return bool(load(out / "skillbase.json").version > data["skillbase"]["version"])
    return bool(list(out.glob(".manifest.json.tmp-*")))


def test_kill_9_anywhere_then_resume_gives_the_uninterrupted_bytes(
    recorded: dict[str, list[Path]], tmp_path: Path
) -> None:
    demos = gather(tmp_path / "demos",
                   [p for t in ("lift", "stack", "pick-place-can") for p in recorded[t]])
    flags = ["--flush-every", "1", "--quiet"]
    reference = tmp_path / "reference"
    done = run_cli([str(demos), "--out", str(reference), *flags])
    assert done.returncode == 0, done.stderr
    out = tmp_path / "killed"
    args = [str(demos), "--out", str(out), *flags]
    kills = 0

    # Exact points inside a flush, by the crash driver (the process SIGKILLs itself there).
    for point in ("write_part_before:1",  # run entry written, nothing committed yet
                  "write_table:1",  # inside a part write: a temporary part without a footer
                  "write_part_after:2",  # a complete part the manifest does not list
                  "commit:2",  # the skill base has the episode, the manifest does not
                  "manifest_replace:2"):  # a temporary manifest next to the last good one
        done = run_cli([*args, "--resume"], crash=point)
        assert done.returncode == -signal.SIGKILL, (point, done.stderr[-2000:])
        kills += 1
        data = assert_consistent(out)
        assert data is not None
        assert _leftover(point, out, data), point  # the kill left what it was meant to

    # From outside: as soon as one more episode is committed, and after random delays.
    rng = random.Random(20240607)
    committed = len(manifest(out)["episodes"])
    for episodes, delay in [(committed + 1, None), (None, rng.uniform(0.5, 2.0)),
                            (None, rng.uniform(0.5, 2.0))]:
        if manifest(out)["runs"][-1]["finished"]:
            break  # a random kill came too late; a further --resume would start a new run
        process = subprocess.Popen([SCE_ANNOTATE, *args, "--resume"], cwd=REPO,
                                   env=cli_env(), stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, text=True)
        _kill_when(process, out, episodes, delay)
        kills += process.returncode == -signal.SIGKILL
        assert_consistent(out)
    assert kills >= 6

    for _ in range(3):  # --resume until finished (a random kill may have come too late)
        if manifest(out)["runs"][-1]["finished"]:
            break
        done = run_cli([*args, "--resume"])
        assert done.returncode == 0, done.stderr
    got, want = manifest(out), manifest(reference)
    assert parquet_files(out) == parquet_files(reference)  # names and bytes
    assert got["episodes"] == want["episodes"] and got["parts"] == want["parts"]
    assert len(got["runs"]) == 1  # one run, resumed; not a second run
    assert not [p for p in out.rglob(".*") if p.is_file()]  # no temporary file survives
    # Ids and names agree; counts and versions may not: a kill between the skill base commit
    # and the manifest counts the redone episode's segments twice (documented).
    base, ref_base = load(out / "skillbase.json"), load(reference / "skillbase.json")
    assert [(s.id, s.name) for s in base.skills] == [(s.id, s.name) for s in ref_base.skills]
    assert all(s.count >= r.count for s, r in zip(base.skills, ref_base.skills, strict=True))
    assert hashlib.sha256((out / "skillbase.json").read_bytes()).hexdigest() == \
        got["skillbase"]["sha256"]


# --- 6. two annotators, one skill base -------------------------------------------------------


def test_two_annotators_on_one_skill_base(recorded: dict[str, list[Path]], tmp_path: Path
                                          ) -> None:
    sets = {"a": ("lift", "stack"), "b": ("pick-place-can", "pick-place-bread")}
    shared = tmp_path / "shared" / "skillbase.json"
    commands = {}
    for name, tasks in sets.items():
        demos = gather(tmp_path / f"demos-{name}", [p for t in tasks for p in recorded[t]])
        commands[name] = [SCE_ANNOTATE, str(demos), "--out", str(tmp_path / f"out-{name}"),
                          "--skill-base", str(shared), "--quiet"]
    env = cli_env()
    env.pop("SOURCE_DATE_EPOCH")  # two different run ids and times, as in real life
    processes = {n: subprocess.Popen(c, cwd=REPO, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
                 for n, c in commands.items()}
    for name, process in processes.items():
        _, err = process.communicate(timeout=120)
        assert process.returncode == 0, (name, err)

    final = load(shared)
    assert [s.id for s in final.skills] == list(range(len(final.skills)))  # dense
    names = {s.id: s.name for s in final.skills}
    for name in sets:
        out = tmp_path / f"out-{name}"
        used = shard_skills(out)
        assert used and all(names.get(i) == n for i, n in used), (name, used)  # none lost
        assert_consistent(out)
    runs = {n: manifest(tmp_path / f"out-{n}")["runs"][0]["run"] for n in sets}
    assert sorted(h.run for h in final.history) == sorted(runs.values())
    # A no-op rerun of the annotator that finished first refreshes its copy to the grown base,
    # and its manifest records that copy (not the version it had before).
    first = min(sets, key=lambda n: manifest(tmp_path / f"out-{n}")["skillbase"]["version"])
    rerun = subprocess.run(commands[first], cwd=REPO, env=env, capture_output=True, text=True,
                           check=False, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    out_first = tmp_path / f"out-{first}"
    assert (out_first / "skillbase.json").read_bytes() == shared.read_bytes()
    assert manifest(out_first)["skillbase"]["version"] == final.version
    assert_consistent(out_first)


# --- 7. the openai grounder against a misbehaving server ------------------------------------

SECRET = "sk-test-pipeline-5ecret"


class FlakyServer(ThreadingHTTPServer):
    """Chat completions on 127.0.0.1: each prompt's first attempt meets one fault (timeout,
    500, malformed JSON, a slow reply or none, in turn over the prompts), the retry gets a
    valid answer; `broken` answers 500 to everything. Counts the requests and their keys."""

    daemon_threads = True
    faults = ("timeout", "500", "malformed", "slow", "ok")

    def __init__(self) -> None:
        super().__init__(("127.0.0.1", 0), _Handler)
        self.lock = threading.Lock()
        self.requests = 0
        self.attempts: dict[str, int] = defaultdict(int)
        self.seen_faults: set[str] = set()
        self.auth: set[str | None] = set()
        self.broken = False
        self.clean = False  # no faults: every first attempt is answered

    def action(self, user: str, auth: str | None) -> str:
        key = hashlib.sha256(user.encode()).hexdigest()
        with self.lock:
            self.requests += 1
            self.auth.add(auth)
            self.attempts[key] += 1
            if self.broken:
                return "500"
            if self.clean or self.attempts[key] > 1:
                return "ok"
            fault = self.faults[(len(self.attempts) - 1) % len(self.faults)]
            self.seen_faults.add(fault)
            return fault


ANSWER_NAME = re.compile(r"^(grasp|release|hold|lift|lower|move) object \d+$")


def _answer(user: str) -> dict[str, Any]:
    """A valid skill for the segment: its verb from the gripper event and the motion trend,
    its object numbered by the instruction's length (tasks get skills of their own)."""
    lines = user.splitlines()
    line = next(x for x in lines if x.startswith("This segment:"))
    verb = ("grasp" if "gripper closes" in line else "release" if "gripper opens" in line
            else "hold" if "(still)" in line else "lift" if "mostly up" in line
            else "lower" if "mostly down" in line else "move")
    words = len(next(x for x in lines if x.startswith("Task instruction:")).split())
    return {"name": f"{verb} the object {words}", "description": f"The robot does {verb}.",
            "existing_id": None}


class _Handler(BaseHTTPRequestHandler):
    server: FlakyServer

    def log_message(self, *args: object) -> None:
        pass

    def _send(self, status: int, payload: bytes) -> None:
        try:
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(payload)))
            self.end_headers()
            self.wfile.write(payload)
        except OSError:  # the client timed out and hung up
            pass

    def do_POST(self) -> None:
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        user = body["messages"][1]["content"][-1]["text"]
        action = self.server.action(user, self.headers.get("Authorization"))
        if action == "500":
            self._send(500, b'{"error": "overloaded"}')
            return
        if action == "timeout":
            time.sleep(0.6)  # twice the client's timeout_s
        elif action == "slow":
            time.sleep(0.1)  # slow, but within the timeout
        content = "{'name': broken" if action == "malformed" else json.dumps(_answer(user))
        choice = {"index": 0, "finish_reason": "stop",
                  "message": {"role": "assistant", "content": content}}
        self._send(200, json.dumps({"object": "chat.completion", "choices": [choice]}).encode())


@pytest.fixture
def flaky() -> Iterator[FlakyServer]:
    httpd = FlakyServer()
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05})
    thread.start()
    yield httpd
    httpd.shutdown()
    httpd.server_close()
    thread.join()


def _files_hold(root: Path, secret: bytes) -> list[Path]:
    return [p for p in root.rglob("*") if p.is_file() and secret in p.read_bytes()]


def test_openai_grounder_survives_a_flaky_server_and_caches(
    recorded: dict[str, list[Path]], flaky: FlakyServer, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", SECRET)
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    demos = gather(tmp_path / "demos", [*recorded["lift"], *recorded["stack"]])
    config = tmp_path / "annotate.yaml"
    config.write_text("grounding: {timeout_s: 0.3, retries: 1, backoff_s: 0.01}\n")
    cache = tmp_path / "cache"
    url = f"http://127.0.0.1:{flaky.server_port}/v1"
    common = ["--config", config, "--grounder", "openai", "--base-url", url, "--model", "vlm",
              "--fallback", "stub", "--quiet"]

    first = invoke(demos, "--out", tmp_path / "first", "--cache-dir", cache, *common)
    segments = int(summary_value(first, "segments before merging"))  # one prompt each
    assert flaky.seen_faults == set(FlakyServer.faults)  # every kind of fault was met
    # One prompt per segment, retried once at most: every fault was recovered from.
    assert len(flaky.attempts) == segments and max(flaky.attempts.values()) == 2
    assert flaky.requests == sum(flaky.attempts.values())
    assert flaky.auth == {f"Bearer {SECRET}"}
    names = set(skill_names(tmp_path / "first").values())
    assert all(ANSWER_NAME.match(n) for n in names), names  # the server's, not the stub's

    sent = flaky.requests
    invoke(demos, "--out", tmp_path / "second", "--cache-dir", cache, *common)
    assert flaky.requests == sent  # every answer came from the cache
    assert parquet_files(tmp_path / "second") == parquet_files(tmp_path / "first")
    assert shard_skills(tmp_path / "second") == shard_skills(tmp_path / "first")

    # A server that never answers: every segment falls back to the stub, the run finishes.
    flaky.broken = True
    third = invoke(demos, "--out", tmp_path / "third", "--cache-dir", tmp_path / "cache3",
                   *common)
    assert flaky.requests == sent + 2 * int(summary_value(third, "segments before merging"))
    stub = invoke(demos, "--out", tmp_path / "stub", "--quiet")
    assert shard_skills(tmp_path / "third") == shard_skills(tmp_path / "stub")

    for root in (tmp_path / "first", tmp_path / "second", tmp_path / "third", cache,
                 tmp_path / "cache3"):
        assert not _files_hold(root, SECRET.encode()), root
    assert SECRET not in first.output + third.output + stub.output
    assert manifest(tmp_path / "first")["runs"][0]["config"]["grounding"]["api_key_env"] == \
        "OPENAI_API_KEY"


def test_a_resumed_openai_run_asks_the_same_questions(
    recorded: dict[str, list[Path]], flaky: FlakyServer, tmp_path: Path
) -> None:
    """After a kill between the skill base commit and the manifest, the redone episode must not
    see the skills it added itself: with the same cache, the killed and resumed run sends no
    request at all and writes the uninterrupted bytes."""
    flaky.clean = True
    demos = gather(tmp_path / "demos", [*recorded["lift"], *recorded["stack"]])
    cache = tmp_path / "cache"
    flags = ["--grounder", "openai", "--base-url",
             f"http://127.0.0.1:{flaky.server_port}/v1", "--model", "vlm", "--fallback", "fail",
             "--cache-dir", str(cache), "--flush-every", "1", "--quiet"]
    reference = tmp_path / "reference"
    invoke(demos, "--out", reference, *flags)
    asked = flaky.requests
    out = tmp_path / "killed"
    # The third episode (the first stack demo) adds skills; kill right after its commit.
    killed = run_cli([str(demos), "--out", str(out), *flags], crash="commit:3")
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    data = assert_consistent(out)
    assert data is not None and len(data["episodes"]) == 2
    assert len(load(out / "skillbase.json").skills) > data["skillbase"]["skills"]
    invoke(demos, "--out", out, *flags, "--resume")
    assert flaky.requests == asked  # every prompt was one the cache had seen
    assert parquet_files(out) == parquet_files(reference)
    assert [(s.id, s.name) for s in load(out / "skillbase.json").skills] == \
        [(s.id, s.name) for s in load(reference / "skillbase.json").skills]


# --- 8. bad input ----------------------------------------------------------------------------


def test_bad_input_stops_cleanly_and_the_corrected_rerun_needs_no_manual_step(
    recorded: dict[str, list[Path]], tmp_path: Path
) -> None:
    demos = gather(tmp_path / "demos", [*recorded["lift"], *recorded["stack"]])
    # Sorted between lift/ and stack/: the two lift episodes come first.
    garbage = demos / "m-garbage.mcap"
    garbage.write_bytes(np.random.default_rng(0).bytes(4096))
    out = tmp_path / "shards"
    failed = invoke(demos, "--out", out, "--flush-every", "1", "--quiet", code=1)
    (line,) = failed.stderr.strip().splitlines()
    assert line.startswith("sce-annotate: error: ") and str(garbage) in line
    # The failed run closed itself: what it committed stays, nothing is left "interrupted".
    data = assert_consistent(out)
    assert data is not None and data["runs"][0]["finished"] is not None
    assert str(garbage) in data["runs"][0]["failed"]
    assert [e["task"] for e in data["episodes"]] == ["lift", "lift"]
    assert not list(out.glob(".*tmp*")) and not list(out.glob("data/**/.*"))
    # The corrected command runs at once: no --resume, no rm.
    fixed = invoke(demos, "--out", out, "--flush-every", "1", "--skip-bad", "--quiet")
    assert summary_value(fixed, "inputs skipped") == "1"
    assert summary_value(fixed, "episodes") == "2"  # the stack episodes
    assert summary_value(fixed, "episodes already in the shards") == "2"
    data = assert_consistent(out)
    assert data is not None and len(data["episodes"]) == 4
    assert [r.get("failed") is None for r in data["runs"]] == [False, True]
    assert [s["path"] for s in data["runs"][1]["skipped"]] == [str(garbage)]

    # --skip-bad from the start: the same rows; --preview: one PNG per episode.
    previews = tmp_path / "previews"
    clean = tmp_path / "clean"
    skipped = invoke(demos, "--out", clean, "--flush-every", "1", "--skip-bad", "--quiet",
                     "--preview", previews)
    assert summary_value(skipped, "inputs skipped") == "1"
    assert "skipped: " in skipped.stderr and str(garbage) in skipped.stderr
    assert parquet_files(clean) == parquet_files(out)
    pngs = sorted(previews.glob("*.png"))
    assert [p.name for p in pngs] == sorted(f"{e['task']}_{e['episode_id']}.png"
                                            for e in manifest(clean)["episodes"])
    for png in pngs:
        image = cv2.imread(str(png))
        assert image is not None and image.shape[0] > 100 and image.shape[1] > 100
    assert not list(previews.glob(".*"))


def test_a_failed_first_run_leaves_no_folder_and_the_fixed_command_just_runs(
    recorded: dict[str, list[Path]], tmp_path: Path
) -> None:
    """A missing role (a topic map naming a topic the bag lacks) stops the first run before it
    commits anything: the folder it made is gone, and the command without the bad map runs."""
    demos = gather(tmp_path / "demos", recorded["lift"])  # MCAP
    topics = tmp_path / "topics.yaml"
    topics.write_text("eef_pose: {topic: /robot/no_such_pose}\n", encoding="utf-8")
    out = tmp_path / "shards"
    failed = invoke(demos, "--out", out, "--topic-map", topics, "--quiet", code=1)
    assert "/robot/no_such_pose" in failed.stderr
    assert not out.exists()
    fixed = invoke(demos, "--out", out, "--quiet")
    assert summary_value(fixed, "episodes") == "2"
    assert len(assert_consistent(out)["runs"]) == 1  # type: ignore[index]
    # A mistyped input folder: the error names it, and no empty shards folder is left.
    typo = invoke(tmp_path / "demoz", "--out", tmp_path / "other", "--quiet", code=1)
    assert "demoz" in typo.stderr and not (tmp_path / "other").exists()


def test_a_killed_run_names_resume_and_abandon_and_abandon_starts_over(
    recorded: dict[str, list[Path]], tmp_path: Path
) -> None:
    """kill -9 after the first commit: the next run names both ways on; --abandon with another
    setting keeps the committed episode and annotates the rest in a new run."""
    demos = gather(tmp_path / "demos", recorded["lift"])
    out = tmp_path / "shards"
    args = [str(demos), "--out", str(out), "--flush-every", "1", "--quiet"]
    assert run_cli(args, crash="commit:1").returncode == -signal.SIGKILL
    refused = run_cli(args)
    assert refused.returncode == 1
    assert "--resume" in refused.stderr and "--abandon" in refused.stderr
    other = run_cli([*args[:3], "--flush-every", "2", "--resume"])
    assert other.returncode == 1 and "--abandon" in other.stderr
    done = run_cli([*args[:3], "--flush-every", "2", "--abandon", "--quiet"])
    assert done.returncode == 0, done.stderr
    data = assert_consistent(out)
    assert data is not None and len(data["episodes"]) == 2
    assert [bool(r.get("abandoned")) for r in data["runs"]] == [True, False]
    assert all(r["finished"] for r in data["runs"])


def test_sync_warnings_reach_the_summary_and_the_manifest(tmp_path: Path) -> None:
    """An MCAP whose pose stream repeats a header stamp and goes back in time once: the
    summary counts the warnings per input, the manifest holds them in full."""
    from tests.annotate.readers.ros import fixtures as fx

    pose, base = "/robot/eef_pose", fx.topics.BASE_TIME_NS
    messages = fx.edit(fx.stream(), pose, [5], lambda m: fx.restamp(m, base + 6 * 50_000_000))
    messages = fx.edit(messages, pose, [10], lambda m: fx.restamp(m, base + 11 * 50_000_000))
    messages = fx.edit(messages, pose, [11], lambda m: fx.restamp(m, base + 10 * 50_000_000))
    odd = fx.write_mcap(messages, tmp_path / "demos" / "lift_000.mcap")
    result = invoke(tmp_path / "demos", "--out", tmp_path / "shards", "--quiet")
    assert int(summary_value(result, "sync warnings")) == 2
    assert re.search(rf"^  {re.escape(str(odd))}: 2$", result.stdout, re.MULTILINE)
    (episode,) = manifest(tmp_path / "shards")["episodes"]
    warnings = " ".join(episode["sync_warnings"])
    assert f"{pose}: 1 out-of-order stamps" in warnings and f"{pose}: 1 duplicate" in warnings


def _hdf5_with_odd_stamps(demos: Path) -> Path:
    """A real teleoperation demo whose frames 10 and 11 swap stamps and frame 20 repeats 21's."""
    import h5py

    path = demos / "lift.hdf5"
    shutil.copy2(REPO / "tests" / "data" / "robosuite-human" / "rs101_panda_lift.hdf5", path)
    with h5py.File(path, "r+") as file:
        times = file["data/demo_1/timestamps"]
        times[10], times[11] = times[11], times[10]
        times[20] = times[21]
    return path


def _lerobot_with_odd_stamps(demos: Path) -> Path:
    """A LeRobot v2.1 dataset whose episode 1 repeats a stamp after a later one."""
    from tests.annotate.readers.lerobot import fixtures as lf

    return lf.build(demos / "dataset", "v2.1", damage=lf.Damage(backwards_time=1)).root


@pytest.mark.parametrize(("write", "stamps", "others"), [
    (_hdf5_with_odd_stamps, "timestamps", 1),  # robosuite human demos have no instruction
    (_lerobot_with_odd_stamps, "timestamp", 0),
], ids=["hdf5", "lerobot"])
def test_hdf5_and_lerobot_stamp_warnings_reach_the_summary_and_the_manifest(
    tmp_path: Path, write: Any, stamps: str, others: int
) -> None:
    """Out-of-order and repeated stamps are repaired and warned of, not refused: the summary
    counts them per input, the manifest holds them in full."""
    demos = tmp_path / "demos"
    demos.mkdir()
    odd = write(demos)
    result = invoke(demos, "--out", tmp_path / "shards", "--quiet")
    assert int(summary_value(result, "sync warnings")) == 2 + others
    assert re.search(rf"^  {re.escape(str(odd))}: {2 + others}$", result.stdout, re.MULTILINE)
    warned = [e["sync_warnings"] for e in manifest(tmp_path / "shards")["episodes"]
              if any(stamps in w for w in e["sync_warnings"])]
    assert len(warned) == 1 and warned[0][:2] == [
        f"{stamps}: 1 out-of-order stamps, sorted", f"{stamps}: 1 duplicate stamps, kept the last"]


def test_a_folder_mixing_layouts_fails_early_skips_or_shares_the_eef_layout(
    tmp_path: Path
) -> None:
    """A real HDF5 teleoperation demo (no cameras, no joints) beside a recorded MCAP (two
    cameras, seven joints): the plain run names the ways on and blocks nothing; --skip-bad
    leaves the MCAP out; --state eef annotates both into one layout."""
    from tests.annotate.readers.ros import fixtures as fx

    demos = tmp_path / "demos"
    demos.mkdir()
    shutil.copy2(REPO / "tests" / "data" / "robosuite-human" / "rs101_panda_lift.hdf5",
                 demos / "a_lift.hdf5")
    mcap = fx.write_mcap(fx.stream(), demos / "b_lift_000.mcap")
    out = tmp_path / "shards"
    failed = invoke(demos, "--out", out, "--quiet", code=1)
    (line,) = failed.stderr.strip().splitlines()
    assert str(mcap) in line and "--state eef" in line and "--skip-bad" in line
    # Checked from the inputs' streams before any work: the run never started.
    assert "(cameras [agentview, eye_in_hand], 7 joints, action width 7) differs" in line
    assert "(cameras [none], no joints, action width 7)" in line
    assert not out.exists()
    skipped = invoke(demos, "--out", out, "--skip-bad", "--quiet")
    assert summary_value(skipped, "episodes") == "1"
    assert summary_value(skipped, "inputs skipped") == "1" and str(mcap) in skipped.stderr
    common = invoke(demos, "--out", tmp_path / "common", "--state", "eef", "--quiet")
    assert summary_value(common, "episodes") == "2"
    layout = manifest(tmp_path / "common")["layout"]
    assert layout["cameras"] == [] and len(layout["state_names"]) == 8
    assert layout["action_dim"] == ACTION_DIM


def test_a_copied_input_is_annotated_once(recorded: dict[str, list[Path]], tmp_path: Path
                                          ) -> None:
    """The same recording twice in one run (same content and key: the same episode id)."""
    demos = gather(tmp_path / "demos", recorded["lift"])
    gather(tmp_path / "demos" / "again", recorded["lift"][:1])
    result = invoke(demos, "--out", tmp_path / "shards", "--quiet")
    assert summary_value(result, "episodes") == "2"
    assert summary_value(result, "episodes already in the shards") == "1"
    assert len(assert_consistent(tmp_path / "shards")["episodes"]) == 2  # type: ignore[index]


def test_one_run_at_a_time_per_shards_folder(recorded: dict[str, list[Path]], tmp_path: Path
                                             ) -> None:
    """A second run on a folder that a run is writing fails at once and touches nothing."""
    demos = gather(tmp_path / "demos", recorded["lift"])
    out = tmp_path / "shards"
    invoke(demos, "--out", out, "--quiet")
    before = _folder_bytes(out)
    with locked(out / "manifest.json"):  # what a running sce-annotate holds
        done = run_cli([str(demos), "--out", str(out), "--quiet"])
    assert done.returncode == 1
    (line,) = done.stderr.strip().splitlines()
    assert "another sce-annotate run is writing it" in line
    assert _folder_bytes(out) == before


def test_crash_driver_is_the_cli() -> None:
    """The crash driver without a crash point is plain `sce-annotate` (so test 5 measures the
    real program)."""
    done = subprocess.run([*CRASH_DRIVER, "--help"], cwd=REPO, env=cli_env(),
                          capture_output=True, text=True, check=False, timeout=60)
    assert done.returncode == 0 and "skills" in done.stdout
