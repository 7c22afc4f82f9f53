"""torch's intra-op threads while a policy runs closed loop.

Closed-loop inference is batch 1 on small tensors: on a shared CPU, torch's default of one
thread per core spends its time in thread hand-offs (measured here: 1.5 s per chunk with 2
threads on a loaded 2-core machine, 19 ms with 1). Evaluation therefore runs policies with few
threads (1 by default) and, in the calling process, restores the caller's setting afterwards,
so a trainer that evaluates between stages trains on with its own thread count.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager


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
