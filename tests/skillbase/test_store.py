"""The file: deterministic bytes, atomic writes, one-line errors, the lock across processes."""

from __future__ import annotations

import json
import multiprocessing
import os
import threading
from pathlib import Path
from typing import Any

import pytest

from skillbase.errors import ConflictError, DamagedFileError, LockTimeoutError, SkillBaseError
from skillbase.match import Session
from skillbase.schema import SkillBase
from skillbase.store import dumps, load, lock_path, locked, open_session, save, utc_now

EPOCH = "1700000000"  # 2023-11-14T22:13:20Z


@pytest.fixture(autouse=True)
def _fixed_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)


def annotate(path: Path, names: list[str], *, run: str, episode: str = "ep") -> list[int]:
    """What an annotation run does: assign every candidate, then commit once."""
    with open_session(path, run=run) as session:
        ids = [session.match_or_add(n, task="task", episode=episode).skill.id for n in names]
        session.commit()
    return ids


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_a_missing_file_is_the_empty_base(tmp_path: Path) -> None:
    assert load(tmp_path / "none.json") == SkillBase.empty()


def test_the_document_is_sorted_indented_and_ends_in_a_newline(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    annotate(path, [f"grasp object {k}" for k in range(12)], run="r1")
    text = path.read_text(encoding="utf-8")
    assert text.endswith("}\n") and text.startswith('{\n  "format": "sce-skillbase",\n')
    doc = json.loads(text)
    assert list(doc) == sorted(doc) and list(doc["skills"][0]) == sorted(doc["skills"][0])
    # Skill ids order numerically even as JSON object keys: 2 before 10.
    assert list(doc["history"][0]["counted"]) == [str(k) for k in range(12)]
    assert [s["id"] for s in doc["skills"]] == list(range(12))
    assert doc["updated"] == "2023-11-14T22:13:20Z" == utc_now()
    assert doc["version"] == 1 and doc["schema_version"] == 1


def test_reruns_with_source_date_epoch_are_byte_identical(tmp_path: Path) -> None:
    for name in ["a.json", "b.json"]:
        annotate(tmp_path / name, ["grasp the bowl", "Pick up the bowls"], run="r1")
        annotate(tmp_path / name, ["place the bowl on the plate"], run="r2")
    data = (tmp_path / "a.json").read_bytes()
    assert data == (tmp_path / "b.json").read_bytes()
    save(load(tmp_path / "a.json"), tmp_path / "c.json")  # load/save round trip
    assert (tmp_path / "c.json").read_bytes() == data == dumps(load(tmp_path / "a.json")).encode()


def test_ids_are_stable_across_reloads_and_growth_never_renumbers(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    assert annotate(path, ["grasp bowl", "place bowl", "open drawer"], run="r1") == [0, 1, 2]
    first = load(path)
    assert annotate(path, ["close drawer", "grasp the bowls", "push plate"], run="r2") == [3, 0, 4]
    second = load(path)
    assert second.version == 2 and second.skills[1:3] == first.skills[1:3]
    assert [s.name for s in second.skills[:3]] == [s.name for s in first.skills]
    assert [s.created_in_version for s in second.skills] == [1, 1, 1, 2, 2]


def test_no_commit_or_an_exception_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    with open_session(path, run="dry") as session:
        session.match_or_add("grasp bowl", task="t", episode="e")
    assert not path.exists()
    annotate(path, ["grasp bowl"], run="r1")
    before = path.read_bytes()
    with pytest.raises(RuntimeError), open_session(path, run="r2") as session:
        session.match_or_add("place bowl", task="t", episode="e")
        raise RuntimeError("grounder failed")
    assert path.read_bytes() == before
    with pytest.raises(SkillBaseError, match="closed"):
        session.commit()
    with open_session(path, run="r3") as session:  # a commit without changes adds no version
        assert session.commit() is session.base
    assert path.read_bytes() == before


@pytest.mark.parametrize("failing", ["replace", "fsync", "fchmod"])
def test_a_crash_mid_save_leaves_the_old_file_and_no_temp_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failing: str
) -> None:
    path = tmp_path / "skillbase.json"
    annotate(path, ["grasp bowl"], run="r1")
    before = path.read_bytes()

    def io_error(*args: Any) -> None:
        raise OSError(5, "Input/output error")

    def interrupt(*args: Any) -> None:
        raise KeyboardInterrupt

    with open_session(path, run="r2") as session:
        session.match_or_add("place bowl", task="t", episode="e")
        with monkeypatch.context() as patch:
            patch.setattr(os, failing, io_error)
            with pytest.raises(SkillBaseError, match="cannot write"):
                session.commit()
    assert path.read_bytes() == before and leftovers(tmp_path) == []
    with monkeypatch.context() as patch:
        patch.setattr(os, failing, interrupt)
        with pytest.raises(KeyboardInterrupt):
            save(SkillBase.empty(), path)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_an_unwritable_folder_is_a_one_line_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(SkillBaseError, match="cannot write"):
        save(SkillBase.empty(), blocker / "skillbase.json")
    with pytest.raises(SkillBaseError, match="cannot open the lock"):
        annotate(blocker / "skillbase.json", ["grasp bowl"], run="r1")


def test_save_keeps_the_file_mode(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    save(SkillBase.empty(), path)
    assert path.stat().st_mode & 0o777 == 0o644
    path.chmod(0o664)
    annotate(path, ["grasp bowl"], run="r1")
    assert path.stat().st_mode & 0o777 == 0o664


def valid_document(tmp_path: Path) -> dict[str, Any]:
    path = tmp_path / "valid.json"
    annotate(path, ["grasp bowl", "place bowl"], run="r1")
    return json.loads(path.read_text(encoding="utf-8"))


def edit(doc: dict[str, Any], change: str) -> str:
    if change == "id gap":
        doc["skills"][1]["id"] = 5
    elif change == "count":
        doc["skills"][0]["count"] = 7
    elif change == "version":
        doc["version"] = 3
    elif change == "unknown key":
        doc["skills"][0]["colour"] = "red"
    elif change == "schema":
        doc["schema_version"] = 2
    elif change == "type":
        doc["skills"][0]["name"] = 3
    return json.dumps(doc)


@pytest.mark.parametrize(
    "change, words",
    [
        ("id gap", "skills[1].id is 5, expected 1"),
        ("count", "skills[0].count is 7, the history says 1"),
        ("version", "version is 3 but history has 1 entries"),
        ("unknown key", "unknown keys ['colour']"),
        ("schema", "schema_version 2 is not supported"),
        ("type", "skills[0].name must be a string"),
    ],
)
def test_an_invalid_document_is_a_one_line_error(tmp_path: Path, change: str, words: str) -> None:
    path = tmp_path / "skillbase.json"
    path.write_text(edit(valid_document(tmp_path), change), encoding="utf-8")
    with pytest.raises(DamagedFileError) as info:
        load(path)
    assert str(info.value).startswith(f"{path}: ") and words in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "data, words",
    [
        (b"", "not valid JSON"),
        (b'{"format": "sce-skillbase",\n "version": ', "not valid JSON (Expecting value: line 2"),
        (b"[]", "document must be a JSON object"),
        (b'{"format": "other"}', "not a skill base (format is 'other'"),
        (b'{"format": "sce-skillbase", "format": "x"}', "duplicate key 'format'"),
        (b'{\n<<<<<<< HEAD\n"version": 1\n=======\n', "merge conflict"),
        (b"\xff\xfe{}", "not UTF-8"),
    ],
)
def test_a_damaged_file_is_a_one_line_error(tmp_path: Path, data: bytes, words: str) -> None:
    path = tmp_path / "skillbase.json"
    path.write_bytes(data)
    with pytest.raises(DamagedFileError) as info:
        load(path)
    assert str(info.value).startswith(f"{path}: ") and words in str(info.value)
    assert "\n" not in str(info.value)


def test_a_write_without_the_lock_is_a_conflict_not_a_lost_skill(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    with open_session(path, run="r1") as session:
        session.match_or_add("grasp bowl", task="t", episode="e")
        other = Session(SkillBase.empty())
        other.match_or_add("open drawer", task="t", episode="e")
        save(other.build(run="rogue", updated=utc_now()), path)  # bypasses the lock
        with pytest.raises(ConflictError, match="did not take the lock"):
            session.commit()
    assert [s.name for s in load(path).skills] == ["open drawer"]


def test_the_lock_times_out_naming_the_holder_and_does_not_nest(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    held, release = threading.Event(), threading.Event()

    def holder() -> None:
        with open_session(path, run="long-run"):
            held.set()
            release.wait(10)

    thread = threading.Thread(target=holder)
    thread.start()
    try:
        assert held.wait(10)
        with pytest.raises(LockTimeoutError, match=r"held by pid .* run 'long-run'"):
            annotate_with_timeout(path)
    finally:
        release.set()
        thread.join()
    with (
        locked(path),
        pytest.raises(SkillBaseError, match="already locked by this thread"),
        open_session(path, run="nested"),
    ):
        pass
    annotate_with_timeout(path)  # free again
    assert lock_path(path).exists()  # the sidecar stays: deleting it would break exclusion


def annotate_with_timeout(path: Path) -> None:
    with open_session(path, run="impatient", timeout=0.2) as session:
        session.commit()


def _annotator(path: str, worker: int, count: int, start: Any, out: Any) -> None:
    """One annotator process: `count` runs, each adding one own skill and reusing two shared."""
    start.wait()
    handed_out: dict[str, int] = {}
    for k in range(count):
        with open_session(path, run=f"worker{worker}-run{k}") as session:
            for name in [f"grasp object {worker} {k}", "grasp bowl", "place bowl on plate"]:
                got = session.match_or_add(name, task=f"task{worker}", episode=f"ep{k}")
                handed_out[got.skill.name] = got.skill.id
            session.commit()
    out.put(handed_out)


def test_two_annotators_at_once_lose_nothing_and_keep_ids_dense(tmp_path: Path) -> None:
    path = str(tmp_path / "skillbase.json")
    ctx = multiprocessing.get_context("spawn")
    start, out = ctx.Event(), ctx.Queue()
    workers = [ctx.Process(target=_annotator, args=(path, w, 20, start, out)) for w in range(2)]
    for process in workers:
        process.start()
    start.set()
    results = [out.get(timeout=120) for _ in workers]
    for process in workers:
        process.join(timeout=60)
        assert process.exitcode == 0
    base = load(path)
    assert base.version == 40 and len(base.history) == 40
    assert [s.id for s in base.skills] == list(range(42))  # 2 x 20 own + 2 shared, dense
    names = {s.name: s.id for s in base.skills}
    assert len(names) == 42
    assert {f"grasp object {w} {k}" for w in range(2) for k in range(20)} <= set(names)
    # Every id a run handed out (and wrote into its shards) still means the same skill.
    for handed_out in results:
        assert all(names[name] == skill_id for name, skill_id in handed_out.items())
    assert names["grasp bowl"] == 1 and names["place bowl on plate"] == 2  # added once, reused
    assert base.skills[names["grasp bowl"]].count == 40
    assert base.skills[names["place bowl on plate"]].count == 40
    assert leftovers(tmp_path) == []


def _killed_mid_commit(path: str) -> None:
    """An annotator killed between writing the temp file and the rename."""
    os.environ["SOURCE_DATE_EPOCH"] = EPOCH
    with open_session(path, run="killed") as session:
        session.match_or_add("place bowl", task="t", episode="e")
        os.replace = lambda *args: os._exit(9)  # type: ignore[assignment]
        session.commit()


def test_a_killed_annotator_leaves_the_old_file_and_frees_the_lock(tmp_path: Path) -> None:
    path = tmp_path / "skillbase.json"
    annotate(path, ["grasp bowl"], run="r1")
    before = path.read_bytes()
    process = multiprocessing.get_context("spawn").Process(
        target=_killed_mid_commit, args=(str(path),)
    )
    process.start()
    process.join(timeout=60)
    assert process.exitcode == 9 and path.read_bytes() == before
    assert len(leftovers(tmp_path)) == 1  # a killed writer's temp file stays; load ignores it
    # The kernel drops a dead process's flock: no stale lock to clean up by hand.
    assert annotate_with_ids(path, ["place bowl"]) == [1]


def annotate_with_ids(path: Path, names: list[str]) -> list[int]:
    with open_session(path, run="after", timeout=5) as session:
        ids = [session.match_or_add(n, task="t", episode="e").skill.id for n in names]
        session.commit()
    return ids
