"""The CPU cores this process can really use, and how its threads and processes share them.

`os.cpu_count()` counts the machine's CPUs, not the ones a process may run on: a container, a
`taskset` mask or a cgroup CPU quota (Docker's `--cpus`, Kubernetes' CPU limits) give fewer.
Torch starts one intra-op thread per counted CPU; a team larger than the cores it gets spends
its time waiting at the barrier of every operator for the thread that is not running (measured
here beside one busy process on 2 cores: a batch-32 step 2.4-7.6 s with 2 threads, 0.25-0.47 s
with 1; docs/BENCHMARKS.md). So the count is the affinity mask, capped by the quota, and the
project's own parallel pieces (evaluation workers, DataLoader workers, distributed ranks)
divide it instead of each taking all of it.

Cores that other processes keep busy are not usable either, for the same reason: one thread
of a team that shares its core with a running process stalls the whole team. So training
threads default to the cores that were idle over a short sample of `/proc/stat`.

Paths are arguments, so that tests can point the module at files of their own; `evaluate/` uses
it without importing the trainer.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "CgroupFiles",
    "CpuTimes",
    "cpu_quota",
    "cpu_times",
    "free_cores",
    "idle_cores",
    "local_ranks",
    "split_cores",
    "training_threads",
    "usable_cores",
]

PROC_STAT = Path("/proc/stat")
# Fields of a /proc/stat cpu line that count as idle (the rest is work, nice'd work included:
# a nice'd process still holds the core for whole time slices).
_IDLE_FIELDS = (3, 4)  # idle, iowait


@dataclass(frozen=True)
class CgroupFiles:
    """Where the kernel shows this process's cgroups: its membership list and the mount."""

    membership: Path = Path("/proc/self/cgroup")
    mount: Path = Path("/sys/fs/cgroup")


def _read(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8").strip()
    except OSError:
        return None


def _ancestors(mount: Path, group: str) -> list[Path]:
    """`mount/group` and each folder above it up to the mount, innermost first."""
    parts = [p for p in group.split("/") if p]
    return [mount.joinpath(*parts[:n]) for n in range(len(parts), -1, -1)]


def _v2_quota(files: CgroupFiles, group: str) -> float | None:
    """cgroup v2: the tightest `cpu.max` ("<quota> <period>" in µs, or "max <period>")."""
    quotas = []
    for folder in _ancestors(files.mount, group):
        text = _read(folder / "cpu.max")
        if text is None:
            continue
        fields = text.split()
        if len(fields) == 2 and fields[0] != "max":
            try:
                quotas.append(int(fields[0]) / int(fields[1]))
            except (ValueError, ZeroDivisionError):
                continue
    return min(quotas) if quotas else None


def _v1_quota(files: CgroupFiles, controllers: str, group: str) -> float | None:
    """cgroup v1: cpu.cfs_quota_us / cpu.cfs_period_us (quota -1: none) of the cpu controller.

    Inside a container the listed group is the host's path while the mount shows the
    container's own group, so the mount's root is tried after the listed path.
    """
    for mount in (files.mount / controllers, files.mount / "cpu"):
        for folder in (*_ancestors(mount, group), mount):
            quota = _read(folder / "cpu.cfs_quota_us")
            period = _read(folder / "cpu.cfs_period_us")
            if quota is None or period is None:
                continue
            try:
                value, length = int(quota), int(period)
            except ValueError:
                continue
            if value > 0 and length > 0:
                return value / length
    return None


def cpu_quota(files: CgroupFiles | None = None) -> float | None:
    """The CPU quota of this process's cgroup in cores (1.5: one and a half), None if none."""
    files = files or CgroupFiles()
    membership = _read(files.membership)
    if membership is None:
        return None
    quotas = []
    for line in membership.splitlines():
        hierarchy, _, rest = line.partition(":")
        controllers, _, group = rest.partition(":")
        if hierarchy == "0" and controllers == "":
            quota = _v2_quota(files, group)
        elif "cpu" in controllers.split(","):
            quota = _v1_quota(files, controllers, group)
        else:
            continue
        if quota is not None:
            quotas.append(quota)
    return min(quotas) if quotas else None


def usable_cores(files: CgroupFiles | None = None) -> int:
    """Cores this process may run on: its affinity mask, capped by the cgroup CPU quota.

    A fractional quota rounds down (at least 1): a thread team larger than the quota is
    throttled at each period's end, the same barrier stall as a busy neighbour causes.
    """
    cores = len(_affinity())
    quota = cpu_quota(files)
    if quota is not None:
        cores = min(cores, max(1, math.floor(quota)))
    return max(1, cores)


def _affinity() -> set[int]:
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return set(range(os.cpu_count() or 1))


@dataclass(frozen=True)
class CpuTimes:
    """Cumulative ticks of a set of CPUs from /proc/stat: all states, and the idle ones."""

    total: int
    idle: int


def cpu_times(cpus: set[int], stat: Path = PROC_STAT) -> CpuTimes | None:
    """The summed `cpuN` lines of /proc/stat for the CPUs in `cpus`; None if unreadable."""
    text = _read(stat)
    if text is None:
        return None
    total = idle = 0
    found = False
    for line in text.splitlines():
        name, *fields = line.split()
        if not name.startswith("cpu") or name == "cpu" or not name[3:].isdigit():
            continue
        if int(name[3:]) not in cpus:
            continue
        ticks = [int(f) for f in fields[:8]]  # guest time is already inside user time
        total += sum(ticks)
        idle += sum(ticks[i] for i in _IDLE_FIELDS if i < len(ticks))
        found = True
    return CpuTimes(total, idle) if found else None


def idle_cores(
    window_s: float = 0.1, files: CgroupFiles | None = None, stat: Path = PROC_STAT
) -> int:
    """Usable cores less those other processes kept busy over the next `window_s` seconds.

    The caller sleeps through the sample, so what is busy is someone else's. Busy cores round
    to the nearest whole one; at least 1 is returned, and `usable_cores()` where /proc/stat
    cannot be read.
    """
    cpus = _affinity()
    before = cpu_times(cpus, stat)
    time.sleep(window_s)
    after = cpu_times(cpus, stat)
    return free_cores(before, after, len(cpus), usable_cores(files))


def free_cores(before: CpuTimes | None, after: CpuTimes | None, cpus: int, usable: int) -> int:
    """`usable` less the cores that were busy between two samples of `cpus` CPUs (>= 1)."""
    if before is None or after is None or after.total <= before.total:
        return usable
    busy_share = 1.0 - (after.idle - before.idle) / (after.total - before.total)
    busy = round(busy_share * cpus)
    return max(1, min(usable, cpus - busy))


def split_cores(processes: int, cores: int) -> int:
    """Threads each of `processes` processes gets when they share `cores` (at least 1)."""
    return max(1, cores // max(1, processes))


def training_threads(
    requested: int | None,
    loader_workers: int = 0,
    ranks: int = 1,
    usable: int | None = None,
    idle: int | None = None,
) -> int:
    """torch intra-op threads of one training process.

    The cores are split between the `ranks` training processes of this machine, and each
    rank's DataLoader worker processes take one core each out of its share. `requested` None
    (the default) shares the `idle` cores (`idle_cores()`, sampled when not given); an explicit
    `requested` is honoured up to the share of the `usable` ones, never above it: more threads
    than cores only adds waiting.
    """
    if requested is None:
        cores = idle if idle is not None else idle_cores()
    else:
        cores = usable if usable is not None else usable_cores()
    budget = max(1, split_cores(ranks, cores) - max(0, loader_workers))
    return budget if requested is None else max(1, min(requested, budget))


def local_ranks(world: int) -> int:
    """Training processes on this machine: torchrun's LOCAL_WORLD_SIZE, else the whole world."""
    try:
        return max(1, int(os.environ.get("LOCAL_WORLD_SIZE", world)))
    except ValueError:
        return max(1, world)
