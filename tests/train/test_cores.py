"""The usable core count (affinity, cgroup quotas, busy neighbours) and the thread split."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from train.cores import (
    CgroupFiles,
    CpuTimes,
    cpu_quota,
    cpu_times,
    free_cores,
    local_ranks,
    training_threads,
    usable_cores,
)


def _files(tmp_path: Path, membership: str, limits: dict[str, str]) -> CgroupFiles:
    """A /proc/self/cgroup and a cgroup mount with the given files, as the kernel shows them."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "cgroup").write_text(membership)
    mount = tmp_path / "fs"
    for name, text in limits.items():
        (mount / name).parent.mkdir(parents=True, exist_ok=True)
        (mount / name).write_text(text + "\n")
    return CgroupFiles(membership=tmp_path / "cgroup", mount=mount)


def test_cgroup_v2_takes_the_tightest_quota_of_the_hierarchy(tmp_path: Path) -> None:
    files = _files(
        tmp_path,
        "0::/user.slice/job\n",
        {
            "user.slice/job/cpu.max": "max 100000",
            "user.slice/cpu.max": "150000 100000",
            "cpu.max": "400000 100000",
        },
    )
    assert cpu_quota(files) == pytest.approx(1.5)
    assert usable_cores(files) == 1  # 1.5 cores round down: a 2-thread team would be throttled


def test_cgroup_v1_quota_and_no_quota(tmp_path: Path) -> None:
    limited = _files(
        tmp_path / "a",
        "4:memory:/x\n3:cpu,cpuacct:/docker/abc\n",
        {"cpu,cpuacct/docker/abc/cpu.cfs_quota_us": "200000",
         "cpu,cpuacct/docker/abc/cpu.cfs_period_us": "100000"},
    )
    assert cpu_quota(limited) == pytest.approx(2.0)
    # inside a container the mount shows the container's own group at its root
    container = _files(
        tmp_path / "b",
        "3:cpu,cpuacct:/docker/abc\n",
        {"cpu,cpuacct/cpu.cfs_quota_us": "100000", "cpu,cpuacct/cpu.cfs_period_us": "100000"},
    )
    assert cpu_quota(container) == pytest.approx(1.0)
    unlimited = _files(
        tmp_path / "c",
        "3:cpu,cpuacct:/\n0::/\n",
        {"cpu,cpuacct/cpu.cfs_quota_us": "-1", "cpu,cpuacct/cpu.cfs_period_us": "100000",
         "cpu.max": "max 100000"},
    )
    assert cpu_quota(unlimited) is None
    assert usable_cores(unlimited) == len(os.sched_getaffinity(0))
    missing = CgroupFiles(membership=tmp_path / "absent", mount=tmp_path / "absent-fs")
    assert cpu_quota(missing) is None


def test_busy_cores_are_taken_off(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    stat.write_text(
        "cpu  30 0 10 100 0 0 0 0 0 0\n"
        "cpu0 10 0 5 50 0 0 0 0 0 0\n"
        "cpu1 20 5 5 40 10 0 0 0 0 0\n"
        "intr 5\n"
    )
    assert cpu_times({0, 1}, stat) == CpuTimes(total=145, idle=100)
    assert cpu_times({1}, stat) == CpuTimes(total=80, idle=50)
    assert cpu_times({7}, stat) is None
    start = CpuTimes(total=1000, idle=500)
    # one of two CPUs busy (nice'd work counts: it holds the core for whole slices)
    assert free_cores(start, CpuTimes(total=1200, idle=600), cpus=2, usable=2) == 1
    assert free_cores(start, CpuTimes(total=1200, idle=690), cpus=2, usable=2) == 2
    assert free_cores(start, CpuTimes(total=1200, idle=500), cpus=2, usable=2) == 1  # never 0
    assert free_cores(start, CpuTimes(total=1800, idle=1300), cpus=8, usable=4) == 4
    assert free_cores(None, start, cpus=2, usable=2) == 2


def test_training_threads_share_the_cores() -> None:
    assert training_threads(None, idle=1) == 1
    assert training_threads(None, loader_workers=1, ranks=2, idle=8) == 3
    assert training_threads(None, loader_workers=4, idle=2) == 1
    assert training_threads(4, usable=2, idle=1) == 2  # asked for: capped at the usable cores
    assert training_threads(1, usable=8) == 1


def test_local_ranks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    assert local_ranks(4) == 4
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "2")
    assert local_ranks(4) == 2
