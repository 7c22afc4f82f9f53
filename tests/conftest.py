"""The suite runs on pytest-xdist workers, one per usable core (`train.cores`), each test
file on one worker (`--dist loadfile`) so that a module's fixtures are built once.

Each worker owns its share of the cores: torch in a worker, and every process a test starts
(they inherit the environment), computes with that many threads. Two 2-thread torch teams on
two cores stall each other ~45x (docs/BENCHMARKS.md), which a worker's default team of one
thread per CPU would do beside the other worker.
"""

from __future__ import annotations

import os

import pytest

from train.cores import split_cores, usable_cores


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """`-n auto`: the cores this process may really use, not the machine's CPU count."""
    return usable_cores()


def pytest_configure(config: pytest.Config) -> None:
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers is None:  # not a worker: the controller, or a run with -n 0
        return
    threads = split_cores(int(workers), usable_cores())
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["MKL_NUM_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)
