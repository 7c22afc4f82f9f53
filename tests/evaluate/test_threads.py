"""torch threads are set for the policy and the caller's count is restored."""

from __future__ import annotations

import torch

from evaluate.threads import plan_processes, torch_threads


def test_thread_count_is_scoped() -> None:
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with torch_threads(None):
        assert torch.get_num_threads() == before


def test_workers_times_threads_stay_within_the_cores() -> None:
    assert plan_processes(2, 1, cores=2) == (2, 1)
    assert plan_processes(4, 1, cores=2) == (2, 1)  # the extra workers would only wait
    assert plan_processes(2, 2, cores=2) == (1, 2)
    assert plan_processes(3, None, cores=8) == (3, 2)  # not torch's 8 threads in each
    assert plan_processes(16, None, cores=4) == (4, 1)
    assert plan_processes(1, None, cores=2) == (1, None)  # in-process: the caller's count
    assert plan_processes(1, 6, cores=2) == (1, 2)
    for workers in range(1, 9):
        for threads in (None, 1, 2, 3, 8):
            planned, per = plan_processes(workers, threads, cores=4)
            assert planned * (per or 1) <= 4
