"""torch's intra-op threads while a policy runs closed loop.

Closed-loop inference is batch 1 on small tensors: on a shared CPU, torch's default of one
thread per core spends its time in thread hand-offs (measured here: 1.5 s per chunk with 2
threads on a loaded 2-core machine, 19 ms with 1). Evaluation therefore runs policies with few
threads (1 by default) and, in the calling process, restores the caller's setting afterwards,
so a trainer that evaluates between stages trains on with its own thread count.

Worker processes each run their own thread team, so `plan_processes` keeps workers x threads
within the cores the process may use (`train.cores.usable_cores`): more only adds waiting.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

from train.cores import split_cores, usable_cores


def set_torch_threads(threads: int | None) -> None:
    """Set torch's intra-op threads when torch is loaded (None leaves them alone)."""
    torch = sys.modules.get("torch")
    if torch is not None and threads is not None:
        torch.set_num_threads(max(1, threads))


@contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """`set_torch_threads` inside the block, the previous count restored after it."""
    torch = sys.modules.get("torch")
    previous = torch.get_num_threads() if torch is not None else None
    try:
        set_torch_threads(threads)
        yield
    finally:
        torch = sys.modules.get("torch")
        if torch is not None and previous is not None:
            torch.set_num_threads(previous)


def plan_processes(
    workers: int, threads: int | None, cores: int | None = None
) -> tuple[int, int | None]:
    """(workers, threads per worker) with workers x threads <= `cores` (default: usable).

    threads None in worker processes means an equal share of the cores (torch's own default
    would give every worker all of them); in the calling process (workers <= 1) it still
    leaves the caller's count alone. Workers beyond what the cores hold at that thread count
    are dropped.
    """
    cores = cores if cores is not None else usable_cores()
    if workers <= 1:
        return 1, None if threads is None else max(1, min(threads, cores))
    if threads is None:
        workers = min(workers, cores)
        return workers, split_cores(workers, cores)
    threads = max(1, min(threads, cores))
    return max(1, min(workers, cores // threads)), threads
